"""The minimal-resource hierarchy (docs/gaze_math.md A.2-A.7): closed forms, levels, hysteresis,
parameters and the approach sequence, without ROS."""

import math

from gaze_controller.geometry import HeadGeometry
from gaze_controller.hierarchy import (head_pan_for_eye_limit, head_tilt_for_eye_limit,
                                       HierarchyStrategy, pan_limit_residual, ramp_position,
                                       tilt_limit_residual)
from gaze_controller.strategy import BaseState, make_strategy, ParameterSpec, STRATEGIES
from head_kinematics.robot_model import HeadModel
import numpy as np
import pytest
from scipy.optimize import brentq

MODEL = HeadModel()
GEOM = HeadGeometry(MODEL)
DEG = math.pi / 180.0
DEFAULTS = {spec.name: spec.default for spec in HierarchyStrategy.PARAMETERS}
E_P = DEFAULTS['hierarchy.eye_pan_working_limit']
E_T = DEFAULTS['hierarchy.eye_tilt_working_limit']
HEAD_PAN_MAX = DEFAULTS['hierarchy.head_pan_max']
LEFT, RIGHT = GEOM.module['left'], GEOM.module['right']


def target(azimuth, distance=1.5, height=1.25):
    """A base_link point at an azimuth (rad, left positive) and horizontal distance (m)."""
    return np.array([distance * math.cos(azimuth), distance * math.sin(azimuth), height])


def strategy(**params):
    return make_strategy('hierarchy', MODEL, {'eye_policy': 'symmetric', **params})


def run(strat, point, q, mode='track', **state):
    return strat.solve(point, q, BaseState(mode=mode, **state), 1.0 / 30.0, 0.0)


# -- closed forms ------------------------------------------------------------------------------

def test_head_pan_closed_form_meets_its_limit_condition():
    rng = np.random.default_rng(1)
    for _ in range(500):
        p = (rng.uniform(-2, 2), rng.uniform(-1, 0.6), rng.uniform(0.3, 3))
        tilt = rng.uniform(-0.5, 0.5)
        side = 1.0 if rng.uniform() < 0.5 else -1.0
        module = LEFT if side > 0 else RIGHT
        t = side * math.tan(E_P)
        for pan, res in head_pan_for_eye_limit(p, tilt, module, t):
            if res < 1e-12:  # an exact root (not the closest angle of an unsolvable case)
                assert abs(pan_limit_residual(p, pan, tilt, module, t)) <= 1e-9


def test_head_tilt_closed_form_meets_its_limit_condition():
    rng = np.random.default_rng(2)
    module = tuple(0.5 * (a + b) for a, b in zip(LEFT, RIGHT))
    for _ in range(500):
        p = (rng.uniform(-1, 1), rng.uniform(-1.5, 1.0), rng.uniform(0.3, 3))
        pan = rng.uniform(-0.5, 0.5)
        side = 1.0 if rng.uniform() < 0.5 else -1.0
        t = side * math.tan(E_T)
        cp, sp = math.cos(pan), math.sin(pan)
        p_pan = (cp * p[0] - sp * p[2], p[1], sp * p[0] + cp * p[2])
        for tilt, res in head_tilt_for_eye_limit(p_pan, module, t):
            if res < 1e-12:
                assert abs(tilt_limit_residual(p, pan, tilt, module, t)) <= 1e-9


def test_head_closed_forms_agree_with_a_numerical_root():
    rng = np.random.default_rng(3)
    for _ in range(100):
        # A target to the right that the left eye sees beyond its working limit.
        p = (rng.uniform(0.6, 1.5), rng.uniform(-0.4, 0.2), rng.uniform(0.8, 2.0))
        tilt = rng.uniform(-0.3, 0.3)
        t = math.tan(E_P)
        roots = [a for a, res in head_pan_for_eye_limit(p, tilt, LEFT, t) if abs(a) < 1.2]
        ref = brentq(lambda a: pan_limit_residual(p, a, tilt, LEFT, t), -1.2, 1.2, xtol=1e-14)
        assert min(abs(a - ref) for a in roots) < 1e-9
        module = tuple(0.5 * (a + b) for a, b in zip(LEFT, RIGHT))
        p_low = (p[0], rng.uniform(0.3, 0.9), p[2])  # below the eyes' line: look down
        roots = [b for b, res in head_tilt_for_eye_limit(p_low, module, math.tan(E_T))
                 if abs(b) < 1.2]
        ref = brentq(lambda b: tilt_limit_residual(p_low, 0.0, b, module, math.tan(E_T)),
                     -1.2, 1.2, xtol=1e-14)
        assert min(abs(b - ref) for b in roots) < 1e-9


def test_ramp_position_follows_the_trapezoid():
    vmax, amax = 0.754, 3.49
    # From rest, 0.2 s into a long move: accelerating the whole time.
    assert ramp_position(0.0, 0.0, 1.0, vmax, amax, 0.2) == pytest.approx(0.5 * amax * 0.04)
    # Long after: at rest on the target.
    assert ramp_position(0.0, 0.0, 0.3, vmax, amax, 5.0) == 0.3
    # Too fast to stop: it passes the target before coming back.
    assert ramp_position(0.0, vmax, 0.01, vmax, amax, 0.15) > 0.01


