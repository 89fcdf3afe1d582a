"""Gaze strategy ``virtual_mechanism``: paper 001's weighted redundancy resolution.

Each eye gets a virtual prismatic joint of length ``l`` along its optical axis; its tip is
``x_vm = p_cam(q) + l z_cam(q)`` (``docs/gaze_math.md`` section B). The task puts both tips on the
3D target (6 rows). The joints form paper 001's branching tree, in this module's *VM order*::

    [base_yaw (optional) | neck_pan, neck_tilt |
     left_eye_pan, left_eye_tilt, l_left | right_eye_pan, right_eye_tilt, l_right]

Control law (rad/s and m/s)::

    q_dot = J# (r_dot + K_p e) + N q_dot_n,   J# = W^-1 J^T (J W^-1 J^T)^-1,   N = I - J# J

with ``W`` diagonal (large for costly joints, so they move less: the weighted joint velocity
``q_dot^T W q_dot`` is minimised) and ``e = r - x_vm`` for both tips.

Design decisions:

* Frame: everything is expressed in base_link at the instant the commands act (the controller
  predicts the target and the base there), so the base yaw joint is 0 and its Jacobian column
  is ``z x x_vm`` (the neck axis is base_link's z axis).
* Integration: the eyes, the neck and the virtual lengths integrate into an internal command
  ``q_c`` (the stepper position targets). The kinematics use ``q_c`` for the eyes, which reach
  their commands within a cycle, but the neck where its measured position and velocity put it
  (its steppers lag their commands on a slow acceleration ramp). ``q_c`` is kept within
  ``resync_threshold`` of the measured joints so a blocked joint cannot wind it up.
* Two solves per cycle: the weighted solution commands the slow joints (base, neck); the eyes
  and the virtual lengths are then solved again with the slow joints fixed at their measured
  rates, so the eyes absorb the lag and the jerks of the base and the neck at once instead of
  through K_p (the fixation is the task, whatever the slow joints really do).
* Base: not under position control here. The commanded yaw rate integrates into a commanded
  heading that leads the measured one by at most ``max_base_lead``; the base goal
  (``base_driver/goal`` semantics) is that lead plus the stopping distance of the commanded
  rate at ``base_yaw_acceleration``, so the base driver's time-optimal profile cruises at the
  commanded rate instead of stopping at each small goal. Below ``base_min_rate`` the base holds
  (zero goal) and the eyes take its share: creeping a driver deadband at a time would jerk the
  images.
* Bounds: each joint's rate is bounded by its speed limit and by what keeps it inside its range
  over one cycle. A joint that would leave its bounds is fixed at the bound and the rest are
  solved again (saturation in the null space), so fixation survives a saturated joint whenever
  the free joints can still do the task.
* Singularities: damped least squares, ``J# = W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1``, with
  ``lambda^2 = (1 - (s / s_0)^2) lambda_max^2`` when the smallest singular value ``s`` of
  ``J W^-1/2`` falls below ``singular_threshold`` times its value at the nominal pose (home, a
  target 1.5 m ahead); ``lambda_max = max_damping`` times that nominal value. The null-space
  projector is always the exact (undamped, rank-truncated) one.
* Target velocity: the controller around the strategy estimates ``r_dot`` by a least-squares
  line over the last ``velocity_window`` s of target points, in odometry (the base's own turn
  removed; :class:`~gaze_controller.controller.TargetPredictor`), and passes it in
  ``BaseState.target_velocity``. For a target moving at constant velocity the fit is exact, so
  the feedforward leaves no steady lag.
* Timing: a command sent now must be the pose for the target it was given. With the
  feedforward integrated over the cycle, the internal state would run one cycle ahead, so the
  error term uses the target one cycle back along its velocity relative to the turning base:
  ``e = r - (r_dot - yaw_rate z x r) dt - x_vm``.
* Null-space tasks: ``posture`` (``q_dot_n = -K_n (q - q_0)`` on the neck and eyes; the
  base's posture is facing the target, ``q_dot_n = K_b * azimuth`` beyond a dead zone the
  head covers alone: a heavy base moved only through its weight would leave the eyes and the
  neck at their limits on a target that keeps going round, with no range left to absorb the
  base's lag), ``joint_limits`` (the same, but the head joints are pushed only inside a
  ``limit_margin`` zone at each end of their ranges) and ``none``. ``nod`` (paper 001 section
  3.3, eq. 13) makes the neck tilt track ``A sin(2 pi f t)`` with its velocity as feedforward;
  it is solved as a prescribed joint rate with priority below fixation (the null-space motion
  that gives the tilt exactly that rate), because the projector alone would shrink the nod:
  the heavier neck tilt is partly undone by itself. ``project_null_space = False`` adds the
  secondary rates unprojected and leaves the neck's motion a disturbance (paper 001's "no
  redundancy exploitation" case).
* Approach mode (A.7): the base goals are the hierarchy's (:class:`~.strategy.ApproachPhases`:
  turn to face the target, then drive straight, stop ``approach_distance`` short of it). The
  mechanism keeps the fixation with the base as a slow joint at its measured rate, the way it
  absorbs the base's lag in tracking. The base's translation is not a joint of the tree: the
  target's velocity relative to the base includes the base's measured forward speed, so the
  eyes and the neck follow the target the drive brings closer (the same holds for a base a
  user drives with ``cmd_vel`` while the mechanism tracks).
"""

