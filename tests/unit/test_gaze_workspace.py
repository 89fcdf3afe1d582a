"""The hierarchy over the whole reachable workspace, for both eye policies, without ROS.

Targets are sampled (seeded) near and far, high and low, left and right. Whether a policy can
fixate a target at all is decided independently of the code under test: ``verge`` by
head_kinematics' closed form (``HeadModel.verge_eyes``) over a grid of neck poses, ``symmetric``
by a bounded numerical solve (scipy) of du_l + du_r = 0, dv_l + dv_r = 0 over the neck and the
common eye angles, both through ``HeadModel.project_both`` and ``MARGIN`` inside every joint
limit. The hierarchy then runs in closed loop on a stepper model (each joint follows
``ramp_position`` at its speed and acceleration limits, clamped to its range; the base turns at
most ``BASE_RATE`` toward the goals) until every joint is at rest. There the true pixels
(``HeadModel.project_both``) must sit within ``TOL_PX`` of the policy's desired pixels:
``symmetric``: |du_l + du_r| / 2 and |dv_l + dv_r| / 2 (the symmetric pair with the same
disparity, as ``ros_ws/tools/groundtruth.py`` measures), ``verge``: |du| and |dv| of both images.

The base must not turn for a target that the head and the eyes reach inside the ranges the
hierarchy gives them (``base_free``): some neck pan within ``head_pan_max`` lets both eyes fixate
it with their pans inside ``eye_pan_working_limit`` (the head turns the limiting eye to that limit,
A.4; checked from ``FAR_ENOUGH`` on), or its bearing from the neck lies within ``head_pan_max``
(the head can face it, as it does for a target so near that the eyes converge beyond their
working limit). Beyond these ranges the base turning is the hierarchy's design (A.5), and the
target must be fixated once it has turned.
"""

import functools
import math

from gaze_controller.eye_pose import symmetric_eye_pose
from gaze_controller.geometry import HeadGeometry
from gaze_controller.hierarchy import HierarchyStrategy, ramp_position
from gaze_controller.strategy import BaseState, make_strategy
from head_kinematics.description import HEAD_JOINTS
from head_kinematics.robot_model import HeadModel
import numpy as np
import pytest
from scipy.optimize import least_squares

MODEL = HeadModel()
GEOM = HeadGeometry(MODEL)
LO, HI = np.asarray(MODEL.lower, dtype=float), np.asarray(MODEL.upper, dtype=float)
CENTRE = {s: np.array([MODEL.camera[s].cx, MODEL.camera[s].cy]) for s in ('left', 'right')}
DEG = math.pi / 180.0
DEFAULTS = {spec.name: spec.default for spec in HierarchyStrategy.PARAMETERS}
E_P = DEFAULTS['hierarchy.eye_pan_working_limit']
HEAD_PAN_MAX = DEFAULTS['hierarchy.head_pan_max']
EYE_HEIGHT = float(GEOM.neck_origin[2] - GEOM.module['left'][1])  # m above base_link
VMAX = np.asarray(MODEL.max_velocity, dtype=float)
AMAX = np.array([MODEL.description.joints[n].max_acceleration for n in HEAD_JOINTS])

MARGIN = 0.5 * DEG   # rad: reachability is decided this far inside every joint limit
TOL_PX = 1.0         # px: largest image error at rest
DT = 1.0 / 30.0      # s: control cycle of the closed loop
BASE_RATE = 1.5      # rad/s: fastest base turn of the loop (base_driver's default)
MAX_CYCLES = 300     # 10 s of simulated time to come to rest
# rad per cycle: at rest below this (a tenth of a 0.072 deg stepper step; a turning base slows
# down geometrically as the head's excess vanishes, and the eyes follow it)
REST = 1e-4
NECK_GRID = 9        # neck poses per axis tried by the verge reachability check
FAR_ENOUGH = 0.5     # m: the eyes' half-vergence stays well inside their working limit beyond
# rad: margin of the working-limit test: the neck tilt the hierarchy holds moves the eyes by up to
# 0.1 m along the line of sight, which turns their angles to a target 0.5 m away by up to ~3 deg
BASE_MARGIN = 3.0 * DEG


