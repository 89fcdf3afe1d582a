"""The controller's side of the search while the target is lost (gaze_controller.controller,
without ROS): when it starts, which stage runs (eyes, head, base), what it commands (head set-
points, base goals), what ends it (a pixel or a point), idle, the parameter switch, bad
parameters. The search's own patterns and stages are tested in test_search.py."""

import math

from gaze_controller.controller import CONTROLLER_PARAMETERS, CycleOutput, GazeController
from gaze_controller.search import search_pattern
from head_kinematics.description import HEAD_JOINTS
from head_kinematics.robot_model import HeadModel
import numpy as np
import pytest

MODEL = HeadModel()
DEFAULTS = {spec.name: spec.default for spec in CONTROLLER_PARAMETERS}
A = DEFAULTS['search_pan_amplitude']
T = DEFAULTS['search_tilt_amplitude']
SPEED = DEFAULTS['search_speed']
DWELL = DEFAULTS['search_dwell']
DELAY = DEFAULTS['search_delay']
STEP = DEFAULTS['search_base_step']
HEAD_PAN = DEFAULTS['search_head_pan_amplitude']
HEAD_TILT = DEFAULTS['search_head_tilt_amplitude']
TICK = 1.0 / 30.0
BASE = MODEL.description.base


def joints(q, yaw=0.0):
    """Joint readings of head joints ``q`` and a base turned on the spot by ``yaw`` (rad)."""
    out = {n: (float(v), 0.0) for n, v in zip(HEAD_JOINTS, q)}
    wheel = yaw * BASE.wheel_separation / (2.0 * BASE.wheel_radius)
    out['left_wheel'] = (-wheel, 0.0)
    out['right_wheel'] = (wheel, 0.0)
    return out


class Robot:
    """A controller, a head that reaches each command by the next tick and a base that turns
    to its goals at 1.5 rad/s (t in s)."""

    def __init__(self, q=None, **params):
        self.c = GazeController(MODEL, {'mode': 'track', 'strategy': 'hierarchy',
                                        'eye_policy': 'symmetric', 'actuation_lead': 0.0,
                                        **params})
        self.q = np.zeros(6) if q is None else np.array(q, dtype=float)
        self.yaw = 0.0
        self.heading = None   # the goal heading the base turns to, None at rest
        self.goals = []       # (t, yaw relative to the base then) of every goal
        self.t = 1.0
        self.c.on_joint_state(self.t, joints(self.q))

    def apply(self, out):
        if out is None or isinstance(out, tuple):
            return
        if out.head is not None:
            self.q = out.head.copy()
        if out.goal is not None:
            _, yaw, forward = out.goal
            assert forward == 0.0  # the search only turns on the spot
            self.goals.append((self.t, yaw))
            self.heading = None if yaw == 0.0 else self.yaw + yaw

    def tick(self, dt=TICK):
        """Advance dt, report the joints, run the periodic checks; the search output or None."""
        self.t += dt
        if self.heading is not None:
            self.yaw += float(np.clip(self.heading - self.yaw, -1.5 * dt, 1.5 * dt))
        self.c.on_joint_state(self.t, joints(self.q, self.yaw))
        self.apply(self.c.check_timeout(self.t))
        out = self.c.search_cycle(self.t)
        self.apply(out)
        return out

    def run(self, duration):
        """Ticks for ``duration`` s: the list of (t, search output or None, q after)."""
        rows = []
        for _ in range(int(round(duration / TICK))):
            out = self.tick()
            rows.append((self.t, out, self.q.copy()))
        return rows

    def run_until(self, predicate, limit):
        """Ticks until ``predicate(status)`` holds (status: base_status); the rows meanwhile."""
        rows = []
        while not predicate(self.c.base_status(self.t)):
            out = self.tick()
            rows.append((self.t, out, self.q.copy()))
            assert len(rows) * TICK < limit, f'not within {limit} s'
        return rows

    def point(self, xyz):
        self.t += TICK
        self.c.on_joint_state(self.t, joints(self.q, self.yaw))
        out = self.c.on_target(self.t, np.asarray(xyz, dtype=float), self.t + 0.01)
        self.apply(out)
        return out


def stage_is(name):
    return lambda status: status['search_stage'] == name


# -- the controller ----------------------------------------------------------------------------

def test_at_start_up_the_eyes_alone_search_after_the_delay():
    r = Robot()
    rows = r.run(DELAY - 2 * TICK)
    assert all(out is None for _, out, _ in rows)
    assert r.c.base_status(r.t)['searching'] == 0.0
    rows = r.run(1.0)
    outs = [out for _, out, _ in rows if out is not None]
    assert outs and r.c.base_status(r.t)['searching'] == 1.0
    for out in outs:
        q = out.head
        assert q[2] == q[4] and q[3] == q[5]  # conjugate: equal pans, equal tilts
        assert q[0] == 0.0 and q[1] == 0.0     # the neck holds
        assert out.goal is None                # the base is not commanded
        assert MODEL.within_limits(q)
    pans = [out.head[2] for out in outs]
    assert max(pans) > 0.3  # left first (no side known at start-up)
    assert np.all(np.abs(np.diff(pans)) <= SPEED * TICK + 1e-9)
    status = r.c.base_status(r.t)
    assert status['search_stage'] == 'eyes' and status['level'] == 'search:eyes'


