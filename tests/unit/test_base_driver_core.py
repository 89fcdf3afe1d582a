"""The driver logic against wheels under a trajectory controller: goals, resends, stops,
cmd_vel, bad input, watchdog.

The wheels here follow the driver's messages as Jazzy's joint_trajectory_controller samples
them (cubic from the wheels' state at the message's arrival to its first point, cubic between
points, the last point held), tracking that reference with its velocity fed forward and a
proportional correction (time constant 20 ms), so what the driver measures trails what it
commands a little, as on the real servos.
"""

import dataclasses
import math

from base_driver.diff_drive import DiffDrive, limits_from_base, MotionLimits
from base_driver.driver import (BaseDriverCore, BRAKE_SAMPLE, DriverSettings, GOAL, IDLE,
                               parse_goal, REST_HOLD, STOP, VELOCITY)
from base_driver.odometry import arc_step, quaternion_from_yaw
from head_kinematics.description import load_description
import numpy as np
import pytest
from support.trajectory_reference import TrajectoryReference

BASE = load_description().base
DRIVE = DiffDrive.from_base(BASE)
BOUNDS = {k: v for k, (v, _) in limits_from_base(BASE).items()}
LIMITS = MotionLimits(BOUNDS['linear_velocity'], 1.0, 1.5, 2.5, BOUNDS['stop_deceleration'])
SETTINGS = DriverSettings()
TICK = 0.02          # driver period, s
READING = 0.01       # joint_states period, s
LAG = 0.02           # time constant of the wheels' correction toward the reference, s
SUBSTEP = 0.001      # s, integration step of the wheels


class Rig:
    """A driver, its wheels under a trajectory controller (no slip) and the true base pose
    they roll. ``blocked`` wheels do not turn at all; while ``accepting`` is false the
    controller drops the messages (it stalled); while ``ticking`` is false the driver is dead.
    ``messages`` lists every tick as (time s, TickOutput, wheel angles rad and rates rad/s
    then, the commanded wheel angles and rates at the tick)."""

    def __init__(self, t0=100.0, settings=SETTINGS):
        self.core = BaseDriverCore(DRIVE, LIMITS, BASE.wheel_max_velocity, settings)
        self.t = t0
        self.place(np.array([3.0, -1.0]))        # wheels need not start at zero
        self.pose = (0.0, 0.0, 0.0)
        self.readings = True
        self.blocked = np.zeros(2, dtype=bool)
        self.accepting = True
        self.ticking = True
        self.commands = []
        self.messages = []
        self.events = []
        self.run(0.1)

    def place(self, wheels):
        """The wheels at ``wheels`` (rad), at rest, the controller holding them there."""
        self.wheels = np.array(wheels, float)
        self.velocity = np.zeros(2)
        self.setpoints = self.wheels.copy()
        self.controller = TrajectoryReference(self.t, self.wheels, self.velocity)

    def receive(self, out):
        """The driver's message arrives now."""
        self.controller = TrajectoryReference(self.t, self.wheels, self.velocity,
                                              out.points)
        self.setpoints = np.array(out.setpoints)

    def _roll(self):
        t = self.t
        for _ in range(int(round(READING / SUBSTEP))):
            t += SUBSTEP
            ref, feed_forward = self.controller.sample(t)
            self.velocity = np.where(self.blocked, 0.0,
                                     feed_forward + (ref - self.wheels) / LAG)
            step = self.velocity * SUBSTEP
            self.pose = arc_step(*self.pose, *DRIVE.body_increments(*step))
            self.wheels = self.wheels + step

    def run(self, duration, every_tick=None):
        for _ in range(int(round(duration / READING))):
            self._roll()
            self.t = round(self.t + READING, 9)
            if self.readings:
                assert self.core.on_joint_state(self.t, self.t, *self.wheels,
                                                *self.velocity) is None
            if self.ticking and round(self.t / TICK, 6).is_integer():
                if every_tick:
                    every_tick(self)
                out = self.core.tick(self.t)
                if out is not None:
                    if self.accepting:
                        self.receive(out)
                    self.events += out.events
                    self.messages.append((
                        self.t, out, self.wheels.copy(), self.velocity.copy(),
                        np.array(self.core.setpoints),
                        np.array(DRIVE.wheel_rates(self.core.linear, self.core.angular))))
                    self.commands.append((self.t, *out.setpoints, self.core.linear,
                                          self.core.angular))

    def goal(self, yaw, distance, stamp=None):
        return self.core.on_goal(self.t, self.t if stamp is None else stamp, yaw, distance)

    def settle(self, duration=3.0):
        self.run(duration)
        return self.pose


def test_quarter_turn_goal_moves_the_wheels_by_the_papers_angles():
    rig = Rig()
    start = rig.setpoints.copy()
    assert rig.goal(math.pi / 2, 0.0) == (True, 'new')
    rig.settle(3.0)
    assert rig.core.mode == IDLE
    left, right = DRIVE.wheel_angles_for_rotation(math.pi / 2)
    assert rig.setpoints - start == pytest.approx([left, right], abs=1e-9)
    assert rig.pose[2] == pytest.approx(math.pi / 2, abs=1e-4)
    assert math.hypot(rig.pose[0], rig.pose[1]) < 1e-6


def test_straight_goal_moves_both_wheels_by_2l_over_dw():
    rig = Rig()
    start = rig.setpoints.copy()
    rig.goal(0.0, 1.0)
    rig.settle(4.0)
    angle = DRIVE.wheel_angles_for_straight(1.0)[0]
    assert rig.setpoints - start == pytest.approx([angle, angle], abs=1e-9)
    assert rig.pose == pytest.approx((1.0, 0.0, 0.0), abs=1e-4)


