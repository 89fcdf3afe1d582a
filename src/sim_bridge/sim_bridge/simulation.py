"""The simulation loop's logic: world, steppers, wheel servos, scenario and schedules. No rclpy.

:class:`Simulation` advances everything by one fixed physics step at a time and says which
publications are due at the new instant; :class:`Pacer` keeps simulated time in step with the
wall clock at a real-time factor (slowing simulated time when it cannot keep up, never skipping
physics); :class:`RateMeter` measures what was achieved. The node only moves data between this
and the ROS graph.
"""

from collections import deque
from dataclasses import dataclass
import math
import time as _time

import numpy as np

from head_kinematics.description import HEAD_JOINTS, load_description, WHEEL_JOINTS

from .scenarios import make_scenario, SCENARIOS
from .stepper import StepperBank
from .world import SimWorld

__all__ = ['Ticker', 'Due', 'Simulation', 'Pacer', 'RateMeter']


class Ticker:
    """A periodic schedule on simulated time: due once per ``period`` s, never twice per step."""

    def __init__(self, period, start=0.0):
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f'period must be a positive number of seconds, got {period!r}')
        self.period = float(period)
        self.next = float(start)

    def due(self, t, eps=1e-9):
        """True (and schedule the next time) if ``t`` (s) has reached the next due time."""
        if t + eps < self.next:
            return False
        self.next += self.period
        if self.next <= t + eps:  # fell behind by more than a period: do not burst
            self.next = t + self.period
        return True


@dataclass
class Due:
    """What to publish at this instant."""

    clock: bool = False
    joint_state: bool = False
    camera: bool = False