# -- independent reachability --------------------------------------------------------------------

def verge_solutions(point):
    """Joint vectors (6,) that centre ``point`` (base_link, m) in both cameras, MARGIN inside.

    head_kinematics' closed form on a grid of neck poses; an empty list means unreachable (or
    reachable only between grid points).
    """
    out = []
    for pan in np.linspace(LO[0] + MARGIN, HI[0] - MARGIN, NECK_GRID):
        for tilt in np.linspace(LO[1] + MARGIN, HI[1] - MARGIN, NECK_GRID):
            sol = MODEL.verge_eyes(point, pan, tilt)
            if sol.reachable and np.all(sol.q[2:] >= LO[2:] + MARGIN) \
                    and np.all(sol.q[2:] <= HI[2:] - MARGIN):
                out.append(sol.q)
    return out


def _symmetric_conditions(x, point):
    """(du_l + du_r, dv_l + dv_r) (px) at neck (x0, x1) and both eyes at (x2, x3) (URDF, rad)."""
    uv_l, uv_r = MODEL.project_both(np.array([x[0], x[1], x[2], x[3], x[2], x[3]]), point)
    f = (uv_l - CENTRE['left']) + (uv_r - CENTRE['right'])
    return np.where(np.isfinite(f), f, 1e4)


def symmetric_reachable(point, verge_qs):
    """True if a neck pose and common eye angles MARGIN inside the limits meet both symmetric
    conditions for ``point`` (scipy): first the eyes alone at the neck pose of a verge solution,
    then neck and eyes together from that solution and from a few fixed poses."""
    lo, hi = LO[:4] + MARGIN, HI[:4] - MARGIN
    starts = [np.array([q[0], q[1], 0.5 * (q[2] + q[4]), 0.5 * (q[3] + q[5])])
              for q in verge_qs[:1]]
    for s in starts:
        def eyes_only(x, neck=s[:2]):
            return _symmetric_conditions(np.concatenate([neck, x]), point)

        r = least_squares(eyes_only, s[2:], bounds=(lo[2:], hi[2:]), xtol=1e-10, ftol=1e-10)
        if np.max(np.abs(r.fun)) < 1e-4:
            return True
    starts += [np.array(s) for s in ((0.0, 0.4, 0.0, 0.5), (0.0, 0.0, 0.0, 0.0),
                                     (0.0, -0.4, 0.0, -0.5))]
    for s in starts:
        r = least_squares(_symmetric_conditions, np.clip(s, lo + 1e-9, hi - 1e-9),
                          args=(point,), bounds=(lo, hi), xtol=1e-10, ftol=1e-10)
        if np.max(np.abs(r.fun)) < 1e-4:
            return True
    return False


def bearing(point):
    """Angle (rad) of a base_link point about the neck axis, left positive."""
    return math.atan2(point[1], point[0])


def base_free(point, verge_qs):
    """True if the head and the eyes reach ``point`` inside the hierarchy's ranges (docstring).

    The working-limit test (``BASE_MARGIN`` inside the limits) is made for targets at least
    ``FAR_ENOUGH`` from the neck axis only: nearer, the eyes converge by an angle that the
    neck tilt changes a lot (it moves the eyes back and forth) and that may exceed the working
    limit at the tilt the hierarchy chooses; the head then faces the target, which the bearing
    test covers.
    """
    if abs(bearing(point)) <= HEAD_PAN_MAX - MARGIN:
        return True
    if math.hypot(point[0], point[1]) < FAR_ENOUGH:
        return False
    lim_head, lim_eye = HEAD_PAN_MAX - BASE_MARGIN, E_P - BASE_MARGIN
    return any(abs(q[0]) <= lim_head and abs(q[2]) <= lim_eye and abs(q[4]) <= lim_eye
               for q in verge_qs)


