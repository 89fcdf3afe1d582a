"""The eyes' search while the target is lost (gaze_controller.controller), without ROS: the
pattern, the set-point sweep, and the controller's transitions (start-up, loss, a pixel or a
point ending it, idle, the parameter switch, bad parameters)."""

import math

from gaze_controller.controller import (CONTROLLER_PARAMETERS, CycleOutput, EyeSearch,
                                        GazeController, search_pattern)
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
TICK = 1.0 / 30.0
# Half the horizontal / vertical view of a camera (rad): 200 / 350 and 150 / 350 px.
HALF_VIEW_U = math.atan2(200.0, 350.0)
HALF_VIEW_V = math.atan2(150.0, 350.0)


def joints(q):
    out = {n: (float(v), 0.0) for n, v in zip(HEAD_JOINTS, q)}
    out['left_wheel'] = (0.0, 0.0)
    out['right_wheel'] = (0.0, 0.0)
    return out


class Robot:
    """A controller and a head that reaches each command by the next tick (t in s)."""

    def __init__(self, q=None, **params):
        self.c = GazeController(MODEL, {'mode': 'track', 'strategy': 'hierarchy',
                                        'eye_policy': 'symmetric', 'actuation_lead': 0.0,
                                        **params})
        self.q = np.zeros(6) if q is None else np.array(q, dtype=float)
        self.t = 1.0
        self.c.on_joint_state(self.t, joints(self.q))

    def tick(self, dt=TICK):
        """Advance dt, report the joints, run the periodic checks; the search output or None."""
        self.t += dt
        self.c.on_joint_state(self.t, joints(self.q))
        hold = self.c.check_timeout(self.t)
        if hold is not None and hold.head is not None:
            self.q = hold.head.copy()
        out = self.c.search_cycle(self.t)
        if out is not None:
            self.q = out.head.copy()
        return out

    def run(self, duration):
        """Ticks for ``duration`` s: the list of (t, search output or None, q after)."""
        rows = []
        for _ in range(int(round(duration / TICK))):
            out = self.tick()
            rows.append((self.t, out, self.q.copy()))
        return rows

    def point(self, xyz):
        self.t += TICK
        self.c.on_joint_state(self.t, joints(self.q))
        out = self.c.on_target(self.t, np.asarray(xyz, dtype=float), self.t + 0.01)
        if isinstance(out, CycleOutput) and out.head is not None:
            self.q = out.head.copy()
        return out


# -- the pattern -------------------------------------------------------------------------------

def test_pattern_centre_then_corners_left_and_down_first_and_mirrored():
    left = search_pattern(A, T)
    assert left == [(0.0, 0.0), (A, T), (A, -T), (-A, -T), (-A, T)]
    right = search_pattern(A, T, first_side=-1.0)
    assert right == [(-p, t) for p, t in left]
    up = search_pattern(A, T, first_tilt_side=-1.0)
    assert up == [(p, -t) for p, t in left]
    moves = np.abs(np.diff(np.array(left + left[:1]), axis=0))
    assert moves[:, 0].max() <= 2.0 * A and moves[:, 1].max() <= 2.0 * T


def seen_somewhere(vertices, az, el, distance=3.0):
    """A target at azimuth / elevation (rad) from between the cameras (home neck) lands inside
    one image (2 px in) at some point of the pattern, on the robot's camera model."""
    centre = np.array([0.03, 0.0, 1.25])
    p = centre + distance * np.array([math.cos(el) * math.cos(az),
                                      math.cos(el) * math.sin(az), math.sin(el)])
    width, height = MODEL.camera['left'].width, MODEL.camera['left'].height
    for pan, tilt in vertices:
        for uv in MODEL.project_both(np.array([0.0, 0.0, pan, tilt, pan, tilt]), p):
            if 2.0 <= uv[0] <= width - 3.0 and 2.0 <= uv[1] <= height - 3.0:
                return True
    return False


def test_pattern_views_cover_the_field_without_gaps():
    """Defaults: +-62 deg x +-38 deg (the approach target sits at 35 deg) and a 38 deg cone
    (the step scenario's targets lie within 40 deg); nothing there is missed at the points."""
    vertices = search_pattern(A, T)
    for az in np.radians(np.linspace(-62.0, 62.0, 32)):
        for el in np.radians(np.linspace(-38.0, 38.0, 20)):
            assert seen_somewhere(vertices, az, el), (math.degrees(az), math.degrees(el))
    for angle in np.radians(np.linspace(0.0, 360.0, 37)):
        az, el = math.radians(38.0) * math.cos(angle), math.radians(38.0) * math.sin(angle)
        assert seen_somewhere(vertices, az, el), (math.degrees(az), math.degrees(el))
    # Without the centre the middle strip would be missed: the test can tell a gap.
    assert not seen_somewhere(vertices[1:], 0.0, math.radians(-1.0))