class Simulation:
    """The simulated robot and its world, stepped at a fixed rate (times in s, rates in Hz).

    Parameters
    ----------
    physics_rate : float
        Physics steps per simulated second.
    camera_rate, joint_state_rate, clock_rate : float
        Publication rates on simulated time; due instants are rounded to physics steps, so
        rates that divide ``physics_rate`` give exactly regular stamps (camera instants then
        coincide with joint-state instants when ``joint_state_rate`` is a multiple of
        ``camera_rate``).
    scenario : str
        One of :data:`~sim_bridge.scenarios.SCENARIOS`.
    scenario_params : dict, optional
        Keyword arguments by scenario name, e.g. ``{'step': {'jump_max': 0.35}}``.
    """

    def __init__(self, description=None, physics_rate=240.0, camera_rate=30.0,
                 joint_state_rate=120.0, clock_rate=120.0, target_type='sphere',
                 scenario='static', scenario_params=None):
        for name, rate in (('physics_rate', physics_rate), ('camera_rate', camera_rate),
                           ('joint_state_rate', joint_state_rate), ('clock_rate', clock_rate)):
            if not (math.isfinite(rate) and rate > 0.0):
                raise ValueError(f'{name} must be a positive rate in Hz, got {rate!r}')
        if physics_rate < max(camera_rate, joint_state_rate, clock_rate):
            raise ValueError('physics_rate must be at least the publication rates')
        self.description = description if description is not None else load_description()
        self.dt = 1.0 / float(physics_rate)
        self.rates = {'camera': float(camera_rate), 'joint_state': float(joint_state_rate),
                      'clock': float(clock_rate)}
        self.world = SimWorld(self.description, dt=self.dt, target_type=target_type)
        self.stepper = StepperBank.from_description(self.description, HEAD_JOINTS)
        self.scenario_params = {k: dict(v) for k, v in (scenario_params or {}).items()}
        unknown = set(self.scenario_params) - set(SCENARIOS)
        if unknown:
            raise ValueError(f'parameters for unknown scenarios {sorted(unknown)}')
        for name in SCENARIOS:  # refuse bad parameters now, not at a later switch
            make_scenario(name, **self.scenario_params.get(name, {}))
        self._step_index = 0
        self.time = 0.0
        self._override = None
        self.scenario = None
        self.set_scenario(scenario)
        self._tickers = self._make_tickers()

    # -- inputs ------------------------------------------------------------------------------

    def set_scenario(self, name, **params):
        """Select a scenario; its time restarts at 0 and a set target pose is forgotten."""
        if name not in SCENARIOS:
            raise ValueError(f'unknown scenario {name!r}; choose one of {list(SCENARIOS)}')
        kwargs = dict(self.scenario_params.get(name, {}))
        kwargs.update(params)
        self.scenario = make_scenario(name, **kwargs)
        self.scenario_start = self.time
        self._override = None
        self._place_target()

    @property
    def scenario_time(self):
        """Seconds since the scenario was selected (or the world reset)."""
        return self.time - self.scenario_start

    def set_target_override(self, xyz):
        """Put the target at ``xyz`` (m, world) until the next scenario change or reset."""
        p = np.asarray(xyz, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f'target position must be 3 finite numbers, got {xyz!r}')
        self._override = p
        self._place_target()

    def command_head(self, targets):
        """Stepper targets ``{joint: rad}`` from now on; returns the names that were clamped."""
        unknown = [n for n in targets if n not in HEAD_JOINTS]
        if unknown:
            raise ValueError(f'unknown head joints {unknown}')
        return self.stepper.command(dict(targets), self.time)

    def command_wheels(self, targets, max_jump=math.inf, velocities=None, due=None):
        """Absolute wheel position targets ``{wheel: rad}``; unnamed wheels keep theirs.

        With ``velocities`` ``{wheel: rad/s}`` and ``due`` (sim time, s) they are streamed
        set-points: be there, turning at that rate, at ``due`` (see :mod:`sim_bridge.servo`).
        A target more than ``max_jump`` rad from the wheel's angle is refused (``ValueError``)
        and nothing changes.
        """
        positions = self.world.wheel_targets()
        rates = np.zeros(2)
        mask = [False, False]
        angles = self.wheel_positions()
        for name, value in targets.items():
            if name not in WHEEL_JOINTS:
                raise ValueError(f'unknown wheel joint {name!r}')
            if not math.isfinite(value):
                raise ValueError(f'wheel target of {name} is not finite')
            i = WHEEL_JOINTS.index(name)
            if abs(value - angles[i]) > max_jump:
                raise ValueError(f'{name} target {value:.3f} rad is {abs(value - angles[i]):.1f}'
                                 f' rad from the wheel angle (more than {max_jump:g} rad)')
            positions[i] = float(value)
            mask[i] = True
            if velocities is not None:
                rate = float(velocities.get(name, 0.0))
                if not math.isfinite(rate):
                    raise ValueError(f'wheel velocity of {name} is not finite')
                rates[i] = rate
        self.world.set_wheel_setpoints(positions, rates,
                                       None if velocities is None or due is None else due,
                                       mask=mask)

    def wheel_positions(self):
        """Current wheel angles (rad), (left, right)."""
        return self.world.joint_positions()[6:8]

    def reset(self):
        """Everything back to the start: robot at the origin, head home, scenario time 0.

        Simulated time keeps running (a clock must not go backwards).
        """
        self.world.reset()
        self.world.time = self.time
        self.stepper.reset(time=self.time)
        self.scenario_start = self.time
        self._override = None
        self._place_target()

    # -- stepping ----------------------------------------------------------------------------

    def _make_tickers(self):
        return {name: Ticker(1.0 / rate, start=self.dt) for name, rate in self.rates.items()}

    def _place_target(self):
        p = self._override if self._override is not None else self.scenario.position(
            self.scenario_time)
        self.world.set_target_position(p)

    def step(self):
        """Advance one physics step; returns the :class:`Due` publications of the new instant."""
        # The head joints stay where the steppers were at the start of the step and are put
        # where they are at its end (kinematic).
        self._step_index += 1
        self.time = self._step_index * self.dt
        self.world.step(head=self.stepper.state(self.time))
        self._place_target()
        return Due(clock=self._tickers['clock'].due(self.time),
                   joint_state=self._tickers['joint_state'].due(self.time),
                   camera=self._tickers['camera'].due(self.time))

    def joint_state(self):
        """``(names, positions rad, velocities rad/s)`` of all 8 joints at this instant."""
        return (HEAD_JOINTS + WHEEL_JOINTS, self.world.joint_positions(),
                self.world.joint_velocities())

    def render(self):
        """``(left_rgb, right_rgb)`` (H, W, 3) uint8 at this instant."""
        return self.world.render_stereo()

    def close(self):
        """Release the physics server."""
        self.world.close()


