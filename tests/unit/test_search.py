"""The staged search of gaze_controller.search, without ROS: the patterns and what their views
cover on the robot's camera model, the set-point sweep, the base's turn steps, the escalation
eyes -> head -> base -> eyes, and how long a robot that moves at its joints' and its base's
limits takes until a target anywhere around it lands in an image."""

import math

from gaze_controller.search import (BaseTurn, check_search_config, head_pattern, leading_pose,
                                    Search, search_pattern, SearchConfig, STAGES, Sweep)
from head_kinematics.robot_model import HeadModel
import numpy as np
import pytest

MODEL = HeadModel()
JOINTS = MODEL.description.joints
CFG = SearchConfig()
A, T = CFG.eye_pan_amplitude, CFG.eye_tilt_amplitude
P, TH = CFG.head_pan_amplitude, CFG.head_tilt_amplitude
SPEED, DWELL = CFG.eye_speed, CFG.dwell
TICK = 1.0 / 30.0
#: Max speeds (rad/s) and accelerations (rad/s^2) of (neck_pan, neck_tilt, eye_pan, eye_tilt).
HEAD_SPEED = np.array([JOINTS[n].max_velocity for n in
                       ('neck_pan', 'neck_tilt', 'left_eye_pan', 'left_eye_tilt')])
HEAD_ACCEL = np.array([JOINTS[n].max_acceleration for n in
                       ('neck_pan', 'neck_tilt', 'left_eye_pan', 'left_eye_tilt')])
#: base_driver's defaults (config/base_driver.yaml): max_yaw_rate, yaw_acceleration.
BASE_RATE, BASE_ACCEL = 1.5, 2.5
EYE_CENTRE = np.array([0.03, 0.0, 1.25])  # between the cameras at the home pose (m)


def six(pose):
    """HEAD_JOINTS (6,) of a search pose (neck_pan, neck_tilt, eye_pan, eye_tilt)."""
    n_pan, n_tilt, pan, tilt = pose
    return np.array([n_pan, n_tilt, pan, tilt, pan, tilt])


def point_at(az, el, distance=1.5):
    """A target at azimuth / elevation (rad) and distance (m) from the eyes' centre."""
    return EYE_CENTRE + distance * np.array([math.cos(el) * math.cos(az),
                                             math.cos(el) * math.sin(az), math.sin(el)])


def in_view(pose, point, base_yaw=0.0, margin=2.0):
    """The point lands inside one image (``margin`` px in) at a search pose."""
    width, height = MODEL.camera['left'].width, MODEL.camera['left'].height
    for uv in MODEL.project_both(six(pose), point, base_yaw):
        if (np.all(np.isfinite(uv)) and margin <= uv[0] <= width - 1 - margin
                and margin <= uv[1] <= height - 1 - margin):
            return True
    return False


def seen_somewhere(poses, az, el, distance=3.0):
    p = point_at(az, el, distance)
    return any(in_view(pose, p) for pose in poses)


# -- patterns ----------------------------------------------------------------------------------

def test_eye_pattern_centre_then_corners_left_and_down_first_and_mirrored():
    left = search_pattern(A, T)
    assert left == [(0.0, 0.0), (A, T), (A, -T), (-A, -T), (-A, T)]
    assert search_pattern(A, T, first_side=-1.0) == [(-p, t) for p, t in left]
    assert search_pattern(A, T, first_tilt_side=-1.0) == [(p, -t) for p, t in left]
    assert search_pattern(A, 0.0) == [(0.0, 0.0), (A, 0.0), (-A, 0.0)]
    assert search_pattern(0.0, T) == [(0.0, 0.0), (0.0, T), (0.0, -T)]
    assert search_pattern(0.0, 0.0) == [(0.0, 0.0)]


@pytest.mark.parametrize('a, t', [(-0.1, 0.2), (0.3, math.nan), (math.inf, 0.0)])
def test_patterns_refuse_bad_amplitudes(a, t):
    with pytest.raises(ValueError, match='amplitudes'):
        search_pattern(a, t)
    with pytest.raises(ValueError, match='amplitudes'):
        head_pattern(a, t, A, T)


