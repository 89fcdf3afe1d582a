"""Paper 002's minimal-resource hierarchy: eyes, then head, then base.

``docs/gaze_math.md`` A.2-A.7.

For each target the eyes alone act while they can hold the target in their desired pose
(``eye_pose``) within their working limits and the head-to-target angles stay inside the
triggers. Otherwise the head turns just enough that the limiting eye sits at its working limit
(closed form A.4: A cos D + B sin D = C); beyond the head's range the base rotates by the
excess (A.5). Tilt works the same way with no base compensation. In-situ tracking never
translates the base.

Two cases the closed forms leave open. A target so near that the eyes' vergence alone exceeds
twice the working limit has no head pan that puts both eyes inside it: the head faces the target
instead (both eyes at the half-vergence). And at a neck limit the eyes may still fall short (a
near, low target at the neck's tilt limit needs less eye tilt from some head pans than from
others): the head then turns toward facing the target until the eyes reach it, and the base does
not turn for that. ``approach`` mode turns base and head to face the target, then drives
straight and stops ``approach_distance`` short of it (A.7).

Hysteresis: a level, once engaged (the trigger fired), keeps following the target with the
limiting eye at its working limit and disengages only when that eye's angle to the target has
fallen ``level_hysteresis`` below the working limit, i.e. when the target clearly came back.
The trigger (gamma_max) lies above the working limit, so a level never toggles on sensor noise.

A working limit above its trigger is refused (``ValueError``): the head would then put the
limiting eye at an angle larger than the one that fired the trigger, i.e. turn away from the
target (the A.4 note), and the levels would chatter.

Reported level: ``base`` while the base turns (or drives), ``head`` while a head level is
engaged (even while the neck holds inside the hysteresis band), else ``eyes``. In ``approach``
the phases are ``turn`` (base to the bearing, neck pan to 0), ``drive`` (straight, neck tilt
and eyes fine-tuning) and ``arrived`` (the base holds; eyes and neck keep tracking; a new
approach starts when the mode is set again).

Angles in this module are paper angles (camera style, pan positive right, tilt positive down);
``HeadGeometry`` converts to URDF joints. Pure Python/numpy, no rclpy.
"""

import math

from .eye_pose import EYE_POLICIES, eye_pose
from .geometry import HeadGeometry
from .strategy import (approach_parameters, ApproachPhases, GazeCommand, GazeStrategy,
                       ParameterSpec, register_strategy)

__all__ = [
    'ramp_position',
    'solve_a_cos_b_sin',
    'head_pan_for_eye_limit',
    'head_tilt_for_eye_limit',
    'pan_limit_residual',
    'tilt_limit_residual',
    'HierarchyParams',
    'HierarchyStrategy',
]

_DEG = math.pi / 180.0
# Longest cycle (s) integrated at once: a stalled cycle must not make the base reference leap.
_MAX_DT = 0.2
# Resolution (rad) of the search for a head pan at which the eyes reach a target, and how far
# (rad) the head goes past the first such pan.
_PAN_SEARCH_TOL = 0.25 * _DEG
_PAN_SEARCH_MARGIN = 2.0 * _DEG


def _wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


def ramp_position(x0, v0, target, max_velocity, max_acceleration, dt):
    """Position (rad) of a stepper joint ``dt`` s ahead on its way from (x0, v0) to ``target``.

    The joint follows the time-optimal trapezoidal profile of ``docs/robot.md``: accelerate at
    ``max_acceleration`` up to ``max_velocity``, coast, brake to stop on the target (and come
    back if it is too fast to stop in time).
    """
    x, v = float(x0), max(-max_velocity, min(max_velocity, float(v0)))
    a_max = float(max_acceleration)
    remaining = float(dt)
    for _ in range(4):
        if remaining <= 0.0:
            break
        e = target - x
        if abs(e) < 1e-12 and abs(v) < 1e-12:
            return target
        s = 1.0 if (e > 0.0 or (e == 0.0 and v < 0.0)) else -1.0
        e, w = s * e, s * v
        overshoot = w > 0.0 and w * w / (2.0 * a_max) > e
        if overshoot:
            segs = [(w / a_max, -a_max)]  # too fast: brake past the target, replan after
        else:
            vp = math.sqrt(max(0.0, (2.0 * a_max * e + w * w) / 2.0))
            coast = 0.0
            if vp > max_velocity:
                vp = max_velocity
                coast = (e - (2.0 * vp * vp - w * w) / (2.0 * a_max)) / vp
            segs = [((vp - w) / a_max, a_max), (max(coast, 0.0), 0.0), (vp / a_max, -a_max)]
        for duration, acc in segs:
            step = min(duration, remaining)
            if step <= 0.0:
                continue
            x += s * (w * step + 0.5 * acc * step * step)
            w += acc * step
            v = s * w
            remaining -= step
            if remaining <= 0.0:
                break
        else:
            if not overshoot:
                return target  # the whole move fits in dt: at rest on the target
    return x