class Pacer:
    """Sleeps so that simulated time runs at ``real_time_factor`` times the wall clock.

    When the loop falls behind by more than ``max_lag`` wall seconds it re-anchors instead of
    running fast to catch up: simulated time then simply runs slower (RTF < 1).
    """

    def __init__(self, real_time_factor=1.0, max_lag=0.1, clock=_time.monotonic,
                 sleep=_time.sleep):
        if not (math.isfinite(real_time_factor) and real_time_factor > 0.0):
            raise ValueError(f'real_time_factor must be > 0, got {real_time_factor!r}')
        self.real_time_factor = float(real_time_factor)
        self.max_lag = float(max_lag)
        self._clock = clock
        self._sleep = sleep
        self._anchor = None

    def reset(self, sim_time):
        """Anchor the pacing at ``sim_time`` (s) now."""
        self._anchor = (self._clock(), float(sim_time))

    def wait(self, sim_time):
        """Block until the wall clock reaches ``sim_time`` (s); returns the seconds slept."""
        if self._anchor is None:
            self.reset(sim_time)
            return 0.0
        wall0, sim0 = self._anchor
        due = wall0 + (sim_time - sim0) / self.real_time_factor
        now = self._clock()
        if due > now:
            self._sleep(due - now)
            return due - now
        if now - due > self.max_lag:
            self.reset(sim_time)
        return 0.0


class RateMeter:
    """Achieved figures over a sliding wall-clock window: real-time factor, event rates."""

    def __init__(self, window=5.0, clock=_time.monotonic):
        self.window = float(window)
        self._clock = clock
        self._samples = deque()  # (wall, sim)
        self._events = {}
        self._durations = {}

    def tick(self, sim_time):
        """Record the simulated time (s) reached now."""
        now = self._clock()
        self._samples.append((now, float(sim_time)))
        while self._samples and now - self._samples[0][0] > self.window:
            self._samples.popleft()

    def event(self, name, duration=None):
        """Record one ``name`` event now, optionally with how long it took (s)."""
        now = self._clock()
        q = self._events.setdefault(name, deque())
        q.append(now)
        while q and now - q[0] > self.window:
            q.popleft()
        if duration is not None:
            d = self._durations.setdefault(name, deque())
            d.append((now, float(duration)))
            while d and now - d[0][0] > self.window:
                d.popleft()

    def real_time_factor(self):
        """Simulated seconds per wall second over the window (NaN before two samples)."""
        if len(self._samples) < 2:
            return math.nan
        (w0, s0), (w1, s1) = self._samples[0], self._samples[-1]
        return (s1 - s0) / (w1 - w0) if w1 > w0 else math.nan

    def rate(self, name):
        """Events per wall second over the window."""
        q = self._events.get(name)
        if not q or len(q) < 2:
            return 0.0
        return (len(q) - 1) / (q[-1] - q[0]) if q[-1] > q[0] else 0.0

    def mean_duration(self, name):
        """Mean duration (s) of the ``name`` events in the window (NaN if none)."""
        d = self._durations.get(name)
        if not d:
            return math.nan
        return float(np.mean([x for _, x in d]))