# -- closed loop ---------------------------------------------------------------------------------

def image_error(policy, q, point):
    """Largest pixel error (px) of ``point`` (base_link) at joints ``q`` for ``policy``."""
    uv_l, uv_r = MODEL.project_both(q, point)
    d_l, d_r = uv_l - CENTRE['left'], uv_r - CENTRE['right']
    if policy == 'symmetric':
        err = np.abs(d_l + d_r) / 2.0
    else:
        err = np.maximum(np.abs(d_l), np.abs(d_r))
    return float(np.max(err)) if np.all(np.isfinite(err)) else math.inf


def _turned(point, yaw):
    """A point fixed in the world, in base_link after the base turned by ``yaw`` (rad)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * point[0] + s * point[1], -s * point[0] + c * point[1], point[2]])


def settle(policy, point, q0=None):
    """Run the hierarchy until the head and the base are at rest.

    Each joint follows its time-optimal stepper profile from its measured position and
    velocity (which the hierarchy is given, as joint_states would). Returns ``(error_px,
    base_turn_rad, q, at_rest)``: the image error and joints (6,) at the end, the total base
    rotation (rad, absolute) and whether everything came to rest within MAX_CYCLES (a level
    that keeps toggling never does).
    """
    strat = make_strategy('hierarchy', MODEL, {'eye_policy': policy})
    q = np.zeros(6) if q0 is None else np.array(q0, dtype=float)
    v = np.zeros(6)
    strat.reset(q)
    yaw = turned = 0.0
    still = 0
    for k in range(MAX_CYCLES):
        state = BaseState(mode='track', head_velocity=tuple(v), heading=yaw)
        cmd = strat.solve(_turned(point, yaw), q, state, DT, k * DT)
        q_next = np.clip([ramp_position(q[j], v[j], cmd.head[j], VMAX[j], AMAX[j], DT)
                          for j in range(6)], LO, HI)
        v = (q_next - q) / DT
        step = max(-BASE_RATE * DT, min(BASE_RATE * DT, cmd.base_yaw))
        yaw += step
        turned += abs(step)
        moved = float(np.max(np.abs(q_next - q))) + abs(step)
        q = q_next
        still = still + 1 if moved < REST else 0
        if still >= 5:
            return image_error(policy, q, _turned(point, yaw)), turned, q, True
    return image_error(policy, q, _turned(point, yaw)), turned, q, False


# -- the sample ----------------------------------------------------------------------------------

def search_corner(rng):
    """Joints (6,) (URDF, rad) where the head stage of the search may leave the head: the neck
    at its pan and tilt limits, the eyes at the corners of their pattern (0.6 / 0.35 rad)."""
    hp, ht, ep, et = rng.choice([-1.0, 1.0], 4) * (HI[0], HI[1], 0.6, 0.35)
    return np.array([hp, ht, ep, et, ep, et])


def _sample_workspace(seed, per_near, per_far):
    """``(target, verge solutions, symmetric reachable, start joints)``: targets (base_link, m)
    in the eight strata near / far x low / high x left / right, ``per_near`` in each near one
    (0.25-0.8 m from the neck axis, where the eyes converge and the neck moves them most) and
    ``per_far`` in each far one (0.8-3 m); only targets that at least one policy reaches."""
    rng = np.random.default_rng(seed)
    out = []
    for near in (True, False):
        for low in (True, False):
            for side in (1.0, -1.0):
                found = 0
                for _ in range(50):
                    if found == (per_near if near else per_far):
                        break
                    if near:
                        dist = rng.uniform(0.25, 0.8)
                    else:
                        dist = math.exp(rng.uniform(math.log(0.8), math.log(3.0)))
                    az = side * rng.uniform(2.0, 60.0) * DEG
                    # Elevation from the eyes' height: down to 65 deg below, up to 55 above.
                    el = -rng.uniform(2.0, 65.0) * DEG if low else rng.uniform(2.0, 55.0) * DEG
                    h = min(max(EYE_HEIGHT + dist * math.tan(el), 0.0), 2.8)
                    point = np.array([dist * math.cos(az), dist * math.sin(az), h])
                    # Every other target starts from rest, the others from a corner of the
                    # search's patterns (neck and eyes at their amplitudes, either way).
                    q0 = np.zeros(6) if len(out) % 2 == 0 else search_corner(rng)
                    qs = verge_solutions(point)
                    sym = symmetric_reachable(point, qs)
                    if qs or sym:
                        out.append((point, qs, sym, q0))
                        found += 1
    return out


@functools.lru_cache(maxsize=1)
def workspace():
    """The seeded sample both policies' tests share (32 targets)."""
    return _sample_workspace(seed=14, per_near=6, per_far=2)