def test_pattern_with_a_zero_amplitude_is_one_line():
    assert search_pattern(A, 0.0) == [(0.0, 0.0), (A, 0.0), (-A, 0.0)]
    assert search_pattern(0.0, T) == [(0.0, 0.0), (0.0, T), (0.0, -T)]
    assert search_pattern(0.0, 0.0) == [(0.0, 0.0)]


@pytest.mark.parametrize('a, t', [(-0.1, 0.2), (0.3, math.nan), (math.inf, 0.0)])
def test_pattern_refuses_bad_amplitudes(a, t):
    with pytest.raises(ValueError, match='amplitudes'):
        search_pattern(a, t)


# -- the sweep ---------------------------------------------------------------------------------

def test_sweep_moves_at_the_speed_and_rests_at_every_point_in_order():
    vertices = search_pattern(A, T)
    sweep = EyeSearch(vertices, SPEED, DWELL, (0.2, -0.1), 0.0)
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
    # Every rest lasts the dwell (to a tick or two: the arrival, the eyes catching up).
    full = [rests[k] for k in range(1, len(vertices) + 1)]
    assert all(DWELL <= r <= DWELL + 3 * TICK + 1e-9 for r in full), full


def test_sweep_waits_for_eyes_that_lag_then_goes_on_if_they_never_arrive():
    sweep = EyeSearch([(0.3, 0.0), (-0.3, 0.0)], SPEED, DWELL, (0.3, 0.0), 0.0)
    # The eyes lag 0.1 rad behind: the dwell waits for them, then SETTLE_MAX gives up.
    t = 0.0
    while sweep.index == 0:
        t += TICK
        sweep.update(t, (0.2, 0.0))
        assert t < 5.0
    assert t == pytest.approx(EyeSearch.SETTLE_MAX + DWELL, abs=2 * TICK)
    sweep = EyeSearch([(0.3, 0.0), (-0.3, 0.0)], SPEED, DWELL, (0.3, 0.0), 0.0)
    t = 0.0
    while sweep.index == 0:
        t += TICK
        sweep.update(t, (0.3, 0.0))
    assert t == pytest.approx(DWELL, abs=2 * TICK)


def test_sweep_after_a_long_gap_moves_a_bounded_step():
    sweep = EyeSearch([(0.6, 0.0)], SPEED, DWELL, (0.0, 0.0), 0.0)
    pan, _ = sweep.update(5.0)
    assert pan == pytest.approx(SPEED * EyeSearch.MAX_STEP)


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


def test_a_whole_sweep_reaches_every_point_of_the_pattern():
    r = Robot()
    rows = r.run(DELAY + 12.0)
    q = np.array([row[2] for row in rows])
    assert all(MODEL.within_limits(out.head) for _, out, _ in rows if out is not None)
    for pan, tilt in search_pattern(A, T):
        hit = np.abs(q[:, 2] - pan) + np.abs(q[:, 3] - tilt) < 1e-9
        assert hit.any(), (pan, tilt)


def test_after_a_loss_the_neck_holds_and_the_sweep_starts_toward_where_the_target_went():
    r = Robot(q=[0.2, 0.1, 0.0, 0.0, 0.0, 0.0], target_timeout=0.5)
    for _ in range(10):
        r.point((1.5, -0.6, 1.6))  # right of the head, above it
    neck = r.q[:2].copy()
    rows = r.run(0.5 - TICK)
    assert all(out is None for _, out, _ in rows)  # not lost yet: no search
    assert r.c.base_status(r.t)['target_lost'] == 0.0
    rows = r.run(5.0)
    assert r.c.base_status(r.t)['target_lost'] == 1.0
    outs = [out for _, out, _ in rows if out is not None]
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
])
def test_bad_search_parameters_are_refused(params, name):
    with pytest.raises(ValueError, match=name):
        GazeController(MODEL, {'mode': 'track', **params})
    c = GazeController(MODEL, {'mode': 'track'})
    with pytest.raises(ValueError, match=name):
        c.set_params(params)
    assert c.cfg.search_pan_amplitude == A  # unchanged