def test_eye_pattern_views_cover_the_field_without_gaps():
    """Defaults: +-62 deg x +-38 deg and a 38 deg cone around the head's axis at the points."""
    poses = [(0.0, 0.0, p, t) for p, t in search_pattern(A, T)]
    for az in np.radians(np.linspace(-62.0, 62.0, 32)):
        for el in np.radians(np.linspace(-38.0, 38.0, 20)):
            assert seen_somewhere(poses, az, el), (math.degrees(az), math.degrees(el))
    for angle in np.radians(np.linspace(0.0, 360.0, 37)):
        az, el = math.radians(38.0) * math.cos(angle), math.radians(38.0) * math.sin(angle)
        assert seen_somewhere(poses, az, el), (math.degrees(az), math.degrees(el))
    # Without the centre the middle strip would be missed: the check can tell a gap.
    assert not seen_somewhere(poses[1:], 0.0, math.radians(-1.0))


def test_head_pattern_goes_round_a_diamond_first_side_first_eyes_turned_alike():
    left_down = head_pattern(P, TH, A, T)
    assert left_down == [(P, 0.0, A, 0.0), (0.0, TH, 0.0, T), (-P, 0.0, -A, 0.0),
                         (0.0, -TH, 0.0, -T)]
    mirrored = head_pattern(P, TH, A, T, first_side=-1.0, first_tilt_side=-1.0)
    assert mirrored == [tuple(-v for v in pose) for pose in left_down]
    assert head_pattern(P, 0.0, A, T) == [(P, 0.0, A, 0.0), (-P, 0.0, -A, 0.0)]
    assert head_pattern(0.0, TH, A, T) == [(0.0, TH, 0.0, T), (0.0, -TH, 0.0, -T)]
    assert head_pattern(0.0, 0.0, A, T) == []
    assert leading_pose(P, A, 1.0) == (P, 0.0, A, 0.0)
    assert leading_pose(P, A, -1.0) == (-P, 0.0, -A, 0.0)
    assert leading_pose(P, A, -1.0, TH, T, 1.0) == (-P, TH, -A, T)
    assert leading_pose(P, A, 1.0, TH, T, -1.0) == (P, -TH, A, -T)


def test_head_pattern_extends_the_eyes_views_to_the_sides_above_and_below():
    """With the defaults the head's points see 34 to 90 deg to either side at eye height and
    30 to 70 deg above and below straight ahead, where the eyes' sweep (62 deg x 38 deg)
    cannot reach."""
    poses = head_pattern(P, TH, A, T)
    for side in (1.0, -1.0):
        for az in np.radians(np.linspace(34.0, 90.0, 15)):
            for el in np.radians(np.linspace(-15.0, 15.0, 5)):
                assert seen_somewhere(poses, side * az, el), (side * math.degrees(az),
                                                              math.degrees(el))
        for el in np.radians(np.linspace(30.0, 70.0, 11)):
            for az in np.radians(np.linspace(-20.0, 20.0, 5)):
                assert seen_somewhere(poses, az, side * el), (math.degrees(az),
                                                              side * math.degrees(el))
    eyes_only = [(0.0, 0.0, p, t) for p, t in search_pattern(A, T)]
    assert not seen_somewhere(eyes_only, math.radians(80.0), 0.0)
    assert not seen_somewhere(eyes_only, 0.0, math.radians(55.0))


def test_defaults_fit_the_robot_and_bad_values_are_refused_by_name():
    check_search_config(CFG, JOINTS)
    assert CFG.stages == STAGES
    bad = [({'eye_pan_amplitude': 0.9}, 'eye_pan_amplitude'),
           ({'eye_tilt_amplitude': -0.1}, 'eye_tilt_amplitude'),
           ({'head_pan_amplitude': 0.6}, 'head_pan_amplitude'),
           ({'head_tilt_amplitude': 0.6}, 'head_tilt_amplitude'),
           ({'eye_speed': 3.6}, 'eye_speed'),
           ({'head_speed': 0.8}, 'head_speed'),
           ({'base_step': math.pi}, 'base_step'),
           ({'base_step': 0.0}, 'base_step'),
           ({'dwell': -1.0}, 'dwell'),
           ({'max_stage': 'legs'}, 'max_stage')]
    for change, name in bad:
        cfg = SearchConfig(**{**CFG.__dict__, **change})
        with pytest.raises(ValueError, match=f'^{name}'):
            check_search_config(cfg, JOINTS)