def solve_a_cos_b_sin(A, B, C):
    """Roots D (rad) of A cos D + B sin D = C as ``[(D, residual), ...]``.

    D = atan2(B, A) +/- acos(C / sqrt(A^2 + B^2)). When |C| exceeds sqrt(A^2 + B^2) no exact
    root exists and the single angle of smallest residual is returned.
    """
    R = math.hypot(A, B)
    if R == 0.0:
        return []
    base = math.atan2(B, A)
    ratio = C / R
    if abs(ratio) >= 1.0:
        roots = [base if ratio > 0.0 else base + math.pi]
    else:
        delta = math.acos(ratio)
        roots = [base + delta, base - delta]
    return [(_wrap(d), abs(A * math.cos(d) + B * math.sin(d) - C)) for d in roots]


def _in_front_after_pan(p_robot, head_pan):
    """True if a robot-frame target lies ahead of the head turned to ``head_pan`` (rad).

    Ahead in the horizontal plane: +Z of the neck-pan frame, before any tilt. A head pan from
    A.4 whose head sees the target only through a steep tilt, with the target behind its
    vertical plane, is the mirror root of the closed form (the head turned the wrong way
    round), not a turn toward the target.
    """
    return math.sin(head_pan) * p_robot[0] + math.cos(head_pan) * p_robot[2] > 0.0


def pan_limit_residual(p_robot, head_pan, head_tilt, module, tan_limit):
    """x_e - tan_limit * z_e (m) of the target seen from an eye module, head at paper angles."""
    h = HeadGeometry.head_from_robot(p_robot, head_pan, head_tilt)
    return (h[0] - module[0]) - tan_limit * (h[2] - module[2])


def tilt_limit_residual(p_robot, head_pan, head_tilt, module, tan_limit):
    """y_e - tan_limit * z_e (m) of the target seen from an eye module, head at paper angles."""
    h = HeadGeometry.head_from_robot(p_robot, head_pan, head_tilt)
    return (h[1] - module[1]) - tan_limit * (h[2] - module[2])


def head_pan_for_eye_limit(p_robot, head_tilt, module, tan_limit):
    """Absolute head pans (paper, rad) putting the target at x_e / z_e = tan_limit for a module.

    ``p_robot`` is the target in the robot frame R (camera style, m), ``module`` the limiting
    eye module's centre in the head frame (m) and ``head_tilt`` the head tilt that will hold.
    With Q = R_p(a)^T p and the head frame R_t(b)^T Q, the condition reads
    A cos a + B sin a = C with A = x - t cos(b) z, B = -(z + t cos(b) x),
    C = m_x + t sin(b) y - t m_z: A.4 (there with b = 0, m_z = 0, m_x = -/+ d_x).
    Returns ``[(pan, residual), ...]`` for both roots.
    """
    x, y, z = p_robot
    t = tan_limit
    cb, sb = math.cos(head_tilt), math.sin(head_tilt)
    return solve_a_cos_b_sin(x - t * cb * z, -(z + t * cb * x),
                             module[0] + t * sb * y - t * module[2])


def head_tilt_for_eye_limit(p_pan, module, tan_limit):
    """Absolute head tilts (paper, rad) putting the target at y_e / z_e = tan_limit for a module.

    ``p_pan`` is the target in the neck-pan frame (the robot frame turned by the head pan,
    camera style, m). A.5: A = y - t z, B = -(z + t y), C = m_y - t m_z (m_y = y_E).
    Returns ``[(tilt, residual), ...]`` for both roots.
    """
    _, y, z = p_pan
    t = tan_limit
    return solve_a_cos_b_sin(y - t * z, -(z + t * y), module[1] - t * module[2])