def test_the_eyes_stage_reaches_every_point_of_the_pattern_before_the_head_joins():
    r = Robot()
    rows = r.run_until(stage_is('head'), DELAY + 5.0)
    q = np.array([row[2] for row in rows])
    assert np.abs(q[:, :2]).max() == 0.0 and not r.goals
    for pan, tilt in search_pattern(A, T):
        hit = np.abs(q[:, 2] - pan) + np.abs(q[:, 3] - tilt) < 1e-9
        assert hit.any(), (pan, tilt)


def test_the_head_then_the_base_join_and_after_a_full_turn_the_eyes_again():
    r = Robot()
    r.run_until(stage_is('head'), DELAY + 5.0)
    rows = r.run_until(stage_is('base'), 8.0)
    # Head: the neck reaches both sides, up and down; the base holds (no goal).
    q = np.array([row[2] for row in rows])
    assert q[:, 0].max() == pytest.approx(HEAD_PAN) and q[:, 0].min() == pytest.approx(-HEAD_PAN)
    assert q[:, 1].max() == pytest.approx(HEAD_TILT) and q[:, 1].min() == pytest.approx(-HEAD_TILT)
    assert np.array_equal(q[:, 2], q[:, 4]) and np.array_equal(q[:, 3], q[:, 5])
    assert not r.goals and r.c.base_status(r.t)['level'] == 'search:base'
    # Base: goals turning on the spot toward the left (the side looked at first), in steps.
    rows = r.run_until(stage_is('eyes'), 15.0)
    yaws = [yaw for _, yaw in r.goals]
    assert yaws[0] == pytest.approx(STEP, abs=1e-6)
    assert len(yaws) == math.ceil(2.0 * math.pi / STEP) and all(y > 0.0 for y in yaws)
    assert r.yaw == pytest.approx(2.0 * math.pi, abs=0.05)
    q = rows[-1][2]
    assert q[0] == pytest.approx(HEAD_PAN) and q[2] == pytest.approx(A)  # leading the turn
    assert all(out.goal is None or out.desired['base_yaw'] == out.goal[1]
               for _, out, _ in rows if out is not None)


def test_a_pixel_while_the_base_turns_stops_it_and_ends_the_search():
    r = Robot()
    r.run_until(stage_is('base'), DELAY + 12.0)
    r.run(0.5)
    assert r.heading is not None and len(r.goals) == 1  # turning
    out = r.c.on_pixel('left', r.t, 390.0, 150.0, r.t + 0.01)
    assert isinstance(out, CycleOutput) and out.goal is not None and out.goal[1:] == (0.0, 0.0)
    r.apply(out)
    status = r.c.base_status(r.t)
    assert status['searching'] == 0.0 and status['search_stage'] == 'none'
    assert status['level'] == 'eyes'
    assert all(o is None or o.goal is None for _, o, _ in r.run(DELAY - 2 * TICK))


def test_a_search_switched_off_while_the_base_turns_stops_it():
    r = Robot()
    r.run_until(stage_is('base'), DELAY + 12.0)
    r.run(0.3)
    r.c.set_params({'search': False})
    out = r.tick()
    assert out is not None and out.goal[1:] == (0.0, 0.0) and r.heading is None
    assert all(o is None for _, o, _ in r.run(1.0))  # one stop goal, nothing else


def test_max_stage_eyes_keeps_the_neck_and_the_base_still():
    r = Robot(search_max_stage='eyes')
    rows = r.run(DELAY + 12.0)
    q = np.array([row[2] for row in rows])
    assert np.abs(q[:, :2]).max() == 0.0 and np.ptp(q[:, 2]) > 1.0 and not r.goals
    assert r.c.base_status(r.t)['search_stage'] == 'eyes'