from dataclasses import dataclass
import math

import numpy as np

from .strategy import (approach_parameters, ApproachPhases, GazeCommand, GazeStrategy,
                       ParameterSpec, register_strategy)

__all__ = [
    'NULL_SPACE_TASKS',
    'DEFAULT_WEIGHTS',
    'vm_joint_names',
    'weighted_pinv',
    'null_space_projector',
    'damping_factor',
    'resolve_rates',
    'posture_rates',
    'joint_limit_rates',
    'nod_rates',
    'VmStep',
    'VirtualMechanismController',
    'VirtualMechanismStrategy',
]

#: Secondary tasks the ``null_space`` parameter selects.
NULL_SPACE_TASKS = ('posture', 'joint_limits', 'nod', 'none')

#: Default diagonal of W in VM order with the base: base yaw >> neck > eyes, virtual lengths
#: almost free (paper 001: [2 0.5 0.5 0.1 | 0.1 | 0.05 1e-5 | 0.05 1e-5] for a 4-DOF neck, a
#: common eye tilt and two eye pans).
DEFAULT_WEIGHTS = (10.0, 0.5, 0.5, 0.05, 0.05, 1e-5, 0.05, 0.05, 1e-5)

# VM-order indices without the base; the base, when included, shifts them by one.
_HEAD_FROM_VM = (0, 1, 2, 3, 5, 6)   # neck_pan, neck_tilt, l pan, l tilt, r pan, r tilt
_LENGTHS_FROM_VM = (4, 7)


def vm_joint_names(include_base=True):
    """Names of the VM-order joints (``base_yaw`` first when included, ``*_length`` virtual)."""
    head = ['neck_pan', 'neck_tilt', 'left_eye_pan', 'left_eye_tilt', 'left_length',
            'right_eye_pan', 'right_eye_tilt', 'right_length']
    return tuple((['base_yaw'] if include_base else []) + head)


# -- linear algebra -------------------------------------------------------------------------


def _check_jacobian(J, weights):
    J = np.asarray(J, dtype=float)
    w = np.asarray(weights, dtype=float)
    if J.ndim != 2 or w.shape != (J.shape[1],):
        raise ValueError(f'J must be (m, n) and weights (n,), got {J.shape} and {w.shape}')
    if not np.all(w > 0.0):
        raise ValueError('weights must be positive')
    return J, w


def weighted_pinv(J, weights, damping=0.0):
    """Weighted (damped) generalised inverse ``W^-1 J^T (J W^-1 J^T + damping^2 I)^-1``.

    ``J`` is (m, n), ``weights`` the diagonal of W (n,), ``damping`` lambda in the units of the
    singular values of ``J W^-1/2``. Computed by an SVD, so it also serves a rank-deficient J
    (least squares). Returns ``(J_pinv (n, m), singular values of J W^-1/2 (m,))``, the latter
    padded with zeros when n < m.
    """
    J, w = _check_jacobian(J, weights)
    return _weighted_pinv(J, w, damping)


def _weighted_pinv(J, w, damping):
    root = 1.0 / np.sqrt(w)
    U, s, Vt = np.linalg.svd(J * root, full_matrices=False)
    if damping > 0.0:
        inv = s / (s * s + damping * damping)
    else:
        tol = max(J.shape) * np.finfo(float).eps * (s[0] if s.size else 0.0)
        inv = np.where(s > tol, 1.0 / np.where(s > tol, s, 1.0), 0.0)
    J_pinv = (root[:, None] * Vt.T * inv) @ U.T
    sigma = np.zeros(J.shape[0])
    sigma[:s.size] = s
    return J_pinv, sigma


def null_space_projector(J, weights):
    """Exact W-orthogonal null-space projector ``N = I - J# J`` (n, n) of the undamped J#."""
    J_pinv, _ = weighted_pinv(J, weights)
    return np.eye(J.shape[1]) - J_pinv @ J


def damping_factor(sigma_min, sigma_threshold, max_damping):
    """Damping lambda for the smallest singular value (0 above ``sigma_threshold``)."""
    if sigma_threshold <= 0.0 or sigma_min >= sigma_threshold:
        return 0.0
    ratio = sigma_min / sigma_threshold
    return float(max_damping * np.sqrt(1.0 - ratio * ratio))