# -- levels ------------------------------------------------------------------------------------

def test_eyes_alone_inside_their_range():
    s = strategy()
    q = np.zeros(6)
    s.reset(q)
    cmd = run(s, target(10 * DEG), q)
    assert cmd.level == 'eyes' and cmd.base_yaw == 0.0 and cmd.base_forward == 0.0
    assert cmd.head[0] == 0.0 and cmd.head[1] == 0.0
    assert cmd.head[2] > 5 * DEG  # eyes turned left


def test_head_turns_so_the_limiting_eye_sits_at_its_working_limit():
    s = strategy()
    q = np.zeros(6)
    s.reset(q)
    point = target(40 * DEG)
    cmd = run(s, point, q)
    assert cmd.level == 'head' and cmd.base_yaw == 0.0
    hp, ht, *_ = GEOM.paper_from_joints(cmd.head)
    # Target to the left: the right eye (farther from it) sees it at -e_p (paper pan).
    h = GEOM.head_from_robot(GEOM.robot_from_base(point), hp, ht)
    angle = math.atan2(h[0] - RIGHT[0], h[2] - RIGHT[2])
    assert angle == pytest.approx(-E_P, abs=1e-9)
    assert cmd.head[0] > 0.0  # turned toward the target
    # Once the neck got there (ideal actuation), the eyes sit inside their working limit.
    for _ in range(3):
        q = cmd.head
        cmd = run(s, point, q)
    assert cmd.level == 'head' and cmd.head[0] == pytest.approx(q[0])
    assert max(abs(cmd.head[2]), abs(cmd.head[4])) <= E_P


def test_beyond_the_head_range_the_base_turns_by_the_excess_only_at_the_limit():
    s = strategy()
    q = np.zeros(6)
    s.reset(q)
    point = target(80 * DEG)
    cmd = run(s, point, q)
    assert cmd.head[0] == pytest.approx(HEAD_PAN_MAX)
    assert cmd.base_yaw == 0.0, 'the base must wait until the head is at its limit'
    q_limit = q.copy()
    q_limit[0] = HEAD_PAN_MAX
    cmd = run(s, point, q_limit)
    assert cmd.level == 'base' and cmd.base_yaw > 0.0 and cmd.base_forward == 0.0
    assert cmd.head[0] == pytest.approx(HEAD_PAN_MAX)


def test_tilt_has_no_base_compensation():
    s = strategy()
    q = np.zeros(6)
    s.reset(q)
    q[1] = MODEL.upper[1]
    cmd = run(s, np.array([1.0, 0.0, 0.0]), q)  # far below: beyond eyes and neck
    assert cmd.head[1] == pytest.approx(DEFAULTS['hierarchy.head_tilt_max'])
    assert cmd.base_yaw == 0.0 and cmd.base_forward == 0.0


def test_commands_stay_in_the_joint_ranges():
    rng = np.random.default_rng(4)
    s = strategy()
    q = np.zeros(6)
    s.reset(q)
    for _ in range(300):
        point = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(0, 2.5)])
        cmd = run(s, point, np.clip(q + rng.normal(0, 0.05, 6), MODEL.lower, MODEL.upper))
        assert np.all(cmd.head >= MODEL.lower - 1e-12) and np.all(cmd.head <= MODEL.upper + 1e-12)
        q = cmd.head


def test_hysteresis_no_chattering_at_the_trigger():
    """A target dithering around the head trigger engages the head once, not every cycle."""
    s = strategy()
    q = np.zeros(6)
    s.reset(q)
    rng = np.random.default_rng(5)
    levels = []
    azimuth = 0.0
    for _ in range(300):
        # Drift to just beyond the trigger, then hover around it with sensor noise.
        azimuth = min(azimuth + 0.5 * DEG, 36 * DEG)
        point = target(azimuth + rng.normal(0, 0.3 * DEG))
        cmd = run(s, point, q)
        q = cmd.head  # perfect actuation
        levels.append(cmd.level)
    changes = sum(a != b for a, b in zip(levels, levels[1:]))
    assert 'head' in levels and changes <= 2, changes
    # Coming back to where the head points releases the head level; the head holds.
    for _ in range(5):
        cmd = run(s, target(q[0]), q)
        assert cmd.head[0] == q[0]
        q = cmd.head
    assert cmd.level == 'eyes'


# -- parameters --------------------------------------------------------------------------------

@pytest.mark.parametrize('params, match', [
    ({'hierarchy.eye_pan_working_limit': 0.6, 'hierarchy.gamma_p_max': 0.5}, 'away'),
    ({'hierarchy.eye_tilt_working_limit': 0.4, 'hierarchy.gamma_t_max': 0.3}, 'away'),
    ({'hierarchy.level_hysteresis': 0.3}, 'level_hysteresis'),
    ({'hierarchy.head_pan_max': 0.7}, 'neck pan range'),
    ({'hierarchy.eye_pan_working_limit': 0.9, 'hierarchy.gamma_p_max': 1.0}, 'eye pan range'),
    ({'eye_policy': 'cross_eyed'}, 'eye_policy'),
])
def test_invalid_parameter_combinations_are_refused(params, match):
    with pytest.raises(ValueError, match=match):
        strategy(**params)