def _describe(point):
    return (f'target {np.round(point, 3)} m (distance {math.hypot(point[0], point[1]):.2f} m, '
            f'bearing {bearing(point) / DEG:.1f} deg, {point[2] - EYE_HEIGHT:+.2f} m from eye '
            'level)')


@pytest.mark.parametrize('policy', ['symmetric', 'verge'])
def test_every_reachable_target_is_fixated_and_the_base_stays_when_it_can(policy):
    sample = workspace()
    tested = base_checked = 0
    worst = 0.0
    problems = []
    for point, qs, sym, q0 in sample:
        if not (sym if policy == 'symmetric' else qs):
            continue
        tested += 1
        err, turned, q, at_rest = settle(policy, point, q0)
        worst = max(worst, err)
        what = f'{_describe(point)} from joints {np.round(np.degrees(q0), 1)} deg'
        if not at_rest:
            problems.append(f'{what}: never at rest, {err:.2f} px')
        elif err > TOL_PX:
            problems.append(f'{what}: {err:.2f} px at joints {np.round(np.degrees(q), 1)} deg')
        if base_free(point, qs):
            base_checked += 1
            if turned > 0.0:
                problems.append(f'{what}: the base turned {turned / DEG:.1f} deg')
    # The sample spans the workspace: most targets count, near and far, high and low.
    assert tested >= 24 and base_checked >= 16, (tested, base_checked)
    assert not problems, f'{policy}: worst {worst:.2f} px; ' + '; '.join(problems)


# -- the case ---------------------------------------------------------------------------

# Targets close to the robot, well below eye level, 15 deg to one side: (distance from the neck
# axis, depth below eye level) in m. The head starts at rest, or where the head stage of the
# search may leave it: the neck at its pan limit away from the target and tilted down, or toward
# it and tilted up, the eyes turned the same way. (Before: symmetric from "away" stayed 12 px
# below the desired pixel with both eye tilts at 45 deg and the neck at both its limits; from
# other starts the base turned 3-9 deg, or the neck never came to rest, with either policy.)
NEAR_LOW = [(0.35, 0.5, 1.0), (0.4, 0.6, -1.0), (0.4, 1.0, 1.0)]  # side: +1 left, -1 right


def starts(side):
    """Start joints (6,) (URDF, rad) for a target on ``side`` (+1 left, -1 right)."""
    away = np.array([-side * HEAD_PAN_MAX, 0.52, -side * 0.6, 0.35, -side * 0.6, 0.35])
    toward_up = np.array([side * HEAD_PAN_MAX, -0.52, side * 0.6, -0.35, side * 0.6, -0.35])
    return {'rest': np.zeros(6), 'away': away, 'toward, up': toward_up}


def near_low_target(dist, depth, side):
    az = side * 15.0 * DEG
    return np.array([dist * math.cos(az), dist * math.sin(az), EYE_HEIGHT - depth])