# -- the sweep ---------------------------------------------------------------------------------

def test_sweep_moves_at_the_speed_and_rests_at_every_point_in_order():
    vertices = search_pattern(A, T)
    sweep = Sweep(vertices, SPEED, DWELL, (0.2, -0.1), 0.0)
    eyes = np.array([0.2, -0.1])
    visits, rests, prev = [], {}, eyes.copy()
    t = 0.0
    for _ in range(int(15.0 / TICK)):
        t += TICK
        i = sweep.index
        sp = np.array(sweep.update(t, eyes))
        assert np.max(np.abs(sp - prev)) <= SPEED * TICK + 1e-12  # never faster than the speed
        prev = sp
        eyes = sp  # an ideal head: at the set-point by the next tick
        if np.allclose(sp, vertices[i], atol=1e-12):
            if not visits or visits[-1] != i:
                visits.append(i)
            rests[len(visits)] = rests.get(len(visits), 0.0) + TICK
    # One whole sweep in order, then it starts again.
    assert visits[:len(vertices) + 1] == list(range(len(vertices))) + [0]
    assert sweep.laps >= 1
    # Every rest lasts the dwell (to a tick or two: the arrival, the eyes catching up).
    full = [rests[k] for k in range(1, len(vertices) + 1)]
    assert all(DWELL <= r <= DWELL + 3 * TICK + 1e-9 for r in full), full


def test_sweep_axes_keep_their_own_speeds_and_arrive_together():
    speeds = np.array([0.7, 0.7, 2.5, 2.5])
    sweep = Sweep([(0.5, -0.2, -0.6, 0.3)], speeds, DWELL, (0.0, 0.0, 0.0, 0.0), 0.0)
    prev, t, arrived = np.zeros(4), 0.0, None
    while arrived is None:
        t += TICK
        sp = np.array(sweep.update(t))
        step = np.abs(sp - prev)
        assert np.all(step <= speeds * TICK + 1e-12)
        prev = sp
        # A straight line: every axis the same fraction of the way.
        assert np.allclose(sp / np.array([0.5, -0.2, -0.6, 0.3]), sp[0] / 0.5)
        if np.allclose(sp, (0.5, -0.2, -0.6, 0.3), atol=1e-12):
            arrived = t
    assert arrived == pytest.approx(0.5 / 0.7, abs=TICK)  # the neck pan's time sets the pace


def test_sweep_waits_for_joints_that_lag_then_goes_on_if_they_never_arrive():
    sweep = Sweep([(0.3, 0.0), (-0.3, 0.0)], SPEED, DWELL, (0.3, 0.0), 0.0)
    t = 0.0
    while sweep.index == 0:
        t += TICK
        sweep.update(t, (0.2, 0.0))  # 0.1 rad behind: the dwell waits, then SETTLE_MAX gives up
        assert t < 5.0
    assert t == pytest.approx(Sweep.SETTLE_MAX + DWELL, abs=2 * TICK)
    sweep = Sweep([(0.3, 0.0), (-0.3, 0.0)], SPEED, DWELL, (0.3, 0.0), 0.0)
    t = 0.0
    while sweep.index == 0:
        t += TICK
        sweep.update(t, (0.3, 0.0))
    assert t == pytest.approx(DWELL, abs=2 * TICK)