def test_rotate_then_drive_ends_on_the_goal():
    rig = Rig()
    rig.goal(math.radians(-60.0), 0.8)
    rig.settle(5.0)
    heading = math.radians(-60.0)
    assert rig.pose == pytest.approx((0.8 * math.cos(heading), 0.8 * math.sin(heading),
                                      heading), abs=1e-3)


def test_resending_the_goal_every_cycle_does_not_double_count():
    # A controller that knows where the goal is resends, every 1/30 s, the remaining motion
    # relative to the base pose at its stamp (with 50 ms of latency).
    goal_heading = math.radians(50.0)
    goal_xy = 1.5 * np.array([math.cos(goal_heading), math.sin(goal_heading)])
    rig = Rig()
    history = []

    def resend(r):
        history.append((r.t, r.pose))
        if len(history) < 4 or round(r.t * 30) % 1:
            return
        stamp, (x, y, theta) = history[-3]
        if theta < goal_heading - 1e-3:
            yaw, distance = goal_heading - theta, float(np.linalg.norm(goal_xy - (x, y)))
        else:
            yaw, distance = goal_heading - theta, float(
                np.dot(goal_xy - (x, y), (math.cos(goal_heading), math.sin(goal_heading))))
        accepted, _ = r.core.on_goal(r.t, stamp, yaw, distance)
        assert accepted

    first = float(np.linalg.norm(goal_xy))
    rig.goal(goal_heading, first)
    rig.run(6.0, every_tick=resend)
    rig.settle(2.0)
    assert rig.pose[2] == pytest.approx(goal_heading, abs=1e-4)
    assert float(np.linalg.norm(rig.pose[:2] - goal_xy)) < 1e-3


def test_newer_goal_mid_motion_keeps_the_commanded_velocity_continuous():
    rig = Rig()
    rig.goal(0.0, 2.0)
    rig.run(1.0)
    rig.goal(0.0, 0.5)        # relative to here: shorter than the running goal
    rig.settle(4.0)
    v = np.array(rig.commands)[:, 3]
    assert np.max(np.abs(np.diff(v))) <= LIMITS.linear_acceleration * TICK + 1e-9
    # It went on from here, not from where the first goal started.
    assert rig.pose[0] > 0.5


def test_goal_within_the_deadband_does_not_move_the_base():
    rig = Rig()
    before = rig.setpoints.copy()
    assert rig.goal(0.5 * SETTINGS.goal_yaw_deadband, 0.0) == (True, 'unchanged')
    assert rig.goal(0.0, 0.5 * SETTINGS.goal_distance_deadband) == (True, 'unchanged')
    rig.run(1.0)
    assert np.array_equal(rig.setpoints, before)


def test_zero_goal_stops_and_holds():
    rig = Rig()
    rig.goal(0.0, 3.0)
    rig.run(1.5)
    assert rig.goal(0.0, 0.0) == (True, 'stop')
    rig.run(1.0)
    assert rig.core.mode == IDLE
    held = rig.setpoints.copy()
    rig.run(1.0)
    assert np.array_equal(rig.setpoints, held)
    assert rig.pose[0] < 3.0 - 0.5


# The stop from 0.5 m/s at stop_deceleration, s.
STOP_TIME = 0.5 / LIMITS.stop_deceleration
AT_REST_BY_TIMEOUT = [True, False]
MODE_IDS = ['at rest by the timeout', 'braking from the timeout']


@pytest.mark.parametrize('by_timeout', AT_REST_BY_TIMEOUT, ids=MODE_IDS)
def test_cmd_vel_runs_then_stops_by_or_after_the_timeout(by_timeout):
    settings = dataclasses.replace(SETTINGS, stop_by_cmd_vel_timeout=by_timeout)
    rig = Rig(settings=settings)
    sent = []

    def command(r):
        if r.t < 101.2:
            sent.append(r.t)
            assert r.core.on_cmd_vel(r.t, (0.5, 0.0, 0.0), (0.0, 0.0, 0.0))[0]

    rig.run(1.1, every_tick=command)
    assert rig.core.linear == pytest.approx(0.5)
    rig.run(2.0)
    c = np.array(rig.commands)
    last = sent[-1]
    moving = c[c[:, 3] != 0.0, 0]
    full_speed = c[(c[:, 0] > last) & np.isclose(c[:, 3], 0.5), 0]
    # Braking starts within a tick of its instant and lasts the stop's time.
    brake_at = last + settings.cmd_vel_timeout - (STOP_TIME if by_timeout else 0.0)
    assert brake_at - TICK - 1e-9 <= full_speed.max() <= brake_at + 1e-9
    assert moving.max() <= brake_at + STOP_TIME + 1e-9
    if by_timeout:      # at rest when the command expires: the last tick moving is before it
        assert moving.max() < last + settings.cmd_vel_timeout
    assert rig.core.mode == IDLE
    # The published set-points (one period ahead) hold still from then on.
    held = np.array([cmd[1:3] for cmd in rig.commands if cmd[0] >= moving.max() + TICK])
    assert len(held) > 10 and np.ptp(held, axis=0).max() == 0.0


