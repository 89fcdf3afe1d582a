"""The reference scenarios of ``docs/robot.md``: where the target is over time. No rclpy.

Every scenario is a callable ``position(t)`` giving the target's centre in ``world`` (m) at
scenario time ``t`` (s; 0 when the scenario is selected or the world is reset). The robot
starts at the world origin facing +x; "eye height" is 1.25 m above the floor.

* ``static``: 1.5 m ahead, 0.2 m to the left, at eye height, for ever.
* ``orbit``: on a 1.2 m circle around the robot's start point at eye height, starting straight
  ahead (azimuth 0, i.e. (1.2, 0, 1.25)). It holds there for ``lead_in`` s (2 s by default) so
  the controllers can lock on, then sweeps 200 deg to the left (counter-clockwise seen from
  above) at 10 deg/s, i.e. for 20 s, with a vertical wobble of +-0.05 m (one period every 5 s),
  and stays at the end point (azimuth 200 deg) afterwards.
* ``approach``: fixed 2.2 m from the start point, 35 deg to the left of the initial heading.
* ``step``: a seeded, deterministic sequence of points ``distance`` (1.5 m) from the eye-height
  centre point (0, 0, 1.25); the first one straight ahead, each following one ``jump_min`` to
  ``jump_max`` (15 to 40 deg) away in direction from the previous, all within ``max_angle`` of
  straight ahead; each is held for ``period`` s (3 s): the n-th jump happens at n * period.
"""

import math

import numpy as np

__all__ = [
    'EYE_HEIGHT',
    'SCENARIOS',
    'StaticScenario',
    'OrbitScenario',
    'ApproachScenario',
    'StepScenario',
    'make_scenario',
]

#: Height (m) of the eyes above the floor at the home pose.
EYE_HEIGHT = 1.25
#: Scenario names, as the ``scenario`` parameter takes them.
SCENARIOS = ('static', 'orbit', 'approach', 'step')


def _check_positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be a positive number, got {value!r}')
    return float(value)


def _check_finite(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value)):
        raise ValueError(f'{name} must be a finite number, got {value!r}')
    return float(value)


def _check_time(t):
    if not math.isfinite(t):
        raise ValueError(f'scenario time must be finite, got {t!r}')
    return max(0.0, float(t))


class StaticScenario:
    """The target sits still at ``point`` (m, world)."""

    name = 'static'

    def __init__(self, point=(1.5, 0.2, EYE_HEIGHT)):
        self.point = np.asarray(point, dtype=float)
        if self.point.shape != (3,) or not np.all(np.isfinite(self.point)):
            raise ValueError(f'point must be 3 finite numbers, got {point!r}')

    def position(self, t):
        """Target position (m, world) at scenario time ``t`` (s)."""
        _check_time(t)
        return self.point.copy()

    __call__ = position

    @property
    def duration(self):
        """Time (s) after which the target no longer moves."""
        return 0.0


class OrbitScenario:
    """The target circles the robot's start point (see the module docstring for the timing).

    Angles in rad, lengths in m, times in s, ``rate`` in rad/s.
    """

    name = 'orbit'

    def __init__(self, radius=1.2, sweep=math.radians(200.0), rate=math.radians(10.0),
                 start_angle=0.0, lead_in=2.0, wobble=0.05, wobble_period=5.0,
                 centre=(0.0, 0.0), height=EYE_HEIGHT):
        self.radius = _check_positive('radius', radius)
        self.sweep = _check_finite('sweep', sweep)
        self.rate = _check_positive('rate', rate)
        self.start_angle = _check_finite('start_angle', start_angle)
        if not (math.isfinite(lead_in) and lead_in >= 0.0):
            raise ValueError(f'lead_in must be >= 0, got {lead_in!r}')
        self.lead_in = float(lead_in)
        self.wobble = _check_finite('wobble', wobble)
        self.wobble_period = _check_positive('wobble_period', wobble_period)
        self.centre = np.asarray(centre, dtype=float).reshape(2)
        self.height = _check_finite('height', height)

    @property
    def sweep_time(self):
        """Duration (s) of the sweep itself (20 s for 200 deg at 10 deg/s)."""
        return abs(self.sweep) / self.rate

    @property
    def duration(self):
        """Time (s) after which the target no longer moves: lead-in plus sweep."""
        return self.lead_in + self.sweep_time

    def angle(self, t):
        """Azimuth (rad, about +z from +x) of the target at scenario time ``t`` (s)."""
        s = min(max(_check_time(t) - self.lead_in, 0.0), self.sweep_time)
        return self.start_angle + math.copysign(self.rate * s, self.sweep)

    def position(self, t):
        """Target position (m, world) at scenario time ``t`` (s)."""
        t = _check_time(t)
        a = self.angle(t)
        s = min(max(t - self.lead_in, 0.0), self.sweep_time)
        z = self.height + self.wobble * math.sin(2.0 * math.pi * s / self.wobble_period)
        return np.array([self.centre[0] + self.radius * math.cos(a),
                         self.centre[1] + self.radius * math.sin(a), z])

    __call__ = position