def test_sweep_after_a_long_gap_moves_a_bounded_step_and_refuses_bad_input():
    sweep = Sweep([(0.6, 0.0)], SPEED, DWELL, (0.0, 0.0), 0.0)
    pan, _ = sweep.update(5.0)
    assert pan == pytest.approx(SPEED * Sweep.MAX_STEP)
    with pytest.raises(ValueError):
        Sweep([], SPEED, DWELL, (0.0, 0.0), 0.0)
    with pytest.raises(ValueError):
        Sweep([(0.1, 0.0)], 0.0, DWELL, (0.0, 0.0), 0.0)
    with pytest.raises(ValueError):
        Sweep([(0.1, 0.0), (0.1, 0.0, 0.0)], SPEED, DWELL, (0.0, 0.0), 0.0)
    with pytest.raises(ValueError):
        Sweep([(0.1, 0.0)], SPEED, DWELL, (0.0, 0.0, 0.0), 0.0)


# -- the base's turn ---------------------------------------------------------------------------

class Base:
    """A base turning to its goal heading at base_driver's rate and acceleration limits."""

    def __init__(self, heading=0.0, blocked=False):
        self.heading, self.rate, self.goal, self.blocked = heading, 0.0, None, blocked

    def step(self, dt):
        if self.goal is None or self.blocked:
            return
        d = self.goal - self.heading
        wanted = math.copysign(min(BASE_RATE, math.sqrt(2.0 * BASE_ACCEL * abs(d))), d)
        self.rate += float(np.clip(wanted - self.rate, -BASE_ACCEL * dt, BASE_ACCEL * dt))
        self.heading += self.rate * dt


def test_base_turns_one_full_turn_in_steps_resting_after_each():
    base = Base(heading=0.3)
    turn = BaseTurn(CFG.base_step, -1.0, DWELL, base.heading, 0.0)
    assert turn.steps == math.ceil(2.0 * math.pi / CFG.base_step)
    goals, rests, t, arrived = [], [], 0.0, None
    while not turn.finished:
        t += TICK
        base.step(TICK)
        running = turn.goal is not None
        goal = turn.update(t, base.heading, base.rate)
        if running and turn.goal is None:
            arrived = t
        if goal is not None:
            if arrived is not None:
                rests.append(t - arrived)
            goals.append(goal)
            base.goal = goal
        assert t < 30.0
    # Toward the right (negative yaw), each step base_step, the last one making it a full turn.
    expected = [0.3 - min(k * CFG.base_step, 2.0 * math.pi) for k in range(1, turn.steps + 1)]
    assert goals == pytest.approx(expected)
    assert abs(base.heading - (0.3 - 2.0 * math.pi)) <= BaseTurn.ARRIVED
    assert rests == pytest.approx([DWELL] * (turn.steps - 1), abs=1.5 * TICK)
    assert turn.update(t + 1.0, base.heading, 0.0) is None  # nothing after the full turn


def test_base_step_starts_after_the_dwell_and_a_stalled_base_moves_on():
    turn = BaseTurn(1.0, 1.0, 0.5, 0.0, 0.0)
    assert turn.update(0.0, 0.0, 0.0) == pytest.approx(1.0)  # the first step at once
    assert turn.update(0.1, 1.0, 0.0) is None                # arrived: rests
    assert turn.goal is None and turn.done_steps == 1
    assert turn.update(0.4, 1.0, 0.0) is None                # still resting
    assert turn.update(0.61, 1.0, 0.0) == pytest.approx(2.0)
    # Blocked: no motion for STALL_TIME, then the next step anyway.
    t = 0.61
    while turn.done_steps == 1:
        t += TICK
        turn.update(t, 1.0, 0.0)
    assert t - 0.61 == pytest.approx(BaseTurn.STALL_TIME, abs=2 * TICK)
    with pytest.raises(ValueError):
        BaseTurn(math.pi, 1.0, 0.2, 0.0, 0.0)


# -- escalation --------------------------------------------------------------------------------