def test_after_a_loss_the_neck_holds_and_the_sweep_starts_toward_where_the_target_went():
    r = Robot(q=[0.2, 0.1, 0.0, 0.0, 0.0, 0.0], target_timeout=0.5)
    for _ in range(10):
        r.point((1.5, -0.6, 1.6))  # right of the head, above it
    neck = r.q[:2].copy()
    rows = r.run(0.5 - TICK)
    assert all(out is None for _, out, _ in rows)  # not lost yet: no search
    assert r.c.base_status(r.t)['target_lost'] == 0.0
    rows = r.run_until(stage_is('head'), 5.0)  # the eyes stage
    assert r.c.base_status(r.t)['target_lost'] == 1.0
    outs = [out for _, out, _ in rows[:-1] if out is not None]
    assert outs and all(np.array_equal(o.head[:2], neck) for o in outs)
    pans = [o.head[2] for o in outs]
    assert min(pans) < -0.3 and pans.index(min(pans)) < pans.index(max(pans))  # right first
    tilts = [o.head[3] for o in outs]
    first_row = next(t for t in tilts if abs(t) > 0.3)
    assert first_row < 0.0 and max(tilts) > 0.3  # the upper row first, the lower one later


def test_a_pixel_ends_the_search_and_look_and_move_takes_over():
    r = Robot()
    r.run(DELAY + 0.5)
    assert r.c.base_status(r.t)['searching'] == 1.0
    q_seen = r.q.copy()
    out = r.c.on_pixel('right', r.t, 320.0, 160.0, r.t + 0.01)
    assert isinstance(out, CycleOutput)
    assert r.c.base_status(r.t)['searching'] == 0.0
    d = out.head - q_seen
    assert d[2] == pytest.approx(d[4]) and d[2] < 0.0  # both eyes toward the pixel (right)
    r.q = out.head.copy()
    # Silence again: the search resumes only after the delay, from the current pose.
    rows = r.run(DELAY - 2 * TICK)
    assert all(out is None for _, out, _ in rows)
    rows = r.run(0.2)
    assert any(out is not None for _, out, _ in rows)


def test_a_target_point_ends_the_search_and_tracking_resumes():
    r = Robot()
    r.run(DELAY + 0.5)
    out = r.point((1.5, 0.2, 1.25))
    assert isinstance(out, CycleOutput) and out.status['searching'] == 0.0
    assert out.status['target_lost'] == 0.0
    rows = r.run(0.5)
    assert all(out is None for _, out, _ in rows)


def test_no_search_in_idle_or_when_disabled():
    r = Robot(mode='idle')
    assert all(out is None for _, out, _ in r.run(DELAY + 1.0))
    r = Robot(search=False)
    assert all(out is None for _, out, _ in r.run(DELAY + 1.0))
    r = Robot()
    r.run(DELAY + 0.3)
    assert r.c.base_status(r.t)['searching'] == 1.0
    r.c.set_params({'search': False})
    assert all(out is None for _, out, _ in r.run(0.5))
    assert r.c.base_status(r.t)['searching'] == 0.0
    r.c.set_params({'search': True})
    r.c.set_mode('idle', r.t)
    assert all(out is None for _, out, _ in r.run(1.0))


def test_after_idle_the_search_holds_the_neck_where_it_now_is():
    r = Robot(target_timeout=0.5)
    r.point((1.5, 0.2, 1.25))
    r.run(1.0)  # lost, searching
    r.c.set_mode('idle', r.t)
    for _ in range(30):  # meanwhile someone turns the neck, at stepper speed
        r.q[0] = min(r.q[0] + 0.02, 0.3)
        r.tick()
    r.c.set_mode('track', r.t)
    outs = [out for _, out, _ in r.run(DELAY + 0.5) if out is not None]
    assert outs and all(o.head[0] == pytest.approx(0.3) for o in outs)


def test_a_head_that_jumps_restarts_the_sweep_from_its_new_pose():
    r = Robot()
    r.run(DELAY + 0.4)
    r.q = np.array([0.3, 0.0, -0.5, 0.0, -0.5, 0.0])  # re-homed elsewhere (a reset)
    out = r.tick()
    assert out is not None
    assert out.head[0] == pytest.approx(0.3)  # holds the neck where it now is
    assert abs(out.head[2] + 0.5) <= SPEED * TICK + 1e-9  # continues from the new eyes


@pytest.mark.parametrize('params, name', [
    ({'search_pan_amplitude': 0.9}, 'search_pan_amplitude'),
    ({'search_tilt_amplitude': 0.8}, 'search_tilt_amplitude'),
    ({'search_speed': 3.6}, 'search_speed'),
    ({'search_head_pan_amplitude': 0.6}, 'search_head_pan_amplitude'),
    ({'search_head_tilt_amplitude': 0.6}, 'search_head_tilt_amplitude'),
    ({'search_head_speed': 0.8}, 'search_head_speed'),
    ({'search_base_step': 3.2}, 'search_base_step'),
    ({'search_max_stage': 'legs'}, 'search_max_stage'),
])
def test_bad_search_parameters_are_refused(params, name):
    with pytest.raises(ValueError, match=name):
        GazeController(MODEL, {'mode': 'track', **params})
    c = GazeController(MODEL, {'mode': 'track'})
    with pytest.raises(ValueError, match=name):
        c.set_params(params)
    assert c.cfg.search_pan_amplitude == A  # unchanged