class HierarchyParams:
    """Validated parameters of the hierarchy (angles rad, distances m); see ``PARAMETERS``."""

    def __init__(self, params, geom):
        g = {spec.name: spec.default for spec in HierarchyStrategy.PARAMETERS}
        g.update({k: v for k, v in params.items() if k in g})
        p = 'hierarchy.'
        self.gamma_p_max = float(g[p + 'gamma_p_max'])
        self.gamma_t_max = float(g[p + 'gamma_t_max'])
        self.eye_pan_limit = float(g[p + 'eye_pan_working_limit'])
        self.eye_tilt_limit = float(g[p + 'eye_tilt_working_limit'])
        self.hysteresis = float(g[p + 'level_hysteresis'])
        self.head_pan_max = float(g[p + 'head_pan_max'])
        self.head_tilt_max = float(g[p + 'head_tilt_max'])
        self.base_turn_gate = float(g[p + 'base_turn_gate'])
        self.base_deadband = float(g[p + 'base_deadband'])
        self.base_release = float(g[p + 'base_release'])
        self.base_gain = float(g[p + 'base_gain'])
        self.base_max_rate = float(g[p + 'base_max_rate'])
        self.base_acceleration = float(g[p + 'base_acceleration'])
        self.base_goal_horizon = float(g[p + 'base_goal_horizon'])
        self.base_max_lead = float(g[p + 'base_max_lead'])
        self.face_tolerance = float(g[p + 'face_tolerance'])
        self.approach_max_yaw = float(g[p + 'approach_max_yaw'])
        self.stop_tolerance = float(g[p + 'approach_stop_tolerance'])
        self.approach_max_forward = float(g[p + 'approach_max_forward'])
        self.eye_head_lead = float(g[p + 'eye_head_lead'])
        self.eye_policy = str(params.get('eye_policy', 'symmetric'))
        self.approach_distance = float(params.get('approach_distance', 0.6))
        if self.eye_policy not in EYE_POLICIES:
            raise ValueError(f"parameter 'eye_policy': {self.eye_policy!r} not one of "
                             f'{list(EYE_POLICIES)}')
        if self.eye_pan_limit > self.gamma_p_max:
            raise ValueError(
                f"parameter '{p}eye_pan_working_limit' ({self.eye_pan_limit:.4f} rad) exceeds "
                f"'{p}gamma_p_max' ({self.gamma_p_max:.4f} rad): the head would turn the "
                'limiting eye past the angle that triggered it, away from the target')
        if self.eye_tilt_limit > self.gamma_t_max:
            raise ValueError(
                f"parameter '{p}eye_tilt_working_limit' ({self.eye_tilt_limit:.4f} rad) "
                f"exceeds '{p}gamma_t_max' ({self.gamma_t_max:.4f} rad): the head would turn "
                'the limiting eye past the angle that triggered it, away from the target')
        if self.hysteresis >= self.eye_pan_limit or self.hysteresis >= self.eye_tilt_limit:
            raise ValueError(f"parameter '{p}level_hysteresis' ({self.hysteresis:.4f} rad) "
                             'must be smaller than both eye working limits')
        lo, hi = geom.eye_pan_range
        if self.eye_pan_limit > min(-lo, hi):
            raise ValueError(f"parameter '{p}eye_pan_working_limit' "
                             f'({self.eye_pan_limit:.4f} rad) exceeds the eye pan range '
                             f'[{lo:.4f}, {hi:.4f}] rad')
        lo, hi = geom.eye_tilt_range
        if self.eye_tilt_limit > min(-lo, hi):
            raise ValueError(f"parameter '{p}eye_tilt_working_limit' "
                             f'({self.eye_tilt_limit:.4f} rad) exceeds the eye tilt range '
                             f'[{lo:.4f}, {hi:.4f}] rad')
        lo, hi = geom.head_pan_range
        if self.head_pan_max > min(-lo, hi):
            raise ValueError(f"parameter '{p}head_pan_max' ({self.head_pan_max:.4f} rad) "
                             f'exceeds the neck pan range [{lo:.4f}, {hi:.4f}] rad')
        lo, hi = geom.head_tilt_range
        if self.head_tilt_max > min(-lo, hi):
            raise ValueError(f"parameter '{p}head_tilt_max' ({self.head_tilt_max:.4f} rad) "
                             f'exceeds the neck tilt range [{lo:.4f}, {hi:.4f}] rad')


def _spec(name, default, description, unit, lo, hi):
    return ParameterSpec('hierarchy.' + name, default, description, unit, lo, hi)