@pytest.mark.parametrize('by_timeout', AT_REST_BY_TIMEOUT, ids=MODE_IDS)
@pytest.mark.parametrize('age', [None, 0.2], ids=['Twist', 'TwistStamped 0.2 s old'])
def test_cmd_vel_timeout_counts_from_arrival_or_stamp(age, by_timeout):
    # The silence counts from when a Twist arrived (node clock) or from a TwistStamped's
    # stamp; braking begins on the first control tick after its instant, not a tick later.
    settings = dataclasses.replace(SETTINGS, stop_by_cmd_vel_timeout=by_timeout)
    rig = Rig(settings=settings)
    stamps = []

    def command(r):
        if r.t < 101.2:
            stamp = None if age is None else r.t - age
            stamps.append(r.t if age is None else stamp)
            assert r.core.on_cmd_vel(r.t, (0.5, 0.0, 0.0), (0.0, 0.0, 0.0), stamp)[0]

    rig.run(1.1, every_tick=command)
    rig.run(1.0)
    c = np.array(rig.commands)
    brake_at = stamps[-1] + settings.cmd_vel_timeout - (STOP_TIME if by_timeout else 0.0)
    held = c[(c[:, 0] > stamps[-1]) & (c[:, 0] <= brake_at + 1e-9), 3]
    assert len(held) >= 2 and np.allclose(held, 0.5)
    braking = c[(c[:, 0] > stamps[-1]) & (c[:, 3] < 0.5 - 1e-9), 0]
    assert brake_at < braking.min() <= brake_at + TICK + 1e-9


def test_cmd_vel_too_sparse_to_keep_the_speed_warns_and_is_obeyed():
    # Every 0.45 s: within cmd_vel_timeout, but later than the braking that has the base at rest
    # by then begins. Each command is obeyed from wherever the braking got, with a warning.
    rig = Rig()
    warnings = []

    def command(r):
        if r.t < 102.0 and round((r.t - 100.1) / 0.44, 6).is_integer():
            assert r.core.on_cmd_vel(r.t, (0.5, 0.0, 0.0), (0.0, 0.0, 0.0))[0]

    tick = rig.core.tick

    def recorded_tick(now):
        out = tick(now)
        if out is not None:
            warnings.extend(text for level, text in out.events if level == 'warn')
        return out

    rig.core.tick = recorded_tick
    rig.run(2.5, every_tick=command)
    assert warnings and all('publish cmd_vel more often' in w for w in warnings)
    assert 'every 0.37 s at least' in warnings[0]
    assert rig.core.mode == IDLE and rig.core.linear == 0.0
    # A stream fast enough raises none.
    rig = Rig()
    rig.core.tick = recorded_tick
    warnings.clear()
    rig.run(1.0, every_tick=lambda r: r.core.on_cmd_vel(r.t, (0.5, 0.0, 0.0), (0.0, 0.0, 0.0)))
    assert warnings == []


def test_published_set_points_are_the_motion_one_command_period_ahead():
    # Each tick publishes where the wheels are to be a command period later (time_from_start),
    # foreseeing a cmd_vel timeout that falls in it: it is what the next tick commands, through
    # the ramp up, the timeout and the stop (only a command that comes meanwhile, as the first
    # one, cannot be foreseen).
    rig = Rig()
    start = rig.t
    commanded = {}
    tick = rig.core.tick

    def recorded_tick(now):
        out = tick(now)
        commanded[round(now, 6)] = rig.core.setpoints
        return out

    rig.core.tick = recorded_tick

    def command(r):
        if r.t < 100.9:
            # Stamped between two ticks, so the timeout falls between two as well.
            assert r.core.on_cmd_vel(r.t, (0.4, 0.0, 0.0), (0.0, 0.0, 0.5), r.t - 0.007)[0]

    rig.run(1.6, every_tick=command)
    published = {round(c[0], 6): c[1:3] for c in rig.commands}
    pairs = [(published[t], commanded[round(t + SETTINGS.command_period, 6)])
             for t in sorted(published)
             if t > start + TICK and round(t + SETTINGS.command_period, 6) in commanded]
    assert len(pairs) > 60
    assert max(abs(c[i] - p[i]) for p, c in pairs for i in (0, 1)) < 1e-9
    # It moved and stopped: the check compared motion, not a base at rest.
    assert np.ptp([p[0] for p, _ in pairs]) > 1.0

def test_newest_source_wins():
    rig = Rig()
    rig.goal(math.pi, 0.0)
    rig.run(0.3)
    assert rig.core.on_cmd_vel(rig.t, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))[0]
    assert rig.core.target is None
    rig.run(0.3)
    # The turn was abandoned: the base braked within the limits and came to rest.
    assert rig.core.angular == 0.0
    assert 0.0 < rig.pose[2] < math.pi / 2
    rig.core.on_cmd_vel(rig.t, (0.3, 0.0, 0.0), (0.0, 0.0, 0.0))
    rig.run(0.2)
    assert rig.goal(0.0, 0.0) == (True, 'stop')
    assert rig.core.velocity_target == (0.0, 0.0)
    assert rig.core.mode == STOP