class Robot:
    """A search driving a head whose joints follow the set-points at their max speed and
    acceleration, and a base that turns to its goals at base_driver's limits."""

    def __init__(self, cfg=CFG, side=(1.0, 1.0), head=(0.0, 0.0, 0.1, 0.0), wheels=True):
        self.head = np.array(head, dtype=float)
        self.velocity = np.zeros(4)
        self.base = Base()
        self.wheels = wheels
        self.t = 0.0
        self.search = Search(cfg, self.head[:2], self.head[2:], side, self.t)

    def tick(self):
        self.t += TICK
        heading = self.base.heading if self.wheels else None
        cmd = self.search.update(self.t, self.head, heading, self.base.rate)
        target = np.array(cmd.head)
        assert MODEL.within_limits(six(target))
        # Each joint heads for the set-point, braking in time, within its limits.
        d = target - self.head
        wanted = np.sign(d) * np.minimum(HEAD_SPEED, np.sqrt(2.0 * HEAD_ACCEL * np.abs(d)))
        self.velocity += np.clip(wanted - self.velocity, -HEAD_ACCEL * TICK, HEAD_ACCEL * TICK)
        move = self.velocity * TICK
        self.head = np.where(np.abs(move) >= np.abs(d), target, self.head + move)
        self.velocity = np.where(self.head == target, 0.0, self.velocity)
        if cmd.base_heading is not None:
            self.base.goal = cmd.base_heading
        self.base.step(TICK)
        return cmd


def test_the_search_escalates_eyes_head_base_then_starts_over():
    r = Robot()
    rows = []
    while r.search.cycles == 0 or r.search.stage != 'head':
        rows.append((r.t, r.tick(), r.head.copy(), r.base.heading))
        assert r.t < 60.0
    stages = [cmd.stage for _, cmd, _, _ in rows]
    order = [s for i, s in enumerate(stages) if i == 0 or stages[i - 1] != s]
    assert order == ['eyes', 'head', 'base', 'eyes', 'head']
    assert [cmd.stage for _, cmd, _, _ in rows if cmd.started] == order
    eyes = rows[:stages.index('head')]  # the first eyes stage, the first head stage
    head = rows[stages.index('head'):stages.index('base')]
    # Eyes: the neck holds, the base gets no goal.
    assert all(np.array_equal(h[:2], (0.0, 0.0)) for _, _, h, _ in eyes)
    assert all(cmd.base_heading is None for _, cmd, _, _ in eyes)
    # Head: the neck reaches both sides and up and down, the base still holds.
    necks = np.array([h[:2] for _, _, h, _ in head])
    assert necks[:, 0].max() == pytest.approx(P) and necks[:, 0].min() == pytest.approx(-P)
    assert necks[:, 1].max() == pytest.approx(TH) and necks[:, 1].min() == pytest.approx(-TH)
    assert all(cmd.base_heading is None for _, cmd, _, _ in head)
    assert all(heading == 0.0 for _, _, _, heading in head)
    # Base: the head at its leading pose (left), one full turn to the left in goal steps.
    base = [row for row in rows if row[1].stage == 'base']
    goals = [cmd.base_heading for _, cmd, _, _ in base if cmd.base_heading is not None]
    step = CFG.base_step
    assert goals == pytest.approx([step, 2.0 * step, 2.0 * math.pi])
    assert np.allclose(base[-1][2], leading_pose(P, A, 1.0), atol=1e-9)
    assert r.base.heading == pytest.approx(2.0 * math.pi, abs=BaseTurn.ARRIVED)
    # How long each stage took (s) with joints and base at their limits.
    starts = [row[0] for row in rows if row[1].started] + [rows[-1][0]]
    took = dict(zip(order[:3], np.diff(starts)[:3]))  # the first eyes, head and base stages
    print('stage durations (s): ' + ', '.join(f'{s} {d:.2f}' for s, d in took.items()))
    assert took['eyes'] < 3.5 and took['head'] < 5.0 and took['base'] < 8.0, took