class HierarchyStrategy(GazeStrategy):
    """Strategy ``hierarchy``: paper 002's eye -> head -> base desired pose (A.2-A.7)."""

    PARAMETERS = (
        _spec('gamma_p_max', 30.0 * _DEG, 'head-to-target pan angle (from the neck centre) '
              'beyond which the head turns (paper 002: 30 deg); must be >= the eye pan working '
              'limit', 'rad', 0.0, 1.5),
        _spec('gamma_t_max', 20.0 * _DEG, 'head-to-target tilt angle beyond which the head '
              'tilts; must be >= the eye tilt working limit', 'rad', 0.0, 1.5),
        _spec('eye_pan_working_limit', 25.0 * _DEG, 'eye pan at which the head takes over: the '
              'head turns so the limiting eye sits here (<= gamma_p_max, <= eye pan range)',
              'rad', 0.01, 1.5),
        _spec('eye_tilt_working_limit', 15.0 * _DEG, 'eye tilt at which the head takes over '
              '(<= gamma_t_max, <= eye tilt range)', 'rad', 0.01, 1.5),
        _spec('level_hysteresis', 3.0 * _DEG, 'an engaged level disengages only when the '
              'limiting eye is this far inside its working limit (too small: chattering)',
              'rad', 0.0, 0.5),
        _spec('head_pan_max', 30.0 * _DEG, 'neck pan used by the hierarchy (A.5 '
              'theta_hp_max), <= the joint range; the excess turns the base', 'rad', 0.0, 1.5),
        _spec('head_tilt_max', 30.0 * _DEG, 'neck tilt used by the hierarchy, <= the joint '
              'range (no base compensation)', 'rad', 0.0, 1.5),
        _spec('base_turn_gate', 0.5 * _DEG, 'in track mode the base turns only while the '
              'measured neck pan is within this of its limit', 'rad', 0.0, 0.2),
        _spec('base_deadband', 0.5 * _DEG, 'excess head pan below which the base does not '
              'start turning (it keeps turning down to zero once started)', 'rad', 0.0, 0.2),
        _spec('base_release', 2.0 * _DEG, 'a turning base stops only once the head would '
              'need this much less than its pan limit (below it the base eases off smoothly)',
              'rad', 0.0, 0.2),
        _spec('base_gain', 1.5, 'track: base yaw rate per radian of excess head pan, on top '
              "of the target's own angular rate", '1/s', 0.0, 50.0),
        _spec('base_max_rate', 1.5, 'track: largest base yaw rate asked for (<= the '
              "base_driver's max_yaw_rate)", 'rad/s', 0.01, 10.0),
        _spec('base_acceleration', 2.5, "track: the base_driver's yaw_acceleration, to "
              'turn a yaw rate into a goal distance (too high: the base slows between goals)',
              'rad/s^2', 0.01, 100.0),
        _spec('base_goal_horizon', 0.02, 'track: a base goal covers this long at the asked '
              'rate before braking (about half a cycle: longer makes the time-optimal '
              'profile speed up, shorter makes it sag between goals)', 's', 0.0, 2.0),
        _spec('base_max_lead', 0.2, 'track: largest heading the turning base is asked to be '
              'ahead of where it is (the reference waits for a base that cannot follow)',
              'rad', 0.001, 1.5),
        *approach_parameters('hierarchy.'),
        _spec('eye_head_lead', 0.05, 'the eyes are solved for the neck pose this far ahead '
              'on its stepper profile toward its command (0: the measured pose)', 's',
              0.0, 0.5),
    )

    def __init__(self, model, params):
        super().__init__(model, params)
        self.geom = HeadGeometry(model)
        self.cfg = HierarchyParams(params, self.geom)
        self._head = (0.0, 0.0)
        self._pan_active = False
        self._tilt_active = False
        self._base_active = False
        self._base_side = 1.0
        self._base_diag = {}
        # Base heading (rad) in a frame that does not turn with the base (odometry's, else the
        # measured yaw rate integrated), and the heading the turning base is asked to follow in
        # it (None while the base level is not engaged).
        self._heading = 0.0
        self._turn_ref = None
        self._phases = ApproachPhases(self.cfg.face_tolerance, self.cfg.stop_tolerance,
                                      self.cfg.approach_max_yaw, self.cfg.approach_max_forward)
        self._mode = None
        self._eye_ref = (0.0, 0.0)
        self._neck_speed = (float(model.max_velocity[0]), float(model.max_velocity[1]))
        joints = model.description.joints
        self._neck_accel = (float(joints['neck_pan'].max_acceleration),
                            float(joints['neck_tilt'].max_acceleration))
        self._head_velocity = None

    def reset(self, q_measured):
        """Hold the measured head (6,) (rad) as the current command; levels disengaged."""
        hp, ht, lp, lt, rp, rt = self.geom.paper_from_joints(q_measured)
        self._head = (hp, ht)
        self._pan_active = self._tilt_active = self._base_active = False
        self._turn_ref = None
        self._phases.reset()
        self._mode = None
        self._eye_ref = (0.5 * (lp + rp), 0.5 * (lt + rt))

    # -- pieces ------------------------------------------------------------------------------

    def _eyes(self, p_head, head_pan, head_tilt):
        """Eye pose of the policy for a head-frame target, head at paper angles (rad)."""
        if self.cfg.eye_policy == 'symmetric':
            return eye_pose('symmetric', self.geom, p_head, pan_ref=self._eye_ref[0],
                            tilt_ref=self._eye_ref[1])
        return eye_pose('verge', self.geom, p_head, head_pan=head_pan, head_tilt=head_tilt)

    def _reachable_pan(self, p_robot, hp_cmd, ht_cmd, ok_at_cmd=None):
        """A head pan (paper, rad) within the range at which the eyes reach the target.

        For a head tilt ``ht_cmd``. Facing the target gives the eyes the most room (they share
        the vergence evenly, neither looks across the head), and the pans at which they reach
        it form one interval around the face pan. Returns None when the eyes reach the target
        at ``hp_cmd`` already (``ok_at_cmd``: whether they do, if known) or not even at the
        face pan; else the previous head pan if they reach it there (no motion), else the
        first reaching pan from ``hp_cmd`` toward the face pan (bisection to
        ``_PAN_SEARCH_TOL``) moved ``_PAN_SEARCH_MARGIN`` further, never past the face pan.
        """
        lim = self.cfg.head_pan_max

        def reaches(a):
            p_head = self.geom.head_from_robot(p_robot, a, ht_cmd)
            return self._eyes(p_head, a, ht_cmd).ok

        if ok_at_cmd if ok_at_cmd is not None else reaches(hp_cmd):
            return None
        face = self._face_pan(p_robot, ht_cmd)
        if face is None:
            return None
        face = max(-lim, min(lim, face))
        previous = self._head[0]
        if previous != hp_cmd and abs(previous) <= lim and reaches(previous):
            return previous
        if face == hp_cmd or not reaches(face):
            return None
        lo, hi = hp_cmd, face  # the eyes fall short at lo and reach at hi
        while abs(hi - lo) > _PAN_SEARCH_TOL:
            mid = 0.5 * (lo + hi)
            if reaches(mid):
                hi = mid
            else:
                lo = mid
        # Some way inside the interval (toward the face pan, where the eyes reach too): at
        # its edge the next cycle's small changes would start the search again.
        step = min(_PAN_SEARCH_MARGIN, abs(face - hi))
        return hi + math.copysign(step, face - hi)

    def _limiting_module(self, side):
        """The eye module farther from the target's side (side +1: right, -1: left)."""
        ml, mr = self.geom.module['left'], self.geom.module['right']
        if side > 0:
            return ml if ml[0] <= mr[0] else mr
        return ml if ml[0] > mr[0] else mr

    def _pan_toward(self, p_robot, head_pan, head_tilt, side, toward_only=True):
        """A.4 head pan (paper, rad) toward ``side``, or None if no root turns that way.

        With ``toward_only`` False the root may also turn away (the signed excess the base
        follows once it turns). A target so near that the two eye modules see it more than
        twice the working limit apart (their half-vergence exceeds it) has no head pan that
        puts both eyes inside the working limit: turning the limiting eye to the limit would
        push the other one past the opposite limit, and the side would flip back and forth.
        The head then faces the target (its pan angle from the middle of the modules is 0,
        both eyes at the half-vergence), whichever way that turns.
        """
        face = self._face_pan(p_robot, head_tilt)
        if face is not None and self._half_vergence(p_robot, face, head_tilt) >= \
                self.cfg.eye_pan_limit:
            return face
        module = self._limiting_module(side)
        tan_limit = side * math.tan(self.cfg.eye_pan_limit)
        best = None
        for a, res in head_pan_for_eye_limit(p_robot, head_tilt, module, tan_limit):
            if toward_only and (a - head_pan) * side <= 0.0:
                continue
            h = HeadGeometry.head_from_robot(p_robot, a, head_tilt)
            if h[2] - module[2] <= 0.0 or not _in_front_after_pan(p_robot, a):
                continue  # the eye, or the head, would look away from the target
            key = (res, abs(a - head_pan))
            if best is None or key < best[0]:
                best = (key, a)
        return None if best is None else best[1]

    def _module_middle(self):
        ml, mr = self.geom.module['left'], self.geom.module['right']
        return tuple(0.5 * (ml[i] + mr[i]) for i in range(3))

    def _face_pan(self, p_robot, head_tilt):
        """Head pan (paper, rad) that puts the target straight ahead of the modules' middle.

        The A.4 closed form with a zero limit for the middle point; None when the target lies
        behind it at every pan.
        """
        mid = self._module_middle()
        best = None
        for a, res in head_pan_for_eye_limit(p_robot, head_tilt, mid, 0.0):
            h = HeadGeometry.head_from_robot(p_robot, a, head_tilt)
            if res > 1e-9 or h[2] - mid[2] <= 0.0 or not _in_front_after_pan(p_robot, a):
                continue
            if best is None or abs(a) < abs(best):
                best = a
        return best

    def _half_vergence(self, p_robot, head_pan, head_tilt):
        """Half the difference (rad) of the pan angles at which the two modules see the target."""
        h = HeadGeometry.head_from_robot(p_robot, head_pan, head_tilt)
        angles = [math.atan2(h[0] - m[0], h[2] - m[2])
                  for m in (self.geom.module['left'], self.geom.module['right'])]
        return 0.5 * abs(angles[0] - angles[1])

    def _tilt_toward(self, p_robot, head_pan, head_tilt, side):
        """A.5 head tilt (paper, rad) toward ``side`` (+1 down, -1 up), or None."""
        ml, mr = self.geom.module['left'], self.geom.module['right']
        module = tuple(0.5 * (ml[i] + mr[i]) for i in range(3))
        tan_limit = side * math.tan(self.cfg.eye_tilt_limit)
        cp, sp = math.cos(head_pan), math.sin(head_pan)
        x, y, z = p_robot
        p_pan = (cp * x - sp * z, y, sp * x + cp * z)
        best = None
        for b, res in head_tilt_for_eye_limit(p_pan, module, tan_limit):
            if (b - head_tilt) * side <= 0.0:
                continue
            h = HeadGeometry.head_from_robot(p_robot, head_pan, b)
            if h[2] - module[2] <= 0.0:
                continue
            key = (res, abs(b - head_tilt))
            if best is None or key < best[0]:
                best = (key, b)
        return None if best is None else best[1]

    def _eye_angles_from_modules(self, p_head):
        """Pan and tilt (rad) of the target seen from each module centre: the A.4/A.5 angles."""
        out = []
        for side in ('left', 'right'):
            m = self.geom.module[side]
            dx, dy, dz = p_head[0] - m[0], p_head[1] - m[1], p_head[2] - m[2]
            out.append((math.atan2(dx, dz), math.atan2(dy, dz)))
        return out

    def _update_pan(self, p_robot, hp, ht, p_head, gamma_p, eye):
        cfg = self.cfg
        need = (abs(gamma_p) > cfg.gamma_p_max or eye.max_abs_pan > cfg.eye_pan_limit
                or (not eye.ok and 'pan' in eye.reason))
        if not self._pan_active and need:
            self._pan_active = True
        if not self._pan_active:
            return hp
        side = 1.0 if p_head[0] > 0.0 else -1.0
        a = self._pan_toward(p_robot, hp, ht, side)
        if a is not None:
            return a
        angles = self._eye_angles_from_modules(p_head)
        limiting = max(abs(angles[0][0]), abs(angles[1][0]))
        if limiting < cfg.eye_pan_limit - cfg.hysteresis and not need:
            self._pan_active = False
        return hp

    def _update_tilt(self, p_robot, hp, ht, p_head, gamma_t, eye):
        cfg = self.cfg
        need = (abs(gamma_t) > cfg.gamma_t_max or eye.max_abs_tilt > cfg.eye_tilt_limit
                or (not eye.ok and 'tilt' in eye.reason))
        if not self._tilt_active and need:
            self._tilt_active = True
        if not self._tilt_active:
            return ht
        ml, mr = self.geom.module['left'], self.geom.module['right']
        side = 1.0 if p_head[1] > 0.5 * (ml[1] + mr[1]) else -1.0
        b = self._tilt_toward(p_robot, hp, ht, side)
        if b is not None:
            return b
        angles = self._eye_angles_from_modules(p_head)
        limiting = max(abs(angles[0][1]), abs(angles[1][1]))
        if limiting < cfg.eye_tilt_limit - cfg.hysteresis and not need:
            self._tilt_active = False
        return ht

    def _eye_head(self, hp_meas, ht_meas, hp_cmd, ht_cmd):
        """The head pose the eyes are solved for: the neck ``eye_head_lead`` s ahead.

        The neck is slower than the eyes: while it moves, eyes solved for its final pose would
        overshoot and eyes solved for its measured pose would lag. Its stepper profile from the
        measured position and velocity toward the command tells where it will be.
        """
        lead = self.cfg.eye_head_lead
        if lead <= 0.0:
            return hp_meas, ht_meas
        (vmp, vmt), (amp, amt) = self._neck_speed, self._neck_accel
        vel = self._head_velocity
        # Paper pan is the negative of the URDF pan: so is its velocity.
        vp, vt = (0.0, 0.0) if vel is None else (-float(vel[0]), float(vel[1]))
        return (ramp_position(hp_meas, vp, hp_cmd, vmp, amp, lead),
                ramp_position(ht_meas, vt, ht_cmd, vmt, amt, lead))

    def _base_turn(self, excess, side, target_base, base_state, dt):
        """Base rotation goal (REP-103 yaw, rad) that turns the base at a steady rate.

        The rate asked for is the target's angular rate about the robot (feed-forward) plus
        ``base_gain`` times the excess, never backward. A goal is relative to the base at its
        instant, so a goal of the same size resent every cycle names headings that advance at
        whatever rate the base already turns: it would hold that rate, not set it. Instead the
        goals name a heading reference that advances at the asked rate, in a frame that does
        not turn with the base; base_driver follows such a stream as a moving heading, at the
        stream's rate. The reference starts where a time-optimal profile would cruise at the
        rate (the distance covered over ``base_goal_horizon`` plus the braking distance) and
        stays within ``base_max_lead`` of the base. A base that ran ahead finds the reference
        behind it, and slows down until the reference catches up. The reference itself never
        moves backward; where it stops (the target stopped), base_driver lands the base on it,
        which may turn it back by what it ran ahead (under a degree at the orbit's end).
        """
        cfg = self.cfg
        rate_ff = 0.0
        v = base_state.target_velocity
        x, y = float(target_base[0]), float(target_base[1])
        r2 = x * x + y * y
        if v is not None and r2 > 1e-6:
            rate_ff = (x * v[1] - y * v[0]) / r2
        # Paper pan is positive to the right; base yaw (REP-103) to the left.
        direction = -side
        rate = rate_ff + cfg.base_gain * (-excess)
        rate = direction * min(max(direction * rate, 0.0), cfg.base_max_rate)
        # The base at the instant solved for, ``lead`` after the newest joint state.
        frame = self._heading + base_state.yaw_rate * base_state.lead
        if self._turn_ref is None:
            self._turn_ref = frame + rate * cfg.base_goal_horizon + \
                rate * abs(rate) / (2.0 * cfg.base_acceleration)
        else:
            self._turn_ref += rate * dt
        ahead = min(max(direction * (self._turn_ref - frame), -cfg.base_max_lead),
                    cfg.base_max_lead)
        self._turn_ref = frame + direction * ahead
        goal = direction * ahead
        self._base_diag = {'base_excess': excess, 'base_rate_ff': rate_ff, 'base_rate': rate,
                           'base_ref_ahead': goal}
        return goal if goal != 0.0 else direction * 1e-9

    # -- solve -------------------------------------------------------------------------------

    def solve(self, target_base, q_measured, base_state, dt, t):
        """Desired pose for a base_link target (3,) (m); see ``GazeStrategy.solve``."""
        geom, cfg = self.geom, self.cfg
        hp_meas, ht_meas, *_ = geom.paper_from_joints(q_measured)
        p_robot = geom.robot_from_base(target_base)
        mode = base_state.mode
        dt = min(max(float(dt), 0.0), _MAX_DT)
        if base_state.heading is not None:
            self._heading = float(base_state.heading)
        else:
            # No odometry heading: integrate the measured rate (a noisy sample is kept).
            self._heading += base_state.yaw_rate * dt
        self._head_velocity = base_state.head_velocity
        if mode != self._mode:
            self._phases.reset()
            self._base_active = False
            self._turn_ref = None
            self._mode = mode
        if mode == 'approach' and self._phases.phase != 'arrived':
            return self._approach(p_robot, hp_meas, ht_meas, base_state)

        hp, ht = self._head
        p_head = geom.head_from_robot(p_robot, hp, ht)
        gamma_p = math.atan2(p_head[0], p_head[2])
        gamma_t = math.atan2(p_head[1], p_head[2])
        eye = self._eyes(p_head, hp, ht)
        hp_new = self._update_pan(p_robot, hp, ht, p_head, gamma_p, eye)
        ht_new = self._update_tilt(p_robot, hp_new, ht, p_head, gamma_t, eye)
        pan_lim, tilt_lim = cfg.head_pan_max, cfg.head_tilt_max
        ht_cmd = max(-tilt_lim, min(tilt_lim, ht_new))
        if self._pan_active and ht_cmd != ht:
            # The head pan's closed form depends on the tilt: redo it with the tilt the head
            # will hold (clamped: a pan solved for a tilt beyond the neck's range is wrong). No
            # turn toward the target at that tilt: the eyes manage from the present pan.
            side = 1.0 if p_head[0] > 0.0 else -1.0
            a = self._pan_toward(p_robot, hp, ht_cmd, side)
            hp_new = a if a is not None else hp

        hp_cmd = max(-pan_lim, min(pan_lim, hp_new))
        excess = hp_new - hp_cmd
        if not self._base_active and (not eye.ok or abs(hp_cmd) >= pan_lim
                                      or abs(ht_cmd) >= tilt_lim):
            # At a neck limit the closed forms have no more to give; the eyes may still fall
            # short there although another head pan lets them reach (a near, low target).
            reach = self._reachable_pan(p_robot, hp_cmd, ht_cmd,
                                        eye.ok if (hp_cmd, ht_cmd) == (hp, ht) else None)
            if reach is not None:
                hp_cmd, excess = reach, 0.0
        base_yaw = 0.0
        if mode != 'track':
            self._base_active = False
        elif self._base_active:
            # Engaged: follow the excess (slightly negative too, so the base slows down
            # smoothly instead of braking on every noisy sample) until the target has clearly
            # come back inside the head's range.
            side = self._base_side
            a = self._pan_toward(p_robot, hp, ht_cmd, side, toward_only=False)
            raw_excess = (hp_new if a is None else a) - side * pan_lim
            if raw_excess * side < -cfg.base_release:
                self._base_active = False
            else:
                hp_cmd = side * pan_lim
                base_yaw = self._base_turn(raw_excess, side, target_base, base_state, dt)
        elif excess != 0.0 and abs(excess) > cfg.base_deadband:
            at_limit = abs(hp_meas - math.copysign(pan_lim, excess)) <= cfg.base_turn_gate
            if at_limit:
                self._base_active = True
                self._base_side = math.copysign(1.0, excess)
                base_yaw = self._base_turn(excess, self._base_side, target_base, base_state,
                                           dt)
        if base_yaw == 0.0:
            self._turn_ref = None
        self._head = (hp_cmd, ht_cmd)
        return self._command(p_robot, hp_meas, ht_meas, hp_cmd, ht_cmd, base_yaw, 0.0,
                             eye_check=eye, gammas=(gamma_p, gamma_t))

    def _command(self, p_robot, hp_meas, ht_meas, hp_cmd, ht_cmd, base_yaw, base_forward,
                 eye_check=None, gammas=(math.nan, math.nan), phase=''):
        geom = self.geom
        hp_eye, ht_eye = self._eye_head(hp_meas, ht_meas, hp_cmd, ht_cmd)
        eye = self._eyes(geom.head_from_robot(p_robot, hp_eye, ht_eye), hp_eye, ht_eye)
        self._eye_ref = (0.5 * (eye.l_pan + eye.r_pan), 0.5 * (eye.l_tilt + eye.r_tilt))
        q = geom.joints_from_paper(hp_cmd, ht_cmd, eye.l_pan, eye.l_tilt, eye.r_pan,
                                   eye.r_tilt)
        if base_yaw != 0.0 or base_forward != 0.0:
            level = 'base'
        elif self._pan_active or self._tilt_active:
            level = 'head'
        else:
            level = 'eyes'
        diag = {
            'gamma_p': gammas[0], 'gamma_t': gammas[1],
            'eye_pose_ok': float(eye.ok), 'eye_residual_u': eye.residual_u,
            'eye_residual_v': eye.residual_v, 'eye_passes': float(eye.passes),
            'eye_reason': eye.reason, 'head_pan_engaged': float(self._pan_active),
            'head_tilt_engaged': float(self._tilt_active),
        }
        if base_yaw != 0.0:
            diag.update(self._base_diag)
        if eye_check is not None:
            diag['eyes_suffice'] = float(eye_check.ok and not (
                self._pan_active or self._tilt_active))
        if phase:
            diag['approach_phase'] = phase
        return GazeCommand(q, base_yaw, base_forward, level, diag)

    def _approach(self, p_robot, hp_meas, ht_meas, base_state):
        """A.7: face the target with base and head (head pan 0), then drive straight."""
        cfg, geom = self.cfg, self.geom
        x, _, z = p_robot
        # Bearing of the target from the base (REP-103 yaw, left positive).
        bearing = -math.atan2(x, z)
        forward = z  # the robot frame's Z is base_link's x through the neck axis
        hp, ht = self._head
        p_head = geom.head_from_robot(p_robot, 0.0, ht)
        gamma_t = math.atan2(p_head[1], p_head[2])
        eye = self._eyes(p_head, 0.0, ht)
        ht_new = self._update_tilt(p_robot, 0.0, ht, p_head, gamma_t, eye)
        ht_cmd = max(-cfg.head_tilt_max, min(cfg.head_tilt_max, ht_new))
        self._pan_active = False
        self._head = (0.0, ht_cmd)
        facing = abs(bearing) <= cfg.face_tolerance and abs(hp_meas) <= cfg.face_tolerance
        phase, yaw, fwd = self._phases.update(bearing, forward - cfg.approach_distance,
                                              base_state.yaw_rate, facing)
        return self._command(p_robot, hp_meas, ht_meas, 0.0, ht_cmd, yaw, fwd,
                             gammas=(math.atan2(p_head[0], p_head[2]), gamma_t),
                             phase=phase)


register_strategy('hierarchy', HierarchyStrategy)