def test_cmd_vel_is_clamped_and_reported():
    rig = Rig()
    accepted, note = rig.core.on_cmd_vel(rig.t, (5.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert accepted and 'clamped' in note
    assert rig.core.velocity_target[0] == pytest.approx(LIMITS.linear_velocity)


def goal_pose(x=0.0, y=0.0, z=0.0, yaw=0.0, q=None, frame='base_link'):
    return frame, (x, y, z), q if q is not None else quaternion_from_yaw(yaw)


def test_parse_goal_reads_yaw_and_distance():
    assert parse_goal(*goal_pose(x=1.5, yaw=0.7), SETTINGS) == pytest.approx((0.7, 1.5))
    assert parse_goal(*goal_pose(x=-0.4, yaw=-3.0), SETTINGS) == pytest.approx((-3.0, -0.4))


@pytest.mark.parametrize('pose, reason', [
    (goal_pose(x=math.nan), 'non-finite'),
    (goal_pose(yaw=0.3, q=(0.0, 0.0, math.inf, 1.0)), 'non-finite'),
    (goal_pose(x=SETTINGS.max_goal_distance + 0.1), 'max_goal_distance'),
    (goal_pose(x=1.0, frame='odom'), 'frame_id'),
    (goal_pose(x=1.0, frame=''), 'frame_id'),
    (goal_pose(q=(0.0, 0.0, 0.0, 0.9)), 'norm'),
    (goal_pose(q=(0.0, 0.0, 0.0, 0.0)), 'norm'),
    (goal_pose(q=(math.sin(0.1), 0.0, 0.0, math.cos(0.1))), 'tilts'),
    (goal_pose(x=1.0, y=0.2), 'moves only along x'),
])
def test_bad_goal_is_refused(pose, reason):
    with pytest.raises(ValueError, match=reason):
        parse_goal(*pose, SETTINGS)


@pytest.mark.parametrize('stamp_offset, reason', [
    (SETTINGS.max_future_stamp + 0.05, 'future'),
    (-SETTINGS.goal_max_age - 0.05, 'old'),
    (None, 'zero stamp'),
])
def test_goal_with_an_implausible_stamp_moves_nothing(stamp_offset, reason):
    rig = Rig()
    before = rig.setpoints.copy()
    stamp = 0.0 if stamp_offset is None else rig.t + stamp_offset
    accepted, text = rig.goal(1.0, 1.0, stamp=stamp)
    assert not accepted and reason in text
    rig.run(1.0)
    assert np.array_equal(rig.setpoints, before)


def test_goal_older_than_the_odometry_is_refused():
    rig = Rig()        # 0.1 s of odometry so far
    accepted, text = rig.goal(1.0, 0.0, stamp=rig.t - 0.5)
    assert not accepted and 'history' in text


def test_bad_cmd_vel_moves_nothing():
    rig = Rig()
    before = rig.setpoints.copy()
    assert rig.core.on_cmd_vel(rig.t, (math.nan, 0, 0), (0, 0, 0)) == (False, 'non-finite value')
    assert not rig.core.on_cmd_vel(rig.t, (0.5, 0, 0), (0, 0, 0), stamp=rig.t - 1.0)[0]
    assert not rig.core.on_cmd_vel(rig.t, (0.5, 0, 0), (0, 0, 0), stamp=rig.t + 1.0)[0]
    rig.run(1.0)
    assert np.array_equal(rig.setpoints, before)


def test_bad_joint_states_are_dropped():
    rig = Rig()
    core = rig.core
    assert 'future' in core.on_joint_state(rig.t, rig.t + 1.0, 0.0, 0.0)
    assert 'old' in core.on_joint_state(rig.t, rig.t - 1.0, 0.0, 0.0)
    assert 'not newer' in core.on_joint_state(rig.t, rig.t, 0.0, 0.0)
    assert 'non-finite' in core.on_joint_state(rig.t, rig.t + 0.001, math.nan, 0.0)
    assert core.odometry.pose == pytest.approx((0.0, 0.0, 0.0))


def test_no_commands_before_the_first_joint_states():
    core = BaseDriverCore(DRIVE, LIMITS, BASE.wheel_max_velocity, SETTINGS)
    assert core.tick(5.0) is None
    assert core.on_goal(5.0, 5.0, 1.0, 0.0) == (False, 'no joint_states yet')
    assert not core.on_cmd_vel(5.0, (0.1, 0, 0), (0, 0, 0))[0]
    assert core.on_joint_state(5.0, 5.0, 2.0, -3.0) is None
    assert core.tick(5.02).setpoints == (2.0, -3.0)    # holds the wheels where they are


def test_watchdog_stops_the_base_when_joint_states_stop():
    rig = Rig()
    rig.goal(0.0, 3.0)
    rig.run(1.0)
    rig.readings = False
    events = []
    for _ in range(100):
        rig.t = round(rig.t + TICK, 9)
        out = rig.core.tick(rig.t)
        events += out.events
        rig.setpoints = np.array(out.setpoints)
    assert any(level == 'warn' and 'stale' in text for level, text in events)
    assert rig.core.linear == 0.0 and rig.core.mode == IDLE
    held = rig.setpoints.copy()
    assert rig.core.tick(rig.t + TICK).setpoints == tuple(held)
    assert rig.core.on_goal(rig.t, rig.t, 0.5, 0.0) == (False, 'joint_states stale')
    assert not rig.core.on_cmd_vel(rig.t, (0.2, 0, 0), (0, 0, 0))[0]
    # Fresh readings again: commands are taken again.
    rig.readings = True
    rig.run(0.2)
    assert rig.goal(0.5, 0.0) == (True, 'new')
    assert rig.core.mode == GOAL


def test_clock_restart_starts_over():
    rig = Rig(t0=50.0)
    rig.goal(0.0, 1.0)
    rig.run(0.5)
    # A simulator reset: time restarts near zero, the wheels are back at zero.
    core = rig.core
    assert core.tick(0.02) is None
    assert core.on_joint_state(0.03, 0.03, 0.0, 0.0) is None
    out = core.tick(0.04)
    assert out.setpoints == (0.0, 0.0) and core.mode == IDLE


@pytest.mark.parametrize('source', ['goal', 'cmd_vel'])
def test_a_forward_clock_jump_stops_the_motion_and_a_new_command_drives_again(source):
    """Forward by 5 s mid-motion (a bag played from later on): the goal or cmd_vel being obeyed
    is too old on the new timeline, and the base comes to rest whichever comes first after the
    jump, the readings or the tick; odometry goes on."""
    rig = Rig()
    if source == 'goal':
        rig.goal(0.0, 3.0)
    else:
        assert rig.core.on_cmd_vel(rig.t, (0.5, 0, 0), (0, 0, 0), stamp=rig.t)[0]
    rig.run(0.4)
    speed = rig.core.linear
    assert speed > 0.2
    pose = rig.core.odometry.pose
    # What the last trajectory still had the wheels roll: its horizon, then its braking tail.
    tail = (speed * SETTINGS.trajectory_horizon + speed ** 2 / (2 * LIMITS.stop_deceleration)) \
        * 2.0 / BASE.wheel_diameter
    rig.t = round(rig.t + 5.0, 9)
    rig.core.on_clock_jump(rig.t, 5.0)
    assert rig.core.mode not in (GOAL, VELOCITY)
    rig.controller = TrajectoryReference(rig.t, rig.wheels, np.zeros(2))  # ran to its end
    rig.velocity = np.zeros(2)
    start = rig.wheels.copy()
    rig.run(1.0)
    assert rig.core.mode == IDLE and rig.core.linear == 0.0
    assert np.all(np.abs(rig.wheels - start) <= tail + 0.02), (rig.wheels - start, tail)
    assert rig.core.odometry.pose[0] >= pose[0]     # the same odometry frame
    assert rig.goal(0.0, 0.5) == (True, 'new')
    rig.run(0.5)
    assert rig.core.linear > 0.1


def stream_goals(rig, heading_at, duration, noise=0.0, seed=0, gap=None):
    """Resend turn-only goals at 30 Hz toward ``heading_at(t)``, computed from the true pose
    50 ms before (the controller's latency); none while ``gap[0] <= t < gap[1]``."""
    rng = np.random.default_rng(seed)
    history = []
    state = {'next': rig.t}

    def resend(r):
        history.append((r.t, r.pose))
        if r.t < state['next'] or len(history) < 4:
            return
        state['next'] += 1.0 / 30.0
        if gap is not None and gap[0] <= r.t < gap[1]:
            return
        stamp, (_, _, theta) = history[-4]
        assert r.core.on_goal(r.t, stamp, heading_at(stamp) - theta + rng.normal(0.0, noise),
                              0.0)[0]
    rig.run(duration, every_tick=resend)


def test_resent_goals_of_a_moving_heading_are_followed_without_chatter():
    rig = Rig()
    t0, rate = rig.t, math.radians(10.0)
    stream_goals(rig, lambda t: math.radians(20.0) + rate * (t - t0), 4.0, noise=0.0005)
    c = np.array(rig.commands)
    late = c[c[:, 0] > t0 + 2.0]
    # Turning at the target's rate, steadily: no landing and restarting on every goal (that
    # would change the speed on nearly every tick), only a rare small correction.
    assert np.all(np.abs(late[:, 4] - rate) < 0.5 * rate)
    accel = np.abs(np.diff(late[:, 4])) / TICK
    assert np.mean(accel > 0.1) < 0.15
    assert np.mean(np.abs(late[:, 4] - rate) < 0.01) > 0.8
    # The commanded heading is on the moving one; the wheels trail it by their lag.
    heading_now = math.radians(20.0) + rate * (rig.t - t0)
    assert abs(rig.core.reference[2] - heading_now) < math.radians(0.1)
    assert abs(rig.pose[2] - heading_now) < rate * LAG + math.radians(0.2)
    # Within limits throughout.
    assert np.max(np.abs(np.diff(c[:, 4]))) <= LIMITS.yaw_acceleration * TICK + 1e-9
    # The stream ends: the base brakes and stays, without turning back, past the last goal
    # by what it turns until it notices (goal_stream_timeout) and brakes.
    end_heading = heading_now
    rig.settle(2.0)
    after = np.array(rig.commands)[len(c):, 4]
    assert np.all(after >= -1e-12) and after[-1] == 0.0
    overrun = (rate * (SETTINGS.goal_stream_timeout + TICK) +
               rate ** 2 / (2 * LIMITS.yaw_acceleration))
    assert 0.0 <= rig.pose[2] - end_heading < overrun + math.radians(0.2)


def test_a_gap_in_the_stream_shorter_than_its_timeout_does_not_slow_the_base():
    # The sender stalls for 0.22 s (goal_stream_timeout 0.3 s): too few goals are left in
    # the rate window for a line of their own, but they lie on the one found before.
    rig = Rig()
    t0, rate = rig.t, math.radians(10.0)
    gap = (t0 + 2.5, t0 + 2.72)
    assert gap[1] - gap[0] < SETTINGS.goal_stream_timeout
    stream_goals(rig, lambda t: math.radians(20.0) + rate * (t - t0), 4.0, noise=0.0005,
                 gap=gap)
    c = np.array(rig.commands)
    late = c[(c[:, 0] > t0 + 2.0) & (c[:, 0] < t0 + 4.0)]
    assert np.all(np.abs(late[:, 4] - rate) < 0.5 * rate), np.degrees(late[:, 4]).min()


def test_noisy_goals_of_a_heading_at_rest_do_not_move_the_base():
    rig = Rig()
    rig.goal(math.radians(30.0), 0.0)
    rig.settle(3.0)
    before = rig.setpoints.copy()
    # Scatter well inside the yaw deadband.
    stream_goals(rig, lambda t: math.radians(30.0), 2.0,
                 noise=0.2 * SETTINGS.goal_yaw_deadband, seed=5)
    assert np.array_equal(rig.setpoints, before)


def test_wheel_angle_jump_is_an_encoder_reset_not_motion():
    rig = Rig()
    rig.goal(0.0, 2.0)
    rig.run(1.0)
    pose = rig.core.odometry.pose
    # The wheels now read zero (a simulator reset puts the robot back with its wheels at 0).
    rig.place(np.zeros(2))
    rig.t = round(rig.t + READING, 9)
    assert rig.core.on_joint_state(rig.t, rig.t, 0.0, 0.0) is None
    assert rig.core.odometry.pose == pose                 # odometry did not leap
    out = rig.core.tick(rig.t)
    rig.receive(out)
    assert any(level == 'warn' and 'jumped' in text for level, text in out.events)
    assert out.setpoints == (0.0, 0.0) and rig.core.mode == IDLE
    rig.run(1.0)
    assert np.array_equal(rig.setpoints, [0.0, 0.0])      # held there, not driven back
    assert rig.core.odometry.pose == pytest.approx(pose)


def test_goal_with_a_distance_ends_tracking_and_is_done_as_asked():
    rig = Rig()
    t0, rate = rig.t, math.radians(10.0)
    stream_goals(rig, lambda t: rate * (t - t0), 1.5)
    assert rig.core.tracking is not None
    x, y, theta = rig.core.odometry.pose
    assert rig.goal(0.3, 0.5) == (True, 'new')
    assert rig.core.tracking is None
    rig.settle(4.0)
    heading = theta + 0.3
    assert rig.pose[2] == pytest.approx(heading, abs=1e-3)
    expected = (x + 0.5 * math.cos(heading), y + 0.5 * math.sin(heading))
    assert rig.pose[:2] == pytest.approx(expected, abs=2e-3)


@pytest.mark.parametrize('cause', ['stop goal', 'stale joint_states'])
def test_an_unforeseen_stop_never_sets_a_wheel_back(cause):
    # Turning slowly (0.2 rad/s: 4 cm/s at the rims, a stop of 12 ms and 0.2 mm), the stop
    # comes between two ticks, after set-points for a period of motion went out. Braking from
    # there would rest short of them and a servo following the stream would turn back.
    rig = Rig()
    rig.run(0.6, every_tick=lambda r: r.core.on_cmd_vel(r.t, (0.0, 0.0, 0.0), (0.0, 0.0, 0.2)))
    assert rig.core.angular == pytest.approx(0.2)
    rig.run(0.01)                          # between two ticks
    n = len(rig.commands)
    if cause == 'stop goal':
        assert rig.goal(0.0, 0.0) == (True, 'stop')
        rig.run(1.0)
    else:
        # The readings stop; cmd_vel goes on (and is refused once they are stale).
        rig.readings = False
        rig.run(1.0, every_tick=lambda r: r.core.on_cmd_vel(r.t, (0.0, 0.0, 0.0),
                                                            (0.0, 0.0, 0.2)))
        assert rig.core.stale
    c = np.array(rig.commands[n - 3:])
    left, right = np.diff(c[:, 1]), np.diff(c[:, 2])
    assert np.all(left <= 0.0) and np.all(right >= 0.0)       # turning left: never back
    assert left.min() < 0.0 and right.max() > 0.0              # it was moving into the stop
    assert rig.core.angular == 0.0 and rig.core.mode == IDLE
    # It held there: the last set-points are the ones published before the stop, or beyond.
    assert np.all(c[-6:, 1:3] == c[-1, 1:3])


# -- the wheel trajectories ----------------------------------------------------------------

HORIZON = round(SETTINGS.trajectory_horizon / SETTINGS.command_period)
TOLERANCE = SETTINGS.max_following_error
WHEEL_ACCELERATION = BASE.wheel_max_acceleration
RIM = DRIVE.wheel_radius


def busy_rig():
    """A rig that went through goals, cmd_vel arcs forward and back, a cmd_vel timeout and a
    stop goal while fast."""
    rig = Rig()
    rig.goal(math.radians(-60.0), 0.8)
    rig.run(3.0)

    def arcs(r):
        if r.t < rig_t0 + 1.0:
            r.core.on_cmd_vel(r.t, (0.8, 0.0, 0.0), (0.0, 0.0, 1.0))
        elif r.t < rig_t0 + 2.0:
            r.core.on_cmd_vel(r.t, (-0.6, 0.0, 0.0), (0.0, 0.0, -1.2))
    rig_t0 = rig.t
    rig.run(3.0, every_tick=arcs)          # the last one times out
    rig.goal(0.0, 3.0)
    rig.run(1.5)
    rig.goal(0.0, 0.0)
    rig.run(1.0)
    return rig


def test_every_message_runs_on_to_a_stop():
    rig = busy_rig()
    moving = 0
    for _, out, _, _, commanded, rates in rig.messages:
        times = [t for t, _, _ in out.points]
        # The commanded state at the tick, then a period on (the set-points), ...
        assert times[:2] == [0.0, pytest.approx(SETTINGS.command_period, abs=1e-12)]
        assert out.points[0][1:] == (tuple(commanded), tuple(rates))
        assert (out.setpoints, out.rates) == out.points[1][1:]
        assert all(b > a + 1e-6 for a, b in zip(times, times[1:]))      # strictly increasing
        # ... the planned motion every command period, then the braking tail; at least a
        # horizon long, so that a message that comes late by less is still taken.
        planned = [t for t in times if t <= SETTINGS.trajectory_horizon + 1e-9]
        assert all(round(t / TICK, 9).is_integer() for t in planned)
        assert times[-1] >= SETTINGS.trajectory_horizon - 1e-9
        assert out.points[-1][2] == (0.0, 0.0)                           # ends at rest
        assert all(math.isfinite(v) for _, p, r in out.points for v in (*p, *r))
        moving += out.rates != (0.0, 0.0)
    assert moving > 200
    # At rest: the wheels held, now, a period ahead and to REST_HOLD (so that it is still
    # taken however late it comes until then).
    assert rig.core.mode == IDLE
    last = rig.messages[-1][1]
    assert [t for t, _, _ in last.points] == pytest.approx([0.0, TICK, REST_HOLD])
    assert all(p == last.setpoints and v == (0.0, 0.0) for _, p, v in last.points)


def test_the_points_are_the_planned_motion():
    # Nothing new comes while a goal runs: each message's points over the horizon are where
    # the later ticks command the wheels, at the rates they command there.
    rig = Rig()
    rig.goal(math.radians(40.0), 0.6)
    start = rig.t
    rig.run(3.0)
    plan = {round(t, 6): (wheels, rates) for t, _, _, _, wheels, rates in rig.messages}
    compared = 0
    for t, out, *_ in rig.messages:
        if t <= start:         # sent before the goal came
            continue
        for tfs, positions, rates in out.points[:HORIZON + 1]:
            later = plan.get(round(t + tfs, 6))
            if later is not None:
                assert positions == pytest.approx(tuple(later[0]), abs=1e-9)
                assert rates == pytest.approx(tuple(later[1]), abs=1e-9)
                compared += 1
    assert compared > 5 * 100


def test_the_first_point_continues_the_motion():
    rig = busy_rig()
    for _, out, _, _, wheels, rates in rig.messages:
        first_rates = np.array(out.rates)
        assert np.all(np.abs(first_rates - rates) <= WHEEL_ACCELERATION * TICK + 1e-9)
        # Where the commanded motion goes in a period from there, not elsewhere.
        bound = (np.maximum(np.abs(rates), np.abs(first_rates)) +
                 WHEEL_ACCELERATION * TICK) * TICK
        assert np.all(np.abs(np.array(out.setpoints) - wheels) <= bound)


def test_no_point_asks_more_than_the_wheels_can():
    rig = busy_rig()
    for _, out, *_ in rig.messages:
        knots = [(t, np.array(p), np.array(r)) for t, p, r in out.points]
        for (t0, _, r0), (t1, _, r1) in zip(knots, knots[1:]):
            assert np.all(np.abs(r1 - r0) <= WHEEL_ACCELERATION * (t1 - t0) * (1 + 1e-9))
            assert np.all(np.abs(r1) <= BASE.wheel_max_velocity * (1 + 1e-9))


@pytest.mark.parametrize('linear, angular', [(1.0, 0.0), (0.3, 1.2)],
                         ids=['straight at full speed', 'arc'])
def test_the_braking_tail_stops_at_stop_deceleration(linear, angular):
    rig = Rig()
    rig.run(1.5, every_tick=lambda r: r.core.on_cmd_vel(r.t, (linear, 0.0, 0.0),
                                                        (0.0, 0.0, angular)))
    t, out, wheels, *_ = rig.messages[-1]
    lin, ang = rig.core.velocity_target
    assert rig.core.linear == pytest.approx(lin) and rig.core.angular == pytest.approx(ang)
    cruise = np.array(DRIVE.wheel_rates(lin, ang))
    assert len(out.points) > HORIZON + 1
    assert np.allclose(out.points[HORIZON][2], cruise)          # the plan runs the horizon
    tail = out.points[HORIZON:]
    times = np.array([p[0] for p in tail])
    positions = np.array([p[1] for p in tail])
    rates = np.array([p[2] for p in tail])
    assert np.all(np.diff(times) <= BRAKE_SAMPLE + 1e-9)
    # Both wheels brake in proportion, the faster rim at stop_deceleration, to rest.
    rim_deceleration = -np.diff(rates, axis=0) * RIM / np.diff(times)[:, None]
    faster = np.argmax(np.abs(cruise))
    assert np.all(rim_deceleration[:, faster] * np.sign(cruise[faster]) ==
                  pytest.approx(LIMITS.stop_deceleration))
    duration = abs(cruise[faster]) * RIM / LIMITS.stop_deceleration
    assert times[-1] - times[0] == pytest.approx(duration)
    assert positions[-1] - positions[0] == pytest.approx(0.5 * cruise * duration)
    if angular == 0.0:
        # A dead driver: from the message's tick the rims roll under 0.3 m to rest.
        assert lin == pytest.approx(BOUNDS['linear_velocity'])
        assert np.all((positions[-1] - wheels) * RIM < 0.3)


def test_a_driver_that_dies_leaves_the_base_at_rest_where_its_last_message_ends():
    rig = Rig()
    rig.run(1.5, every_tick=lambda r: r.core.on_cmd_vel(r.t, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    last = rig.messages[-1][1]
    start = rig.pose
    rig.ticking = False
    rig.run(1.0)
    assert np.allclose(rig.velocity, 0.0, atol=1e-9)
    assert rig.wheels == pytest.approx(last.points[-1][1], abs=1e-6)
    went = math.hypot(rig.pose[0] - start[0], rig.pose[1] - start[1])
    print(f'rolled {went:.3f} m after the last message')
    assert 0.15 < went < 0.3


def at_rest_from(out):
    """time_from_start (s) from which a message holds the wheels at rest."""
    points = out.points
    k = len(points) - 1
    while k > 0 and points[k - 1][2] == (0.0, 0.0) and points[k - 1][1] == points[-1][1]:
        k -= 1
    return points[k][0]


@pytest.mark.parametrize('by_timeout', AT_REST_BY_TIMEOUT, ids=MODE_IDS)
def test_a_cmd_vel_timeout_is_foreseen_inside_the_horizon(by_timeout):
    # Every message sent in velocity mode ends at rest by the time the driver itself would
    # have the base at rest: cmd_vel_timeout after the last command (or the stop's time
    # later, braking from the timeout).
    settings = dataclasses.replace(SETTINGS, stop_by_cmd_vel_timeout=by_timeout)
    rig = Rig(settings=settings)
    sent = []

    def command(r):
        if r.t < 101.2:
            sent.append(r.t)
            assert r.core.on_cmd_vel(r.t, (0.5, 0.0, 0.0), (0.0, 0.0, 0.0))[0]

    rig.run(2.0, every_tick=command)
    deadline = sent[-1] + settings.cmd_vel_timeout + (0.0 if by_timeout else STOP_TIME)
    ends = [t + at_rest_from(out) for t, out, *_ in rig.messages
            if any(v != (0.0, 0.0) for _, _, v in out.points) and t > sent[0]]
    assert max(ends) <= deadline + TICK + 1e-9
    # The messages within a horizon of the brake instant brake inside the horizon already:
    # the planned points after it slow down.
    brake_at = deadline - STOP_TIME
    cruise = DRIVE.wheel_rates(0.5, 0.0)[0]
    foreseeing = [(t, out) for t, out, *_ in rig.messages
                  if brake_at - SETTINGS.trajectory_horizon + TICK < t < brake_at]
    assert len(foreseeing) >= 3
    for t, out in foreseeing:
        for tfs, _, rates in out.points[:HORIZON + 1]:
            if t + tfs > brake_at + TICK:
                assert rates[0] < cruise - 1e-9


def replans(rig):
    """The messages of the ticks that re-planned from the measured wheels."""
    return [m for m in rig.messages
            if any('re-planning from the measured wheels' in text for _, text in m[1].events)]


def assert_commands_with_the_wheels(messages):
    """Each message's first point no further from the wheels than the tolerance and a
    period's motion, and the commanded wheel angles at its tick within the tolerance."""
    for _, out, wheels, _, commanded, rates in messages:
        assert np.all(np.abs(commanded - wheels) <= TOLERANCE + 1e-9)
        reach = np.maximum(np.abs(rates), np.abs(out.rates)) * TICK
        assert np.all(np.abs(np.array(out.setpoints) - wheels) <= TOLERANCE + reach + 1e-9)


def test_a_blocked_wheel_is_reported_and_the_plan_restarts_from_the_wheels():
    rig = Rig()
    rig.goal(0.0, 2.0)
    rig.run(0.8)
    assert rig.core.linear > 0.5
    rig.blocked[0] = True
    rig.run(0.8)
    warnings = [(text) for level, text in rig.events if level == 'warn']
    assert warnings and all('wheels not following the commands' in w and
                            're-planning from the measured wheels' in w for w in warnings)
    assert rig.core.following_fault
    # The commands stay with the measured wheels: the blocked one is never commanded more
    # than the tolerance (and a period's motion) ahead of where it is.
    assert_commands_with_the_wheels(rig.messages)
    # Each re-plan starts from the wheels' measured speed (the blocked one's is zero).
    assert len(replans(rig)) >= 3
    for _, out, _, measured, *_ in replans(rig):
        assert np.all(np.abs(np.array(out.rates) - measured) <= WHEEL_ACCELERATION * TICK + 1e-9)
    assert not any(level == 'info' for level, _ in rig.events)
    # Let go: the goal goes on from where the base is, without a jump, and the wheels are
    # said to follow again, once.
    rig.blocked[0] = False
    rig.run(5.0)
    assert_commands_with_the_wheels(rig.messages)
    infos = [text for level, text in rig.events if level == 'info']
    assert len(infos) == 1 and 'wheels following the commands again' in infos[0]
    assert not rig.core.following_fault
    assert rig.core.mode == IDLE
    # Where the goal asked (its heading, its distance along it; the blocked wheel swung the
    # base aside, which rotate-then-drive does not take back).
    assert rig.pose[2] == pytest.approx(0.0, abs=1e-3)
    assert rig.pose[0] == pytest.approx(2.0, abs=2e-3)


def test_a_controller_that_stalls_does_not_make_the_base_lurch():
    # The controller drops the messages for 0.4 s (it ran to the end of the last one it took,
    # at rest); the driver's plan does not run on without it.
    rig = Rig()
    rig.run(1.0, every_tick=lambda r: r.core.on_cmd_vel(r.t, (0.5, 0.0, 0.0), (0.0, 0.0, 0.0)))
    rig.accepting = False
    rig.run(0.4, every_tick=lambda r: r.core.on_cmd_vel(r.t, (0.5, 0.0, 0.0), (0.0, 0.0, 0.0)))
    assert np.allclose(rig.velocity, 0.0, atol=1e-4)            # came to rest
    assert replans(rig)
    rig.accepting = True
    rig.run(1.0, every_tick=lambda r: r.core.on_cmd_vel(r.t, (0.5, 0.0, 0.0), (0.0, 0.0, 0.0)))
    # The first message taken again starts where the wheels are, at their speed.
    assert_commands_with_the_wheels(rig.messages)
    for _, out, _, measured, *_ in replans(rig):
        assert np.all(np.abs(np.array(out.rates) - measured) <= WHEEL_ACCELERATION * TICK + 1e-9)
    assert rig.core.linear == pytest.approx(0.5)                 # and it drives on


def test_normal_following_raises_nothing():
    rig = busy_rig()
    assert not any('following' in text for _, text in rig.events)
    assert not rig.core.following_fault


def test_a_driver_held_up_goes_on_from_where_the_wheels_braked():
    # No tick for 0.25 s (a starved process): the controller ran through the last trajectory
    # and braked to rest at its end; the driver then starts again from there, saying why.
    rig = Rig()

    def command(r):
        r.core.on_cmd_vel(r.t, (0.5, 0.0, 0.0), (0.0, 0.0, 0.0))
    rig.run(1.5, every_tick=command)
    rig.ticking = False
    rig.run(0.25)
    assert np.allclose(rig.velocity, 0.0, atol=0.05)
    rig.ticking = True
    resumed = rig.t
    rig.run(1.0, every_tick=command)
    warnings = [text for level, text in rig.events if level == 'warn']
    assert len(warnings) == 1 and 'no control tick for 0.260 s' in warnings[0]
    assert 'going on from where its braking left the wheels' in warnings[0]
    after = [m for m in rig.messages if m[0] > resumed]
    assert_commands_with_the_wheels(after)
    _, first, _, measured, *_ = after[0]
    assert np.all(np.abs(np.array(first.rates) - measured) <= WHEEL_ACCELERATION * TICK + 1e-9)
    assert rig.core.linear == pytest.approx(0.5)
