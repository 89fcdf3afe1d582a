"""The simulation loop's logic: world, controllers, steppers, wheel servos, scenario and
schedules. No rclpy.

:class:`Simulation` is the hardware and its ros2_control layer: two joint_trajectory_controllers
(:mod:`sim_bridge.jtc`, one for the six head joints, one for the two wheels) updated at every
physics step, the stepper drivers and the wheel servos below them following their output, and
joint_state_broadcasters (one for all joints, or one for the head and one for the wheels, each
at its own rate). It advances everything by one fixed physics step at a time and says which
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

from head_kinematics.description import ALL_JOINTS, HEAD_JOINTS, load_description

from .jtc import JointTrajectoryController, JtcParams
from .scenarios import make_scenario, SCENARIOS
from .stepper import StepperBank
from .world import SimWorld

__all__ = ['Ticker', 'Due', 'Simulation', 'Pacer', 'RateMeter', 'JOINT_STATE_LAYOUTS']

#: How the joint states are published: ``single``, one broadcaster for every joint (one
#: controller manager); ``split``, one for the head and one for the wheels at their own rates
#: (a head and a base on separate hardware).
JOINT_STATE_LAYOUTS = ('single', 'split')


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
    """What to publish at this instant: ``joint_states`` names the broadcasters due
    (``'all'``, or ``'head'`` and ``'wheels'``; see :meth:`Simulation.joint_state`)."""

    clock: bool = False
    joint_states: tuple = ()
    camera: bool = False

    @property
    def joint_state(self):
        """True if any joint state is due."""
        return bool(self.joint_states)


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
    joint_state_layout : str
        One of :data:`JOINT_STATE_LAYOUTS`; with ``split`` the head's joint states come at
        ``joint_state_rate`` and the wheels' at ``wheel_joint_state_rate``.
    joint_names : sequence of str, optional
        The robot's names of the 8 joints, in the order of ``ALL_JOINTS`` (the controllers'
        joints and the joint states use them).
    stepper_velocity : bool
        The steppers report a velocity; False: NaN, as open-loop steppers with a position
        state interface only (the head controller then has no velocity state either).
    extra_joints : sequence of str
        Further joints the broadcaster reports (casters, a torso): position 0, the rest NaN.
    head_controller, wheel_controller : JtcParams
        The two joint_trajectory_controllers' parameters (Jazzy's defaults by default).
    controller_rate : float
        The controller manager's update rate (Hz): the controllers read the joints, sample
        their trajectories and command the drivers this often; the drivers run at the physics
        rate in between.
    """

    def __init__(self, description=None, physics_rate=240.0, camera_rate=30.0,
                 joint_state_rate=120.0, clock_rate=120.0, target_type='sphere',
                 scenario='static', scenario_params=None, joint_state_layout='single',
                 wheel_joint_state_rate=50.0, joint_names=None, stepper_velocity=False,
                 extra_joints=(), head_controller=JtcParams(), wheel_controller=JtcParams(),
                 controller_rate=120.0):
        for name, rate in (('physics_rate', physics_rate), ('camera_rate', camera_rate),
                           ('joint_state_rate', joint_state_rate), ('clock_rate', clock_rate),
                           ('wheel_joint_state_rate', wheel_joint_state_rate),
                           ('controller_rate', controller_rate)):
            if not (math.isfinite(rate) and rate > 0.0):
                raise ValueError(f'{name} must be a positive rate in Hz, got {rate!r}')
        if joint_state_layout not in JOINT_STATE_LAYOUTS:
            raise ValueError(f'joint_state_layout must be one of {JOINT_STATE_LAYOUTS}, got '
                             f'{joint_state_layout!r}')
        rates = [camera_rate, joint_state_rate, clock_rate, controller_rate]
        if joint_state_layout == 'split':
            rates.append(wheel_joint_state_rate)
        if physics_rate < max(rates):
            raise ValueError('physics_rate must be at least the publication rates')
        names = tuple(ALL_JOINTS if joint_names is None else joint_names)
        extra = tuple(extra_joints)
        if (len(names) != len(ALL_JOINTS) or len(set(names + extra)) != len(names + extra) or
                not all(isinstance(n, str) and n for n in names + extra)):
            raise ValueError(f'joint_names must be {len(ALL_JOINTS)} distinct names (in the '
                             f'order {list(ALL_JOINTS)}) and extra_joints others, got '
                             f'{list(names)} and {list(extra)}')
        self.joint_names = names
        self.extra_joints = extra
        self.layout = joint_state_layout
        self.stepper_velocity = bool(stepper_velocity)
        self.description = description if description is not None else load_description()
        self.dt = 1.0 / float(physics_rate)
        self.rates = {'camera': float(camera_rate), 'clock': float(clock_rate)}
        if self.layout == 'single':
            self.rates['joint_state:all'] = float(joint_state_rate)
        else:
            self.rates['joint_state:head'] = float(joint_state_rate)
            self.rates['joint_state:wheels'] = float(wheel_joint_state_rate)
        self.world = SimWorld(self.description, dt=self.dt, target_type=target_type)
        self.stepper = StepperBank.from_description(self.description, HEAD_JOINTS, dt=self.dt)
        self.head_controller = JointTrajectoryController(
            names[:6], head_controller, has_velocity_state=self.stepper_velocity,
            name='head_controller', update_period=1.0 / controller_rate)
        self.wheel_controller = JointTrajectoryController(
            names[6:], wheel_controller, has_velocity_state=True, name='wheel_controller',
            update_period=1.0 / controller_rate, angle_wraparound=None)
        self._controllers = Ticker(1.0 / controller_rate)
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

    def command_head(self, msg):
        """A head trajectory (:class:`~sim_bridge.jtc.TrajectoryMsg`) for the head controller.

        Returns ``(reason, clamped)``: the controller's reason for rejecting it (None when
        accepted), and the names of the joints some point of an accepted one puts outside
        their range (the steppers clamp those).
        """
        reason = self.head_controller.receive(msg, self.time)
        if reason is not None:
            return reason, []
        clamped = set()
        index = {n: i for i, n in enumerate(self.joint_names[:6])}
        for point in msg.points:
            for name, value in zip(msg.joint_names, point.positions):
                i = index[name]
                if not self.stepper.lower[i] <= value <= self.stepper.upper[i]:
                    clamped.add(name)
        return None, sorted(clamped)

    def command_wheels(self, msg, max_jump=math.inf):
        """A wheel trajectory (:class:`~sim_bridge.jtc.TrajectoryMsg`) for the wheel
        controller; returns the reason it was rejected, or None.

        Besides the controller's own rules, a point more than ``max_jump`` rad from its wheel's
        angle is refused: no driver means that.
        """
        angles = dict(zip(self.joint_names[6:], self.wheel_positions()))
        for k, point in enumerate(msg.points):
            for name, value in zip(msg.joint_names, point.positions):
                if name in angles and abs(value - angles[name]) > max_jump:
                    return (f'point {k} puts {name} at {value:.3f} rad, '
                            f'{abs(value - angles[name]):.1f} rad from the wheel angle (more '
                            f'than {max_jump:g} rad)')
        return self.wheel_controller.receive(msg, self.time)

    def hold_wheels(self, held):
        """Block the wheels (``held`` true), as an obstacle would, or let them go."""
        self.world.hold_wheels(held)

    def wheel_positions(self):
        """Current wheel angles (rad), (left, right)."""
        return self.world.joint_positions()[6:8]

    def reset(self):
        """Everything back to the start: robot at the origin, head home, scenario time 0.

        Simulated time keeps running (a clock must not go backwards).
        """
        self.world.reset()
        self.world.time = self.time
        self.stepper.reset()
        self.head_controller.reset(np.zeros(6))
        self.wheel_controller.reset(self.wheel_positions())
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
        """Advance one physics step; returns the :class:`Due` publications of the new instant.

        The controllers update at the start of the step when their update is due (the
        controller manager's read, update, write, at ``controller_rate``), from the state
        measured then; the steppers and wheel servos follow their output every step. The head
        joints stay where the steppers were at the start of the step and are put where they
        are at its end (kinematic).
        """
        now = self.time
        if self._controllers.due(now):
            q, qd = self.world.joint_positions(), self.world.joint_velocities()
            head = self.head_controller.update(now, q[:6],
                                               qd[:6] if self.stepper_velocity else None)
            self.stepper.command(head.positions, head.velocities)
            wheels = self.wheel_controller.update(now, q[6:8], qd[6:8])
            self.world.set_wheel_reference(wheels.positions, wheels.velocities)
        self._step_index += 1
        self.time = self._step_index * self.dt
        self.world.step(head=self.stepper.advance())
        self._place_target()
        return Due(clock=self._tickers['clock'].due(self.time),
                   joint_states=tuple(name.split(':')[1] for name in self.rates
                                      if name.startswith('joint_state:') and
                                      self._tickers[name].due(self.time)),
                   camera=self._tickers['camera'].due(self.time))

    def joint_state(self, group='all'):
        """``(names, positions rad, velocities rad/s, efforts)`` of a broadcaster at this
        instant: ``'all'`` joints, the ``'head'`` or the ``'wheels'``.

        Names are the robot's (``joint_names``); extra joints come with the wheels (or all),
        at position 0. Velocities are NaN where a joint has no velocity state (steppers,
        unless ``stepper_velocity``), efforts are NaN (no joint reports effort).
        """
        q, qd = self.world.joint_positions(), self.world.joint_velocities()
        if not self.stepper_velocity:
            qd = qd.copy()
            qd[:6] = math.nan
        take = {'all': slice(0, 8), 'head': slice(0, 6), 'wheels': slice(6, 8)}[group]
        names = self.joint_names[take]
        positions, velocities = list(q[take]), list(qd[take])
        if group != 'head' and self.extra_joints:
            names = names + self.extra_joints
            positions += [0.0] * len(self.extra_joints)
            velocities += [math.nan] * len(self.extra_joints)
        return names, positions, velocities, [math.nan] * len(names)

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