def resolve_rates(J, weights, task_rate, null_rate, lower_rate, upper_rate, *,
                  project=True, sigma_threshold=0.0, max_damping=0.0, prescribed=None):
    """Joint rates ``J# task_rate + N null_rate`` inside per-joint rate bounds.

    A joint that leaves ``[lower_rate, upper_rate]`` is fixed at the bound it crossed, its
    contribution is moved to the task side and the free joints are solved again (at most n
    passes), so the task is kept exactly while the free joints can still do it. With
    ``project=False`` the null rate is added unprojected.

    ``prescribed`` ``{joint index: rate}`` is a secondary task with priority below the main
    one: the null-space motion ``N[:, P] s`` that gives those joints exactly those rates is
    added (a joint motion the projector would otherwise shrink; without ``project`` the rates
    are added as they are). Returns ``(q_dot (n,), damping, sigma_min, saturated (n,) bool)``;
    damping and sigma_min are those of the last pass.
    """
    J, w = _check_jacobian(J, weights)
    n = J.shape[1]
    task_rate = np.asarray(task_rate, dtype=float)
    null_rate = np.asarray(null_rate, dtype=float)
    lo = np.asarray(lower_rate, dtype=float)
    hi = np.asarray(upper_rate, dtype=float)
    # A joint whose bounds coincide is locked from the start.
    free = hi - lo > 1e-12
    q_dot = np.where(free, 0.0, np.clip(0.0, lo, hi))
    damping, sigma_min = 0.0, 0.0
    for _ in range(n):
        Jf = J[:, free]
        b = task_rate - J[:, ~free] @ q_dot[~free]
        exact, sigma = _weighted_pinv(Jf, w[free], 0.0)
        sigma_min = float(sigma[-1])
        damping = damping_factor(sigma_min, sigma_threshold, max_damping)
        J_pinv = _weighted_pinv(Jf, w[free], damping)[0] if damping > 0.0 else exact
        rates = J_pinv @ b
        if project:
            rates = rates + null_rate[free] - exact @ (Jf @ null_rate[free])
        else:
            rates = rates + null_rate[free]
        if prescribed:
            index = np.flatnonzero(free)
            cols = [int(np.flatnonzero(index == i)[0]) for i in prescribed if free[i]]
            wanted = np.array([prescribed[i] for i in prescribed if free[i]])
            if cols and project:
                N = np.eye(len(index)) - exact @ Jf
                block = N[np.ix_(cols, cols)]
                if np.linalg.cond(block) < 1e6:
                    rates = rates + N[:, cols] @ np.linalg.solve(block, wanted - rates[cols])
            elif cols:
                rates[cols] = rates[cols] + wanted
        q_dot[free] = rates
        excess = np.maximum(np.maximum(q_dot - hi, lo - q_dot), 0.0)
        excess[~free] = 0.0
        # Relative to the joint's rate span, so metres and radians compare.
        span = np.where(np.isfinite(hi - lo), np.maximum(hi - lo, 1e-9), 1.0)
        worst = int(np.argmax(excess / span))
        if excess[worst] <= 1e-12:
            break
        q_dot[worst] = np.clip(q_dot[worst], lo[worst], hi[worst])
        free[worst] = False
        if not free.any():
            break
    return np.clip(q_dot, lo, hi), damping, sigma_min, ~free


# -- null-space tasks ----------------------------------------------------------------------


def posture_rates(q, q0, gain):
    """Posture task ``-K_n (q - q_0)`` (rad/s) for joints ``q`` (rad), gain in 1/s."""
    return -float(gain) * (np.asarray(q, dtype=float) - np.asarray(q0, dtype=float))


def joint_limit_rates(q, lower, upper, margin, gain):
    """Push (rad/s) out of the end zones of the ranges: ``-K_n`` times the depth in the zone.

    ``margin`` is the zone's width as a fraction (0, 0.5] of each range; inside the middle the
    rate is 0, so the task does not pull joints to a posture.
    """
    q = np.asarray(q, dtype=float)
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    width = margin * (upper - lower)
    depth_hi = np.maximum(q - (upper - width), 0.0)
    depth_lo = np.maximum((lower + width) - q, 0.0)
    return float(gain) * (depth_lo - depth_hi)


def nod_rates(q_tilt, phase_time, amplitude, frequency, gain):
    """Neck-tilt nod rate (rad/s): track ``A sin(2 pi f t)`` with feedforward (paper 001, 13)."""
    omega = 2.0 * np.pi * frequency
    desired = amplitude * np.sin(omega * phase_time)
    return amplitude * omega * np.cos(omega * phase_time) + gain * (desired - q_tilt)


# -- controller ----------------------------------------------------------------------------


@dataclass
class VmStep:
    """One control cycle's result.

    ``head`` (6,) stepper targets (rad, HEAD_JOINTS order); ``base_yaw`` the base goal (rad)
    relative to base_link at the target's stamp; ``q_dot`` joint rates in VM order; ``tips``
    (2, 3) virtual-link tips and ``error`` (6,) task error ``r - x_vm`` (m) before the step;
    ``lengths`` (2,) virtual lengths (m); ``damping`` relative to the nominal singular value,
    ``sigma_ratio`` smallest singular value over the nominal one; ``saturated`` VM-order mask.
    """

    head: np.ndarray
    base_yaw: float
    q_dot: np.ndarray
    tips: np.ndarray
    error: np.ndarray
    lengths: np.ndarray
    damping: float
    sigma_ratio: float
    saturated: np.ndarray