def test_every_parameter_has_a_documented_range():
    for spec in HierarchyStrategy.PARAMETERS:
        assert isinstance(spec, ParameterSpec) and spec.name.startswith('hierarchy.')
        assert spec.description and spec.unit
        assert spec.min_value <= spec.default <= spec.max_value, spec.name
    assert STRATEGIES['hierarchy'] is HierarchyStrategy


# -- approach ----------------------------------------------------------------------------------

def test_a_far_target_is_approached_in_goals_the_driver_accepts():
    # 12 m away (a far point: its 3D estimate may be farther still); base_driver refuses goals
    # beyond its max_goal_distance (5 m), so every goal asks at most approach_max_forward and
    # the goals are renewed as the robot drives, until it stops short of the target.
    s = strategy(approach_distance=0.6)
    limit = DEFAULTS['hierarchy.approach_max_forward']
    assert limit <= 5.0
    q = np.zeros(6)
    s.reset(q)
    world = target(0.0, distance=12.0)
    x, forwards = 0.0, []
    for _ in range(3000):
        point = np.array([world[0] - x, world[1], world[2]])
        cmd = run(s, point, q, mode='approach')
        q = cmd.head
        forwards.append(cmd.base_forward)
        x += min(cmd.base_forward, 0.03)
        if cmd.base_forward == 0.0 and x > 1.0:
            break
    assert max(forwards) == pytest.approx(limit)
    assert world[0] - x == pytest.approx(0.6, abs=DEFAULTS['hierarchy.approach_stop_tolerance']
                                         + 1e-9)


def test_approach_faces_first_then_drives_and_stops_short():
    """Closed loop with ideal actuation: base goals executed at once, head as commanded."""
    s = strategy(approach_distance=0.6)
    q = np.zeros(6)
    s.reset(q)
    world = target(35 * DEG, distance=2.2)
    x, y, yaw = 0.0, 0.0, 0.0
    faced_before_driving = None
    for _ in range(200):
        c, sn = math.cos(yaw), math.sin(yaw)
        d = world[:2] - (x, y)
        point = np.array([c * d[0] + sn * d[1], -sn * d[0] + c * d[1], world[2]])
        cmd = run(s, point, q, mode='approach')
        q = cmd.head
        if cmd.base_forward > 0.0 and faced_before_driving is None:
            faced_before_driving = abs(math.atan2(point[1], point[0]))
        # Execute: rotate (at most 20 deg per cycle) then drive at most 3 cm per cycle.
        yaw += cmd.base_yaw
        step = min(cmd.base_forward, 0.03)
        x, y = x + step * math.cos(yaw), y + step * math.sin(yaw)
    assert faced_before_driving is not None
    assert faced_before_driving <= DEFAULTS['hierarchy.face_tolerance'] + 1e-12
    ahead = math.hypot(world[0] - x, world[1] - y)
    assert ahead == pytest.approx(0.6, abs=DEFAULTS['hierarchy.approach_stop_tolerance'] + 1e-9)
    assert cmd.base_forward == 0.0 and cmd.base_yaw == 0.0
    assert abs(q[0]) < 1e-9  # head pan 0: the target on the robot's and the head's Z axes


@pytest.mark.parametrize('base_rate_offset', [0.3, -0.1], ids=['base too fast', 'base too slow'])
def test_turn_goals_name_headings_that_advance_at_the_asked_rate(base_rate_offset):
    # A goal is relative to the base at its instant: goals of one size resent would name
    # headings advancing at whatever rate the base turns. The hierarchy's goals name a heading
    # that advances at the rate it asks for, whatever the base does, within base_max_lead.
    s = strategy()
    q = np.zeros(6)
    q[0] = HEAD_PAN_MAX
    s.reset(q)
    point = target(HEAD_PAN_MAX + E_P + 6 * DEG)
    dt, lead = 1.0 / 30.0, 0.05
    asked = run(s, point, q).diagnostics['base_rate']
    assert 0.0 < asked < DEFAULTS['hierarchy.base_max_rate']
    omega = asked + base_rate_offset
    heading = 0.0
    named = []
    for k in range(6):
        heading += omega * dt
        # The odometry heading, with noise on the measured rate (it must not accumulate).
        w = omega + (0.5 if k == 2 else 0.0)
        cmd = s.solve(point, q, BaseState(mode='track', yaw_rate=w, lead=lead,
                                          heading=heading), dt, 0.0)
        assert cmd.level == 'base' and cmd.diagnostics['base_rate'] == pytest.approx(asked)
        # What base_driver turns toward: the goal from the base predicted with the same rate.
        named.append(heading + w * lead + cmd.base_yaw)
    rates = np.diff(named) / dt
    assert rates == pytest.approx(asked, rel=1e-6)
    assert abs(named[-1] - heading) <= DEFAULTS['hierarchy.base_max_lead'] + abs(omega) * lead