@pytest.mark.parametrize('dist,depth,side', NEAR_LOW)
def test_a_near_low_target_to_one_side_is_fixated_by_both_policies(dist, depth, side):
    point = near_low_target(dist, depth, side)
    qs = verge_solutions(point)
    assert qs and symmetric_reachable(point, qs), f'{_describe(point)} must be reachable'
    assert base_free(point, qs)
    problems = []
    for policy in ('symmetric', 'verge'):
        for start, q0 in starts(side).items():
            err, turned, q, at_rest = settle(policy, point, q0)
            what = f'{policy} from {start}'
            if not at_rest or err > TOL_PX:
                problems.append(f'{what}: {err:.2f} px (at rest: {at_rest}) at joints '
                                f'{np.round(np.degrees(q), 1)} deg')
            if turned > 0.0:
                problems.append(f'{what}: the base turned {turned / DEG:.1f} deg')
    assert not problems, f'{_describe(point)}: ' + '; '.join(problems)


# -- the symmetric pose itself -------------------------------------------------------------------

def test_symmetric_pose_is_found_wherever_it_lies_inside_the_ranges():
    """Head-frame targets low or high and to one side, needing large pan and tilt at once.

    Before, the first tilt pass ran at pan 0, where such a target needs more tilt than at the
    solution's pan, and a tilt beyond the range there ended the search.
    """
    rng = np.random.default_rng(3)
    (plo, phi), (tlo, thi) = GEOM.eye_pan_range, GEOM.eye_tilt_range
    checked = 0
    for _ in range(120):
        # Pick the pose first (|pan| 20-45 deg, |tilt| 30-45 deg), then a target it sees about
        # symmetrically: on the axis from the modules' middle; the numerical solver refines it.
        pan = rng.choice([-1.0, 1.0]) * rng.uniform(20.0 * DEG, phi - MARGIN)
        tilt = rng.choice([-1.0, 1.0]) * rng.uniform(30.0 * DEG, thi - MARGIN)
        depth = rng.uniform(0.3, 2.5)
        c = math.cos(tilt)
        direction = (c * math.sin(pan), math.sin(tilt), c * math.cos(pan))
        mid = [0.5 * (a + b) for a, b in zip(GEOM.module['left'], GEOM.module['right'])]
        p_head = tuple(mid[i] + depth * direction[i] for i in range(3))
        point = GEOM.base_from_robot(p_head)  # the neck at rest: head frame = robot frame

        def conditions(x, point=point):
            # Both eyes at paper pan x[0], tilt x[1]; pixels through HeadModel.
            q = GEOM.joints_from_paper(0.0, 0.0, x[0], x[1], x[0], x[1])
            uv_l, uv_r = MODEL.project_both(q, point)
            return (uv_l - CENTRE['left']) + (uv_r - CENTRE['right'])

        ref = least_squares(conditions, [pan, tilt], bounds=([plo, tlo], [phi, thi]),
                            xtol=1e-14, ftol=1e-14)
        if np.max(np.abs(ref.fun)) > 1e-6 or not (
                plo + MARGIN <= ref.x[0] <= phi - MARGIN
                and tlo + MARGIN <= ref.x[1] <= thi - MARGIN):
            continue
        checked += 1
        pose = symmetric_eye_pose(GEOM, p_head)
        assert pose.ok, (p_head, np.degrees(ref.x), pose.reason)
        assert np.max(np.abs(conditions([pose.l_pan, pose.l_tilt]))) <= 1e-6
        assert pose.l_pan == pytest.approx(ref.x[0], abs=1e-7)
        assert pose.l_tilt == pytest.approx(ref.x[1], abs=1e-7)
    assert checked >= 70


def test_symmetric_pose_out_of_range_names_the_angle_and_meets_the_other_condition():
    """A target needing more tilt than the eyes have: the best effort holds the tilt at its
    limit and still meets the pan condition (du_l + du_r = 0), so the head gets a usable pan."""
    p_head = (0.15, 0.9, 0.45)  # far below the eyes, a little to the right
    pose = symmetric_eye_pose(GEOM, p_head)
    assert not pose.ok and 'tilt' in pose.reason and 'pan' not in pose.reason
    assert pose.l_tilt == pytest.approx(GEOM.eye_tilt_range[1])
    assert abs(pose.residual_u) <= 1e-6
    assert pose.residual_v > 1.0