def test_max_stage_limits_the_escalation_and_a_missing_stage_is_skipped():
    r = Robot(cfg=SearchConfig(max_stage='eyes'))
    for _ in range(int(12.0 / TICK)):
        cmd = r.tick()
        assert cmd.stage == 'eyes' and cmd.base_heading is None
        assert np.array_equal(r.head[:2], (0.0, 0.0))
    assert r.search.cycles >= 2
    r = Robot(cfg=SearchConfig(max_stage='head'))
    seen = set()
    for _ in range(int(20.0 / TICK)):
        cmd = r.tick()
        seen.add(cmd.stage)
        assert cmd.base_heading is None
    assert seen == {'eyes', 'head'} and r.search.cycles >= 1
    # No neck amplitudes: the head stage has nothing to add; no wheels: no base stage.
    r = Robot(cfg=SearchConfig(head_pan_amplitude=0.0, head_tilt_amplitude=0.0), wheels=False)
    for _ in range(int(12.0 / TICK)):
        cmd = r.tick()
        assert cmd.stage == 'eyes' and cmd.base_heading is None
    assert r.search.cycles >= 2


def test_every_stage_looks_first_to_the_side_the_target_was_last_seen_on():
    for side in ((1.0, 1.0), (-1.0, -1.0)):
        r = Robot(side=side)
        first = {}
        goal = None
        while goal is None:
            cmd = r.tick()
            goal = cmd.base_heading
            for i, axis in ((0, 'neck_pan'), (1, 'neck_tilt'), (2, 'eye_pan'), (3, 'eye_tilt')):
                key = (cmd.stage, axis)
                if key not in first and abs(cmd.head[i]) > 0.2:
                    first[key] = math.copysign(1.0, cmd.head[i])
        s, t = side
        assert first[('eyes', 'eye_pan')] == s and first[('eyes', 'eye_tilt')] == t
        assert first[('head', 'neck_pan')] == s and first[('head', 'neck_tilt')] == t
        assert math.copysign(1.0, goal) == s  # the base turns that way too


def time_to_view(point, side=(1.0, 1.0), limit=20.0):
    """Seconds of search until ``point`` (base_link at the start, m) lands in an image."""
    r = Robot(side=side)
    while r.t < limit:
        if in_view(r.head, point, r.base.heading):
            return r.t
        r.tick()
    return math.inf


def test_a_target_anywhere_around_or_above_or_below_lands_in_view_in_bounded_time():
    """Every 15 deg around at eye height, and 50 deg above and below ahead and to the sides:
    the worst case is a target behind on the side away from the first turn."""
    times = {}
    for az in range(0, 360, 15):
        times[(az, 0)] = time_to_view(point_at(math.radians(az), 0.0))
    for az in (-60, 0, 60):
        for el in (-50, 50):
            times[(az, el)] = time_to_view(point_at(math.radians(az), math.radians(el)))
    worst = max(times, key=times.get)
    print(f'search time to view: worst {times[worst]:.2f} s at azimuth {worst[0]} deg, '
          f'elevation {worst[1]} deg; behind {times[(180, 0)]:.2f} s')
    assert all(math.isfinite(v) for v in times.values()), times
    assert times[worst] <= 10.0, times
    # Mirrored side: the mirrored placement takes the same time.
    assert time_to_view(point_at(math.radians(-135.0), 0.0), side=(-1.0, 1.0)) == \
        pytest.approx(times[(135, 0)], abs=2 * TICK)


def test_later_cycles_tilt_the_turning_head_so_targets_high_or_low_behind_are_found():
    r = Robot()
    tilts = []
    while r.search.cycles < 3:
        cmd = r.tick()
        if cmd.stage == 'base' and cmd.base_heading is not None:
            tilts.append((r.search.cycles, round(cmd.head[1], 6), round(cmd.head[3], 6)))
        assert r.t < 60.0
    by_cycle = {c: (n, e) for c, n, e in tilts}
    # Level first, then toward the first tilt side (down), then the other (up).
    assert by_cycle == {0: (0.0, 0.0), 1: (round(TH, 6), round(T, 6)),
                        2: (round(-TH, 6), round(-T, 6))}
    for el in (45.0, -45.0):
        t = time_to_view(point_at(math.pi, math.radians(el)), limit=60.0)
        print(f'behind at {el:+.0f} deg elevation: in view after {t:.1f} s of search')
        assert t < 45.0