class ApproachScenario(StaticScenario):
    """The target stands ``distance`` m away, ``bearing`` rad to the left of +x, at eye height."""

    name = 'approach'

    def __init__(self, distance=2.2, bearing=math.radians(35.0), height=EYE_HEIGHT):
        self.distance = _check_positive('distance', distance)
        self.bearing = _check_finite('bearing', bearing)
        super().__init__((self.distance * math.cos(self.bearing),
                          self.distance * math.sin(self.bearing), _check_finite('height',
                                                                                height)))


def _unit(v):
    return v / np.linalg.norm(v)


def _direction(azimuth, elevation):
    """Unit vector (world) at ``azimuth`` (rad, left of +x) and ``elevation`` (rad, up)."""
    ce = math.cos(elevation)
    return np.array([ce * math.cos(azimuth), ce * math.sin(azimuth), math.sin(elevation)])


class StepScenario:
    """Saccade test: the target jumps between points every ``period`` s (module docstring).

    ``jump_min`` / ``jump_max`` / ``max_angle`` in rad, ``distance`` in m, ``period`` in s;
    ``seed`` makes the sequence (deterministic for a given seed).
    """

    name = 'step'

    def __init__(self, distance=1.5, jump_min=math.radians(15.0), jump_max=math.radians(40.0),
                 period=3.0, max_angle=math.radians(40.0), seed=0,
                 centre=(0.0, 0.0, EYE_HEIGHT)):
        self.distance = _check_positive('distance', distance)
        self.jump_min = _check_positive('jump_min', jump_min)
        self.jump_max = _check_positive('jump_max', jump_max)
        if self.jump_max < self.jump_min:
            raise ValueError(f'jump_max ({jump_max!r}) must be >= jump_min ({jump_min!r})')
        self.max_angle = _check_positive('max_angle', max_angle)
        if self.jump_max > 2.0 * self.max_angle:
            raise ValueError(f'jump_max ({jump_max!r}) cannot exceed 2 * max_angle '
                             f'({2 * max_angle!r}): no two such points fit the cone')
        if self.max_angle >= math.pi / 2:
            raise ValueError(f'max_angle must be < pi/2, got {max_angle!r}')
        self.period = _check_positive('period', period)
        self.seed = int(seed)
        self.centre = np.asarray(centre, dtype=float).reshape(3)
        self._rng = np.random.default_rng(self.seed)
        self._directions = [np.array([1.0, 0.0, 0.0])]

    @property
    def duration(self):
        """The target keeps jumping: never settles (inf)."""
        return math.inf

    def _next_direction(self, d):
        """A unit vector jump_min..jump_max from ``d``, within max_angle of +x."""
        forward = np.array([1.0, 0.0, 0.0])
        # Orthonormal basis around d to turn it by the jump angle toward a random side.
        e1 = _unit(np.cross(d, [0.0, 0.0, 1.0]))
        e2 = np.cross(e1, d)
        for _ in range(200):
            jump = self._rng.uniform(self.jump_min, self.jump_max)
            side = self._rng.uniform(0.0, 2.0 * math.pi)
            axis = math.cos(side) * e1 + math.sin(side) * e2
            candidate = math.cos(jump) * d + math.sin(jump) * axis
            if math.acos(min(1.0, float(candidate @ forward))) <= self.max_angle:
                return candidate
        # Rarely reached: turn toward straight ahead, by jump_min, which stays inside.
        toward = _unit(forward - (forward @ d) * d) if abs(forward @ d) < 1.0 else e1
        return math.cos(self.jump_min) * d + math.sin(self.jump_min) * toward

    def direction(self, index):
        """Unit direction (world) of the ``index``-th point of the sequence."""
        if index < 0:
            raise ValueError(f'index must be >= 0, got {index!r}')
        while len(self._directions) <= index:
            self._directions.append(self._next_direction(self._directions[-1]))
        return self._directions[index].copy()

    def index(self, t):
        """Index of the point held at scenario time ``t`` (s)."""
        return int(math.floor(_check_time(t) / self.period))

    def point(self, index):
        """The ``index``-th target position (m, world)."""
        return self.centre + self.distance * self.direction(index)

    def position(self, t):
        """Target position (m, world) at scenario time ``t`` (s)."""
        return self.point(self.index(t))

    __call__ = position


def make_scenario(name, **params):
    """The scenario called ``name`` (one of :data:`SCENARIOS`), built with ``params``."""
    classes = {'static': StaticScenario, 'orbit': OrbitScenario,
               'approach': ApproachScenario, 'step': StepScenario}
    if name not in classes:
        raise ValueError(f'unknown scenario {name!r}; choose one of {list(SCENARIOS)}')
    return classes[name](**params)