class VirtualMechanismController:
    """The pure control loop of the ``virtual_mechanism`` strategy (see the module docstring).

    Parameters
    ----------
    model : HeadModel
        Kinematics used for control (may carry deliberate ``joint_offsets``).
    include_base : bool
        Whether the base yaw is a joint of the tree.
    weights : sequence of float
        Diagonal of W in VM order (9 with the base, 8 without; all > 0).
    gain : float
        K_p (1/s) of the task error.
    null_space : str
        One of :data:`NULL_SPACE_TASKS`.
    null_gain : float
        K_n (1/s) of the null-space task.
    posture : sequence of float
        q_0 (6,) for ``posture`` (rad, HEAD_JOINTS order).
    project_null_space : bool
        False adds the null-space rates without the projector.

    The other keyword arguments are the parameters of the same name (without the
    ``virtual_mechanism.`` prefix) in :attr:`VirtualMechanismStrategy.PARAMETERS`, with the
    same units and meaning; ``max_length_rate`` (m/s) bounds the virtual links' rate and
    ``max_dt`` (s) the cycle time integrated after a gap.
    """

    def __init__(self, model, *, include_base=True, weights=DEFAULT_WEIGHTS, gain=5.0,
                 null_space='posture', null_gain=1.0, posture=(0.0,) * 6, limit_margin=0.2,
                 nod_amplitude=0.1, nod_frequency=0.25, base_follow_gain=1.0,
                 base_follow_deadzone=0.2617993877991494,
                 project_null_space=True,
                 singular_threshold=0.05, max_damping=0.05, min_length=0.1, max_length=20.0,
                 max_length_rate=10.0, velocity_scale=0.95, max_base_rate=1.0,
                 max_base_lead=0.5, base_yaw_acceleration=2.5, base_min_rate=0.01,
                 resync_threshold=0.15,
                 max_dt=0.2):
        self.model = model
        self.include_base = bool(include_base)
        n = 9 if self.include_base else 8
        self.weights = np.asarray(weights, dtype=float)
        if self.weights.shape != (n,) or not np.all(np.isfinite(self.weights)) or not np.all(
                self.weights > 0.0):
            raise ValueError(f'weights must be {n} positive numbers in the order '
                             f'{list(vm_joint_names(self.include_base))}, got {list(weights)}')
        if null_space not in NULL_SPACE_TASKS:
            raise ValueError(f'null_space must be one of {NULL_SPACE_TASKS}, got {null_space!r}')
        if not 0.0 < limit_margin <= 0.5:
            raise ValueError(f'limit_margin must be in (0, 0.5], got {limit_margin}')
        if not 0.0 < min_length < max_length:
            raise ValueError(f'need 0 < min_length < max_length, got {min_length}, {max_length}')
        self.posture = np.asarray(posture, dtype=float)
        if self.posture.shape != (6,):
            raise ValueError(f'posture must have 6 values (HEAD_JOINTS), got {list(posture)}')
        self.gain = float(gain)
        self.null_space = null_space
        self.null_gain = float(null_gain)
        self.limit_margin = float(limit_margin)
        self.nod_amplitude = float(nod_amplitude)
        self.nod_frequency = float(nod_frequency)
        self.base_follow_gain = float(base_follow_gain)
        self.base_follow_deadzone = float(base_follow_deadzone)
        self.project_null_space = bool(project_null_space)
        self.min_length = float(min_length)
        self.max_length = float(max_length)
        self.max_length_rate = float(max_length_rate)
        self.velocity_scale = float(velocity_scale)
        self.max_base_rate = float(max_base_rate)
        self.max_base_lead = float(max_base_lead)
        if base_yaw_acceleration <= 0.0:
            raise ValueError(f'base_yaw_acceleration must be > 0, got {base_yaw_acceleration}')
        self.base_yaw_acceleration = float(base_yaw_acceleration)
        self.base_min_rate = float(base_min_rate)
        self.resync_threshold = float(resync_threshold)
        self.max_dt = float(max_dt)
        off = 1 if self.include_base else 0
        self._head_idx = np.array(_HEAD_FROM_VM) + off
        self._len_idx = np.array(_LENGTHS_FROM_VM) + off
        self._sigma_nominal = self._nominal_sigma()
        self.singular_threshold = float(singular_threshold)
        self.max_damping = float(max_damping)
        self.reset(np.zeros(6))

    def _nominal_sigma(self):
        target = np.array([1.5, 0.0, 1.25])
        q = np.zeros(6)
        lengths = self._lengths_towards(q, target)
        J = self.model.vm_jacobian(q, lengths, include_base=self.include_base)
        return float(weighted_pinv(J, self.weights)[1][-1])

    def _lengths_towards(self, q_head, target):
        return np.clip(self.model.vm_lengths(q_head, target), self.min_length, self.max_length)

    def reset(self, q_head):
        """Continue from head joints ``q_head`` (6,) (rad): no lead, lengths unset, nod phase 0."""
        self.q_c = np.array(q_head, dtype=float)
        self.lengths = None
        self.heading = 0.0
        self.commanded_heading = None
        self.phase_time = 0.0

    def _null_rates(self, q_vm, phase_time, target):
        """Null-space rates (VM order) and prescribed joint rates ``{index: rate}``."""
        rates = np.zeros_like(q_vm)
        prescribed = {}
        head = q_vm[self._head_idx]
        if self.null_space == 'nod':
            # A prescribed rate, not a null-space rate: the projector would shrink the nod
            # (the heavier neck tilt is partly undone by itself), and the tilt must follow.
            tilt = int(self._head_idx[1])
            prescribed[tilt] = float(nod_rates(q_vm[tilt], phase_time, self.nod_amplitude,
                                               self.nod_frequency, self.null_gain))
            return rates, prescribed
        if self.null_space == 'posture':
            rates[self._head_idx] = posture_rates(head, self.posture, self.null_gain)
        elif self.null_space == 'joint_limits':
            rates[self._head_idx] = joint_limit_rates(
                head, self.model.lower, self.model.upper, self.limit_margin, self.null_gain)
        if self.include_base and self.null_space != 'none':
            # The base's posture is facing the target (the neck axis is base_link's z axis),
            # give or take a dead zone that the head covers alone.
            azimuth = np.arctan2(target[1], target[0])
            beyond = np.sign(azimuth) * max(abs(azimuth) - self.base_follow_deadzone, 0.0)
            rates[0] = self.base_follow_gain * beyond
        return rates, prescribed

    def _rate_bounds(self, dt):
        n = self.weights.size
        lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
        vmax = self.velocity_scale * self.model.max_velocity
        hi[self._head_idx] = np.minimum(vmax, (self.model.upper - self.q_c) / dt)
        lo[self._head_idx] = np.maximum(-vmax, (self.model.lower - self.q_c) / dt)
        hi[self._len_idx] = np.minimum(self.max_length_rate,
                                       (self.max_length - self.lengths) / dt)
        lo[self._len_idx] = np.maximum(-self.max_length_rate,
                                       (self.min_length - self.lengths) / dt)
        if self.include_base:
            lo[0], hi[0] = -self.max_base_rate, self.max_base_rate
        # q_c stays inside the ranges, so standing still is always allowed.
        return np.minimum(lo, 0.0), np.maximum(hi, 0.0)

    def step(self, target_base, q_measured, dt, yaw_rate=0.0, target_velocity=None, lead=0.0,
             head_velocity=None, forward_velocity=0.0, base='track'):
        """One control cycle; returns a :class:`VmStep`.

        ``target_base`` (3,) m in base_link at the instant the commands act, ``lead`` s after
        the newest joint state; ``q_measured`` (6,) rad and ``head_velocity`` (6,) rad/s (None:
        unknown) of that joint state; ``dt`` s since the previous cycle; ``yaw_rate`` the
        measured base yaw rate (rad/s) and ``forward_velocity`` its speed along x (m/s: not a
        joint of the tree, so the target moves the other way relative to it);
        ``target_velocity`` (3,) m/s the target's own velocity in the same base_link axes (None:
        still). ``base`` says who moves the base: ``'track'`` this controller (a joint of the
        tree), ``'external'`` someone else (approach mode's goals): it is then a slow joint at
        its measured rate that the eyes and the neck absorb, and the goal returned is zero.
        """
        if base not in ('track', 'external'):
            raise ValueError(f"base must be 'track' or 'external', got {base!r}")
        external = base == 'external' and self.include_base
        target_base = np.asarray(target_base, dtype=float)
        q_measured = np.asarray(q_measured, dtype=float)
        dt = min(max(float(dt), 0.0), self.max_dt)
        yaw_rate = float(yaw_rate)
        self.phase_time += dt
        # Headings in a frame that does not turn with the base: the base now (the measured
        # rate integrated) and the base at the instant target_base is given for.
        self.heading += yaw_rate * dt
        frame_heading = self.heading + yaw_rate * float(lead)
        if self.commanded_heading is None:
            self.commanded_heading = frame_heading
        self.commanded_heading = float(np.clip(self.commanded_heading,
                                               frame_heading - self.max_base_lead,
                                               frame_heading + self.max_base_lead))
        ahead = self.q_c - q_measured
        self.q_c = q_measured + np.clip(ahead, -self.resync_threshold, self.resync_threshold)
        # The neck's steppers lag their commands (slow acceleration ramp): the kinematics use
        # the neck where its measured motion puts it a cycle before the commands act, so that
        # the eyes are solved for the neck's real motion; the eyes reach their commands at once.
        q_kin = self.q_c.copy()
        neck_rate = None
        if head_velocity is not None:
            neck_rate = np.asarray(head_velocity, dtype=float)[:2]
            q_kin[:2] = np.clip(q_measured[:2] + neck_rate * max(float(lead) - dt, 0.0),
                                self.model.lower[:2], self.model.upper[:2])

        r_dot = np.zeros(3) if target_velocity is None else np.asarray(target_velocity, float)
        # The base's own translation is not a joint of the tree: relative to base_link the
        # target moves back by it.
        r_dot = r_dot - np.array([float(forward_velocity), 0.0, 0.0])
        r = target_base
        if self.lengths is None:
            self.lengths = self._lengths_towards(self.q_c, r)

        tips, J = self.model.vm_tips_and_jacobian(q_kin, self.lengths,
                                                  include_base=self.include_base)
        error = np.concatenate([r - tips[0], r - tips[1]])
        # Where the target was a cycle ago relative to the base (its own motion less the
        # base's turn), which is what the command being integrated stands for.
        relative = r_dot - yaw_rate * np.array([-r[1], r[0], 0.0])
        behind = r - relative * dt
        task_error = np.concatenate([behind - tips[0], behind - tips[1]])
        task_rate = np.tile(r_dot, 2) + self.gain * task_error
        q_vm = self._vm_vector()
        null_rate, prescribed = self._null_rates(q_vm, self.phase_time, r)
        period = dt if dt > 0.0 else 1.0 / 30.0
        lo, hi = self._rate_bounds(period)
        if external:
            lo[0] = hi[0] = float(np.clip(yaw_rate, lo[0], hi[0]))
        solve = dict(project=self.project_null_space,
                     sigma_threshold=self.singular_threshold * self._sigma_nominal,
                     max_damping=self.max_damping * self._sigma_nominal)
        # The weighted solution commands the slow joints (base, neck) ...
        command, damping, sigma_min, saturated = resolve_rates(
            J, self.weights, task_rate, null_rate, lo, hi, prescribed=prescribed, **solve)
        if dt <= 0.0 and self.include_base:
            # The first cycle after a reset commands nothing new: keep the measured base rate.
            command[0] = yaw_rate
        # ... which follow with lags of their own: the eyes and the virtual links are solved
        # again with the slow joints fixed at their measured rates, so the eyes absorb the
        # base's and the neck's lag and jerks at once instead of through K_p. Without the
        # projection (paper 001's comparison case) the neck's motion stays a disturbance.
        slow = ([0] if self.include_base else []) + (
            [] if neck_rate is None else [int(i) for i in self._head_idx[:2]])
        if not self.project_null_space:
            slow = []
        q_dot = command.copy()
        if slow:
            measured = np.zeros(self.weights.size)
            if self.include_base:
                measured[0] = yaw_rate
            if neck_rate is not None:
                measured[self._head_idx[:2]] = neck_rate
            lo[slow] = hi[slow] = np.clip(measured[slow], lo[slow], hi[slow])
            q_dot, damping, sigma_min, fast_saturated = resolve_rates(
                J, self.weights, task_rate, null_rate, lo, hi, **solve)
            q_dot[slow] = command[slow]
            fast = np.ones(self.weights.size, dtype=bool)
            fast[slow] = False
            saturated[fast] = fast_saturated[fast]
        base_rate = float(command[0]) if self.include_base else 0.0
        holding = external or (abs(base_rate) < self.base_min_rate
                               and abs(yaw_rate) < self.base_min_rate)
        if holding:
            # A base share too small to matter would only make the base creep a driver
            # deadband at a time, each creep a jump in the images: the base holds. A base
            # moved by someone else gets no goal from here either.
            base_rate = 0.0
            self.commanded_heading = frame_heading
        if dt > 0.0:
            self.q_c = np.clip(self.q_c + q_dot[self._head_idx] * dt, self.model.lower,
                               self.model.upper)
            self.lengths = np.clip(self.lengths + q_dot[self._len_idx] * dt, self.min_length,
                                   self.max_length)
            self.commanded_heading += base_rate * dt
        base_goal = 0.0
        if self.include_base:
            # The base driver runs a time-optimal profile to a goal heading; a goal one stopping
            # distance beyond the commanded heading makes it cruise at the commanded rate.
            base_goal = 0.0 if holding else (
                self.commanded_heading - frame_heading
                + base_rate * abs(base_rate) / (2.0 * self.base_yaw_acceleration))
        return VmStep(head=self.q_c.copy(), base_yaw=base_goal,
                      q_dot=q_dot, tips=tips, error=error, lengths=self.lengths.copy(),
                      damping=damping / self._sigma_nominal,
                      sigma_ratio=sigma_min / self._sigma_nominal, saturated=saturated)

    def _vm_vector(self):
        q = np.zeros(self.weights.size)
        q[self._head_idx] = self.q_c
        q[self._len_idx] = self.lengths
        return q


# -- the strategy --------------------------------------------------------------------------

_P = 'virtual_mechanism.'


class VirtualMechanismStrategy(GazeStrategy):
    """Strategy ``virtual_mechanism``: :class:`VirtualMechanismController` behind the interface.

    With ``virtual_mechanism.joint_offsets`` non-zero the controller uses a deliberately wrong
    model (``HeadModel(joint_offsets=...)``), as in paper 001 section 3.1.2. In ``track``
    mode the base may rotate but never drives (``base_forward`` is 0); ``approach`` turns it to
    face the target, then drives straight and stops ``approach_distance`` short of it.
    """

    PARAMETERS = (
        ParameterSpec(_P + 'include_base', True,
                      'Whether the base yaw is a (costly) joint of the branching tree; false '
                      'keeps the base still and leaves the gaze to neck and eyes'),
        ParameterSpec(_P + 'weights', list(DEFAULT_WEIGHTS),
                      'Diagonal of W: [base_yaw, neck_pan, neck_tilt, left_eye_pan, '
                      'left_eye_tilt, left_length, right_eye_pan, right_eye_tilt, '
                      'right_length]; larger moves less (base >> neck > eyes; lengths almost '
                      'free). The base entry is ignored when include_base is false',
                      min_value=1e-9, max_value=1e9),
        ParameterSpec(_P + 'gain', 5.0, 'K_p of the task error e = r - x_vm; too high '
                      'oscillates with the perception latency', unit='1/s',
                      min_value=0.0, max_value=30.0),
        ParameterSpec(_P + 'null_space', 'posture', 'Secondary task in the null space',
                      choices=NULL_SPACE_TASKS),
        ParameterSpec(_P + 'null_gain', 1.0, 'K_n of the null-space task', unit='1/s',
                      min_value=0.0, max_value=30.0),
        ParameterSpec(_P + 'posture', [0.0] * 6, 'q_0 of the posture task, HEAD_JOINTS order',
                      unit='rad', min_value=-1.6, max_value=1.6),
        ParameterSpec(_P + 'limit_margin', 0.2, 'joint_limits task: width of the zone at each '
                      'end of a range, as a fraction of the range', min_value=0.01,
                      max_value=0.5),
        ParameterSpec(_P + 'nod_amplitude', 0.1, 'nod task: amplitude A of the neck tilt '
                      'A sin(2 pi f t)', unit='rad', min_value=0.0, max_value=0.5),
        ParameterSpec(_P + 'nod_frequency', 0.25, 'nod task: frequency f', unit='Hz',
                      min_value=0.0, max_value=2.0),
        ParameterSpec(_P + 'base_follow_gain', 1.0, 'posture and joint_limits tasks: the '
                      "base's posture is facing the target; its null-space rate is this gain "
                      'times the target azimuth beyond base_follow_deadzone, so the head keeps '
                      'range to spare (0: the base moves only as its weight allows)',
                      unit='1/s', min_value=0.0, max_value=10.0),
        ParameterSpec(_P + 'base_follow_deadzone', 0.2617993877991494, 'Target azimuth the '
                      'head covers without the base posture pulling the base (15 deg)',
                      unit='rad', min_value=0.0, max_value=1.5),
        *approach_parameters(_P),
        ParameterSpec(_P + 'project_null_space', True,
                      'Project the null-space rates with N; false adds them as they are, so '
                      'they disturb the fixation (comparison case of paper 001 section 3.3)'),
        ParameterSpec(_P + 'singular_threshold', 0.05,
                      'Damping starts when the smallest singular value of J W^-1/2 falls '
                      'below this fraction of its nominal value (home pose, target 1.5 m ahead)',
                      min_value=0.0, max_value=1.0),
        ParameterSpec(_P + 'max_damping', 0.05, 'Damping lambda at a singularity, as a '
                      'fraction of the nominal smallest singular value', min_value=0.0,
                      max_value=10.0),
        ParameterSpec(_P + 'min_length', 0.1, 'Shortest virtual link (closer targets are '
                      'reached only up to this distance)', unit='m', min_value=0.01,
                      max_value=5.0),
        ParameterSpec(_P + 'max_length', 20.0, 'Longest virtual link', unit='m',
                      min_value=0.5, max_value=1000.0),
        ParameterSpec(_P + 'velocity_scale', 0.95, "Fraction of each joint's max speed the "
                      'controller may command', min_value=0.05, max_value=1.0),
        ParameterSpec(_P + 'max_base_rate', 1.0, 'Base yaw rate bound', unit='rad/s',
                      min_value=0.0, max_value=5.0),
        ParameterSpec(_P + 'base_yaw_acceleration', 2.5, "The base driver's yaw "
                      'acceleration: the base goal leads the commanded heading by the stopping '
                      'distance of the commanded rate, so the time-optimal profile cruises at '
                      'that rate', unit='rad/s^2', min_value=0.1, max_value=20.0),
        ParameterSpec(_P + 'base_min_rate', 0.01, 'Below this commanded and measured base '
                      'yaw rate the base holds (zero goal) and the eyes take its share',
                      unit='rad/s', min_value=0.0, max_value=1.0),
        ParameterSpec(_P + 'max_base_lead', 0.5, 'Largest base goal ahead of the measured '
                      'heading (anti-windup while the base accelerates)', unit='rad',
                      min_value=0.0, max_value=3.2),
        ParameterSpec(_P + 'resync_threshold', 0.15, 'Largest lead of the internal command '
                      'over the measured joints', unit='rad', min_value=0.005,
                      max_value=1.0),
        ParameterSpec(_P + 'joint_offsets', [0.0] * 6, 'Deliberate model error: angles added '
                      "to the six head joints (HEAD_JOINTS order) in the controller's "
                      'kinematics (paper 001 section 3.1.2)', unit='rad', min_value=-0.5,
                      max_value=0.5),
    )

    def __init__(self, model, params):
        super().__init__(model, params)
        p = {spec.name[len(_P):]: self.params.get(spec.name, spec.default)
             for spec in self.PARAMETERS}
        offsets = np.asarray(p['joint_offsets'], dtype=float)
        if offsets.shape != (6,):
            raise ValueError(f'{_P}joint_offsets must have 6 values, got {list(offsets)}')
        if np.any(offsets != 0.0):
            model = type(model)(model.description, joint_offsets=offsets + model.joint_offsets)
        weights = np.asarray(p['weights'], dtype=float)
        if weights.shape != (9,):
            raise ValueError(f'{_P}weights must have 9 values '
                             f'{list(vm_joint_names(True))}, got {list(weights)}')
        include_base = bool(p['include_base'])
        if not include_base:
            weights = weights[1:]
        try:
            self.controller = VirtualMechanismController(
                model, include_base=include_base, weights=weights, gain=p['gain'],
                null_space=p['null_space'], null_gain=p['null_gain'], posture=p['posture'],
                limit_margin=p['limit_margin'], nod_amplitude=p['nod_amplitude'],
                nod_frequency=p['nod_frequency'], base_follow_gain=p['base_follow_gain'],
                base_follow_deadzone=p['base_follow_deadzone'],
                project_null_space=p['project_null_space'],
                singular_threshold=p['singular_threshold'], max_damping=p['max_damping'],
                min_length=p['min_length'], max_length=p['max_length'],
                velocity_scale=p['velocity_scale'], max_base_rate=p['max_base_rate'],
                max_base_lead=p['max_base_lead'],
                base_yaw_acceleration=p['base_yaw_acceleration'],
                base_min_rate=p['base_min_rate'],
                resync_threshold=p['resync_threshold'])
        except ValueError as exc:
            raise ValueError(f'{_P}*: {exc}') from None
        self.control_model = model
        self._names = vm_joint_names(include_base)
        self.approach_distance = float(self.params.get('approach_distance', 0.6))
        self._phases = ApproachPhases.from_params(self.params, _P)
        self._mode = None

    def check_mode(self, mode):
        """``approach`` needs the base yaw joint (``include_base``) to face the target."""
        if mode == 'approach' and not self.controller.include_base:
            raise ValueError(f"mode 'approach' needs {_P}include_base true: with the base "
                             'kept still the robot cannot turn to the target and drive to it')

    def reset(self, q_measured):
        """Continue from the measured head joints (6,) (rad) without a jump."""
        self.controller.reset(q_measured)
        self._phases.reset()
        self._mode = None

    def solve(self, target_base, q_measured, base_state, dt, t):
        """One control cycle (see :meth:`GazeStrategy.solve`)."""
        target_base = np.asarray(target_base, dtype=float)
        q_measured = np.asarray(q_measured, dtype=float)
        if target_base.shape != (3,) or not np.all(np.isfinite(target_base)):
            raise ValueError(f'target_base must be 3 finite numbers (m), got {target_base}')
        if q_measured.shape != (6,) or not np.all(np.isfinite(q_measured)):
            raise ValueError(f'q_measured must be 6 finite numbers (rad), got {q_measured}')
        before = self.controller.q_c.copy()
        velocity = base_state.target_velocity
        if velocity is not None:
            velocity = np.asarray(velocity, dtype=float)
            if velocity.shape != (3,) or not np.all(np.isfinite(velocity)):
                velocity = None
        head_velocity = base_state.head_velocity
        if head_velocity is not None:
            head_velocity = np.asarray(head_velocity, dtype=float)
            if head_velocity.shape != (6,) or not np.all(np.isfinite(head_velocity)):
                head_velocity = None
        if base_state.mode != self._mode:
            self._phases.reset()
            self._mode = base_state.mode
        base, yaw, forward, phase = 'track', 0.0, 0.0, ''
        if base_state.mode == 'approach' and self.controller.include_base:
            # The approach's goals move the base; the mechanism keeps the fixation with the
            # base at its measured rate.
            phase, yaw, forward = self._phases.update(
                math.atan2(target_base[1], target_base[0]),
                float(target_base[0]) - self.approach_distance, base_state.yaw_rate)
            base = 'external'
        step = self.controller.step(target_base, q_measured, dt, base_state.yaw_rate, velocity,
                                    base_state.lead, head_velocity,
                                    base_state.forward_velocity, base)
        moved = np.abs(step.head - before)
        step_size = self.control_model.step
        if self.controller.include_base and abs(step.base_yaw) > step_size[0]:
            level = 'base'
        elif np.any(moved[:2] > 0.25 * step_size[:2]):
            level = 'head'
        else:
            level = 'eyes'
        saturated = [n for n, s in zip(self._names, step.saturated) if s]
        diagnostics = {
            'vm_damping': float(step.damping),
            'vm_sigma_ratio': float(step.sigma_ratio),
            'vm_task_error_m': float(np.linalg.norm(step.error)),
            'vm_length_left_m': float(step.lengths[0]),
            'vm_length_right_m': float(step.lengths[1]),
            'vm_base_rate': float(step.q_dot[0]) if self.controller.include_base else 0.0,
            'vm_null_space': self.controller.null_space
            + ('' if self.controller.project_null_space else ' (unprojected)'),
            'vm_saturated': ','.join(saturated),
        }
        base_yaw = float(step.base_yaw)
        if phase:
            diagnostics['approach_phase'] = phase
            base_yaw = yaw
            if yaw != 0.0 or forward != 0.0:
                level = 'base'
        return GazeCommand(head=step.head, base_yaw=base_yaw, base_forward=forward,
                           level=level, diagnostics=diagnostics)


register_strategy('virtual_mechanism', VirtualMechanismStrategy)
