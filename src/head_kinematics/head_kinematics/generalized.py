"""Generalized stereo-head kinematics of paper 000 (Sharkey, Murray, Heuring 1997).

Frames (all in the paper's head style: x left, y up, z forward, see
:mod:`head_kinematics.transforms`):

``B`` base, ``R`` roll (about z_B), ``P`` pan (about y_R), ``CS`` camera separation (a prismatic
baseline: ``+-b`` along x_P, then the offsets ``y_CSo``, ``z_CSo``), ``E`` elevation (about x_CS,
by ``-theta_E`` so that positive looks up), ``V`` vergence (offset ``y_Vo``, ``z_Vo`` in E, then
about y), ``EF`` the Fick elevation (about x_V, only in the Fick configuration), ``C``
cyclotorsion (about z), ``O`` optical (six fixed offsets ``C_T_O``), ``T`` a target ``d_T`` along
z_O (eq. 5); and the gaze frames ``G`` (cyclopean: E shifted by ``(-s b, y_Vo, z_Vo)``) and ``U``
(unelevated gaze: P shifted by ``(0, y_CSo + y_Vo, z_CSo + z_Vo)``). ``s = +1`` is the left eye,
``-1`` the right one, and ``b`` is half the baseline (the paper's baseline is ``2 b``).

Joints of a :class:`HeadState` (rad, the baseline in m):

* ``roll``, ``pan``, ``baseline`` (half baseline b);
* ``neck_elevation``: the elevation stage CS_T_E shared by both eyes;
* ``elevation_left`` / ``elevation_right``: each eye's own elevation, about the same axis as
  the neck elevation and before the vergence in the Helmholtz configuration (its CS_T_E angle is
  ``neck_elevation + elevation_s``), after the vergence in the Fick configuration (V_T_EF);
* ``vergence_left`` / ``vergence_right`` (positive turns left, as the pan);
* ``cyclotorsion_left`` / ``cyclotorsion_right``.

A :class:`GeneralizedHead` says which joints move (``limits``); every other joint stays at its
nominal value (0, or the nominal half baseline). ``elevation='common'`` couples
``elevation_left == elevation_right``.

What is here: forward kinematics to every frame and to a target ``d_T`` along each optical axis
(eq. 2-5), the fixation point (closest point between the optical axes; both chains closed on one
point, eq. 6), the fixation inverse kinematics for vergence on gaze (eq. 11) and for version
with the pan held (eq. 12), the analytic 3 x 7 head Jacobian (eq. 13) and the constrained 3 x 5
one (eq. 14), and the singular configurations of section V, named. The reference robot of
``docs/robot.md`` is one configuration of this machinery (:func:`reference_head`).
"""

from dataclasses import dataclass, field, fields, replace
import math

import numpy as np

from .description import HEAD_JOINTS, load_description
from .transforms import (HEADSTYLE_OPTICAL_TO_ROS_OPTICAL, invert_transform,
                         matrix_from_rpy, REP103_TO_HEADSTYLE, rot_x, rot_y, rot_z,
                         transform_from, transform_from_xyz_rpy)

__all__ = [
    'HELMHOLTZ',
    'FICK',
    'JOINTS',
    'HEAD_JACOBIAN_COLUMNS',
    'CONSTRAINED_JACOBIAN_COLUMNS',
    'HeadState',
    'GeneralizedHead',
    'HeadIK',
    'Singularity',
    'ReferenceHead',
    'optical_offset',
    'reference_head',
    'fixation_derivative',
]

HELMHOLTZ = 'helmholtz'
FICK = 'fick'
SIDES = ('left', 'right')
SIGN = {'left': 1.0, 'right': -1.0}

#: Joint names of :class:`HeadState`, in :meth:`HeadState.as_array` order.
JOINTS = ('roll', 'pan', 'baseline', 'neck_elevation', 'elevation_left', 'elevation_right',
          'vergence_left', 'vergence_right', 'cyclotorsion_left', 'cyclotorsion_right')
#: Columns of :meth:`GeneralizedHead.head_jacobian` (paper 000 eq. 13).
HEAD_JACOBIAN_COLUMNS = ('roll', 'pan', 'elevation_left', 'elevation_right', 'vergence_left',
                         'vergence_right', 'baseline')
#: Columns of :meth:`GeneralizedHead.constrained_jacobian` (paper 000 eq. 14); ``elevation``
#: moves both eye elevations together.
CONSTRAINED_JACOBIAN_COLUMNS = ('pan', 'elevation', 'vergence_left', 'vergence_right',
                                'baseline')

#: :attr:`Singularity.case` names (paper 000 section V and the ill-conditioned regions of IV).
PARALLEL_AXES = 'parallel_axes'
GAZE_ORIGIN = 'gaze_origin'
PAN_AXIS = 'fixation_on_pan_axis'
ELEVATION_90 = 'elevation_90'
VERGENCE_90 = 'vergence_90'
RANK_DEFICIENT = 'rank_deficient'


@dataclass(frozen=True)
class HeadState:
    """Joint values of the generalized head (rad; ``baseline`` is the half baseline b in m)."""

    roll: float = 0.0
    pan: float = 0.0
    baseline: float = 0.0
    neck_elevation: float = 0.0
    elevation_left: float = 0.0
    elevation_right: float = 0.0
    vergence_left: float = 0.0
    vergence_right: float = 0.0
    cyclotorsion_left: float = 0.0
    cyclotorsion_right: float = 0.0

    def as_array(self):
        """The joints (10,) in :data:`JOINTS` order."""
        return np.array([getattr(self, n) for n in JOINTS])

    @classmethod
    def from_array(cls, values):
        """A state from 10 values in :data:`JOINTS` order."""
        values = np.asarray(values, dtype=float)
        if values.shape != (len(JOINTS),) or not np.all(np.isfinite(values)):
            raise ValueError(f'a head state needs {len(JOINTS)} finite values in JOINTS order, '
                             f'got {values!r}')
        return cls(**{n: float(v) for n, v in zip(JOINTS, values)})

    def replace(self, **changes):
        """A copy with some joints changed."""
        unknown = set(changes) - set(JOINTS)
        if unknown:
            raise ValueError(f'unknown joints {sorted(unknown)}; known: {list(JOINTS)}')
        return replace(self, **{k: float(v) for k, v in changes.items()})


def optical_offset(u=0.0, v=0.0, w=0.0, alpha=0.0, beta=0.0, gamma=0.0):
    """``C_T_O`` (4 x 4) from the paper's six optical offsets.

    Translation ``(u, v, w)`` (m) along (x, y, z) of C, then the rotation
    ``Rz(gamma) Ry(beta) Rx(alpha)`` (rad).
    """
    return transform_from(matrix_from_rpy((alpha, beta, gamma)), (u, v, w))


@dataclass(frozen=True)
class HeadIK:
    """Result of the fixation inverse kinematics.

    ``state`` (a :class:`HeadState` inside the limits) is None when ``reachable`` is False;
    ``reason`` then says why and ``limits`` names the violated limits (``'<joint>.lower'`` /
    ``'<joint>.upper'``, ``'<joint>.fixed'`` for a joint this head does not have) or the
    geometric obstacle (``'geometry'``).
    """

    reachable: bool
    state: HeadState | None
    reason: str = ''
    limits: tuple = ()

    @property
    def limit(self):
        """The first violated limit, or ''."""
        return self.limits[0] if self.limits else ''


@dataclass(frozen=True)
class Singularity:
    """One singular (or ill-conditioned) case found at a configuration."""

    case: str
    detail: str
    value: float = float('nan')


def _rot(axis, angle):
    return {'x': rot_x, 'y': rot_y, 'z': rot_z}[axis](angle)


def _T(R=None, p=(0.0, 0.0, 0.0)):
    return transform_from(np.eye(3) if R is None else R, p)


@dataclass(frozen=True)
class GeneralizedHead:
    """A stereo head of paper 000: configuration, offsets and which joints move.

    Parameters
    ----------
    configuration : str
        :data:`HELMHOLTZ` (elevate, then verge) or :data:`FICK` (verge, then elevate).
    elevation : str
        ``'common'`` (the eye elevations are coupled) or ``'independent'``.
    half_baseline : float
        Nominal half baseline b (m): the eyes sit at ``+-b`` along x_P.
    y_cso, z_cso : float
        Offsets (m) of the camera-separation frames along y_P and z_P.
    y_vo, z_vo : float
        Offsets (m) of the vergence frames along y_E and z_E.
    optical_offsets : dict, optional
        ``{'left': C_T_O, 'right': C_T_O}`` (4 x 4, see :func:`optical_offset`); identity by
        default.
    limits : dict
        ``{joint: (lower, upper)}`` for the joints that move (rad; m for ``baseline``). The
        others are fixed at their nominal value.
    """

    configuration: str = HELMHOLTZ
    elevation: str = 'common'
    half_baseline: float = 0.1
    y_cso: float = 0.0
    z_cso: float = 0.0
    y_vo: float = 0.0
    z_vo: float = 0.0
    optical_offsets: dict = field(default_factory=dict)
    limits: dict = field(default_factory=lambda: {
        'pan': (-math.pi / 2, math.pi / 2),
        'elevation_left': (-math.pi / 3, math.pi / 3),
        'elevation_right': (-math.pi / 3, math.pi / 3),
        'vergence_left': (-math.pi / 3, math.pi / 3),
        'vergence_right': (-math.pi / 3, math.pi / 3)})

    def __post_init__(self):
        if self.configuration not in (HELMHOLTZ, FICK):
            raise ValueError(f"configuration must be '{HELMHOLTZ}' or '{FICK}', "
                             f'got {self.configuration!r}')
        if self.elevation not in ('common', 'independent'):
            raise ValueError(f"elevation must be 'common' or 'independent', got "
                             f'{self.elevation!r}')
        if not (math.isfinite(self.half_baseline) and self.half_baseline > 0.0):
            raise ValueError(f'half_baseline must be > 0 m, got {self.half_baseline!r}')
        for name, (lo, hi) in self.limits.items():
            if name not in JOINTS:
                raise ValueError(f'limits: unknown joint {name!r}; known: {list(JOINTS)}')
            if not lo <= hi:
                raise ValueError(f'limits[{name!r}]: lower {lo} > upper {hi}')
        for side, T in self.optical_offsets.items():
            if side not in SIDES or np.asarray(T).shape != (4, 4):
                raise ValueError('optical_offsets must map left/right to 4 x 4 transforms')

    # -- states and limits --------------------------------------------------------------------

    def nominal(self, joint):
        """The value (rad, or m for the baseline) a joint takes when it does not move."""
        return self.half_baseline if joint == 'baseline' else 0.0

    def home(self):
        """The HOME state: every joint at its nominal value."""
        return HeadState(baseline=self.half_baseline)

    def moves(self, joint):
        """True when ``joint`` is one of this head's moving joints."""
        return joint in self.limits

    def limit_violations(self, state, tol=1e-12):
        """``[(limit name, text)]`` for every joint outside its range or off its fixed value."""
        out = []
        for name in JOINTS:
            value = getattr(state, name)
            if name in self.limits:
                lo, hi = self.limits[name]
                if value < lo - tol:
                    out.append((f'{name}.lower', f'{name} would need {value:.4f}, beyond its '
                                f'lower limit {lo:.4f}'))
                elif value > hi + tol:
                    out.append((f'{name}.upper', f'{name} would need {value:.4f}, beyond its '
                                f'upper limit {hi:.4f}'))
            elif abs(value - self.nominal(name)) > 1e-9:
                out.append((f'{name}.fixed', f'{name} would need {value:.4f} but this head has '
                            f'no such joint (fixed at {self.nominal(name):.4f})'))
        if (self.elevation == 'common'
                and abs(state.elevation_left - state.elevation_right) > 1e-9):
            out.append(('elevation.common', 'common elevation needs elevation_left == '
                        f'elevation_right, got {state.elevation_left:.4f} and '
                        f'{state.elevation_right:.4f}'))
        return out

    def within_limits(self, state, tol=1e-12):
        """True when every joint is inside its range and the fixed joints are nominal."""
        return not self.limit_violations(state, tol)

    # -- forward kinematics -------------------------------------------------------------------

    def _optical(self, side):
        T = self.optical_offsets.get(side)
        return np.eye(4) if T is None else np.asarray(T, dtype=float)

    def _chain(self, state, side, d_T=None):
        """Frames of one eye's chain in B, and its joints as (name, kind, axis, origin)."""
        s = SIGN[side]
        joints = []
        frames = {'B': np.eye(4)}
        T = _T(_rot('z', state.roll))
        joints.append(('roll', 'revolute', np.array([0.0, 0.0, 1.0]), np.zeros(3)))
        frames['R'] = T
        joints.append(('pan', 'revolute', T[:3, 1].copy(), T[:3, 3].copy()))
        T = T @ _T(_rot('y', state.pan))
        frames['P'] = T
        joints.append(('baseline', 'prismatic', s * T[:3, 0], None))
        T = T @ _T(None, (s * state.baseline, self.y_cso, self.z_cso))
        frames['CS'] = T
        e_cs = state.neck_elevation
        if self.configuration == HELMHOLTZ:
            e_cs += getattr(state, f'elevation_{side}')
            joints.append((f'elevation_{side}', 'revolute', -T[:3, 0], T[:3, 3].copy()))
        joints.append(('neck_elevation', 'revolute', -T[:3, 0], T[:3, 3].copy()))
        T = T @ _T(_rot('x', -e_cs))
        frames['E'] = T
        frames['G'] = T @ _T(None, (-s * state.baseline, self.y_vo, self.z_vo))
        T = T @ _T(None, (0.0, self.y_vo, self.z_vo))
        joints.append((f'vergence_{side}', 'revolute', T[:3, 1].copy(), T[:3, 3].copy()))
        T = T @ _T(_rot('y', getattr(state, f'vergence_{side}')))
        frames['V'] = T
        if self.configuration == FICK:
            joints.append((f'elevation_{side}', 'revolute', -T[:3, 0], T[:3, 3].copy()))
            T = T @ _T(_rot('x', -getattr(state, f'elevation_{side}')))
            frames['EF'] = T
        joints.append((f'cyclotorsion_{side}', 'revolute', T[:3, 2].copy(), T[:3, 3].copy()))
        T = T @ _T(_rot('z', getattr(state, f'cyclotorsion_{side}')))
        frames['C'] = T
        T = T @ self._optical(side)
        frames['O'] = T
        frames['U'] = frames['P'] @ _T(None, (0.0, self.y_cso + self.y_vo,
                                              self.z_cso + self.z_vo))
        if d_T is not None:
            frames['T'] = T @ _T(None, (0.0, 0.0, float(d_T)))
        return frames, joints

    def frames(self, state, side, d_T=None):
        """Every frame of one eye's chain in B (4 x 4 each), by name.

        Keys: ``B R P CS E V C O G U`` (``EF`` in the Fick configuration, ``T`` when ``d_T``
        (m) is given). ``G`` comes from this eye's E frame; with common elevation both eyes
        give the same G.
        """
        return self._chain(state, side, d_T)[0]

    def optical_frames(self, state):
        """``(B_T_OL, B_T_OR)``: both optical frames in B (4 x 4, paper style)."""
        return self._chain(state, 'left')[0]['O'], self._chain(state, 'right')[0]['O']

    def target_point(self, state, side, d_T):
        """Point (3,) in B (m) at distance ``d_T`` (m) along one eye's optical axis (eq. 5)."""
        optical = self._chain(state, side)[0]['O']
        return optical[:3, 3] + float(d_T) * optical[:3, 2]

    def _derivatives(self, state, side):
        """Optical centre p, axis z (3,) and their derivatives (3, 10) w.r.t. :data:`JOINTS`."""
        frames, joints = self._chain(state, side)
        optical = frames['O']
        p, z = optical[:3, 3].copy(), optical[:3, 2].copy()
        dp = np.zeros((3, len(JOINTS)))
        dz = np.zeros((3, len(JOINTS)))
        for name, kind, w, o in joints:
            k = JOINTS.index(name)
            if kind == 'prismatic':
                dp[:, k] += w
            else:
                dp[:, k] += np.cross(w, p - o)
                dz[:, k] += np.cross(w, z)
        return p, z, dp, dz

    def target_jacobian(self, state, side, d_T):
        """Jacobian (3 x 11) of :meth:`target_point`: columns :data:`JOINTS` then ``d_T``."""
        p, z, dp, dz = self._derivatives(state, side)
        return np.column_stack([dp + float(d_T) * dz, z])

    # -- fixation -----------------------------------------------------------------------------

    def fixation(self, state, parallel_tol=1e-9):
        """Where both chains close (eq. 6): ``(point (3,) in B or None, reason)``.

        The point is the midpoint of the common perpendicular of the two optical axes (their
        intersection when they meet). None with a reason for parallel axes or axes that come
        closest behind a camera.
        """
        pl, zl, _, _ = self._derivatives(state, 'left')
        pr, zr, _, _ = self._derivatives(state, 'right')
        out = fixation_derivative(pl, zl, pr, zr, parallel_tol=parallel_tol)
        if isinstance(out, str):
            return None, out
        return out[0], ''

    def fixation_jacobian(self, state, parallel_tol=1e-9):
        """Analytic Jacobian (3 x 10) of the fixation point w.r.t. all :data:`JOINTS`.

        Raises ``ValueError`` with the reason when there is no fixation point.
        """
        pl, zl, dpl, dzl = self._derivatives(state, 'left')
        pr, zr, dpr, dzr = self._derivatives(state, 'right')
        out = fixation_derivative(pl, zl, pr, zr, dpl, dzl, dpr, dzr, parallel_tol)
        if isinstance(out, str):
            raise ValueError(out)
        return out[1]

    def head_jacobian(self, state):
        """The 3 x 7 head Jacobian of eq. 13: d(fixation point)/d(joints), m/rad and m/m.

        Columns :data:`HEAD_JACOBIAN_COLUMNS`: roll, pan, elevation_left, elevation_right,
        vergence_left, vergence_right, baseline (the half baseline b).
        """
        J = self.fixation_jacobian(state)
        return J[:, [JOINTS.index(n) for n in HEAD_JACOBIAN_COLUMNS]]

    def constrained_jacobian(self, state):
        """The 3 x 5 Jacobian of eq. 14: pan, common elevation, vergences, baseline.

        The elevation column moves both eye elevations together (common elevation); roll is
        not a column (the paper holds it at zero).
        """
        J = self.fixation_jacobian(state)
        col = {n: J[:, JOINTS.index(n)] for n in JOINTS}
        return np.column_stack([col['pan'], col['elevation_left'] + col['elevation_right'],
                                col['vergence_left'], col['vergence_right'], col['baseline']])

    def vergence_on_gaze_jacobian(self, state):
        """3 x 3 Jacobian of the fixation point w.r.t. (pan, elevation, vergence) on gaze.

        Vergence on gaze moves ``vergence_right = v``, ``vergence_left = -v``; the elevation
        is the stage the IK uses (see :meth:`ik_vergence_on_gaze`).
        """
        J = self.fixation_jacobian(state)
        col = {n: J[:, JOINTS.index(n)] for n in JOINTS}
        return np.column_stack([col['pan'], self._gaze_elevation_column(col),
                                col['vergence_right'] - col['vergence_left']])

    def version_jacobian(self, state):
        """3 x 3 Jacobian of the fixation point w.r.t. (elevation, vergence_left, _right)."""
        J = self.fixation_jacobian(state)
        col = {n: J[:, JOINTS.index(n)] for n in JOINTS}
        return np.column_stack([self._gaze_elevation_column(col), col['vergence_left'],
                                col['vergence_right']])

    def _gaze_elevation_column(self, col):
        if self.configuration == HELMHOLTZ or not self.moves('neck_elevation'):
            return col['elevation_left'] + col['elevation_right']
        return col['neck_elevation']

    # -- inverse kinematics -------------------------------------------------------------------

    def _in_pan_frame(self, target, state, pan):
        """The target (3,) expressed in P for the given roll (from ``state``) and ``pan``."""
        d = rot_z(state.roll).T @ np.asarray(target, dtype=float)
        return rot_y(pan).T @ d

    def _check_optics(self):
        for side in SIDES:
            T = self._optical(side)
            if not (np.allclose(T[:3, :3], np.eye(3), atol=1e-12)
                    and abs(T[0, 3]) < 1e-12 and abs(T[1, 3]) < 1e-12):
                raise NotImplementedError(
                    'closed-form fixation IK needs optical offsets along the optical axis only '
                    f'(the {side} C_T_O has a lateral or rotational part)')

    def _finish(self, state, ranges):
        problems = self.limit_violations(state)
        for side, rng in ranges.items():
            w = self._optical(side)[2, 3]
            if rng <= w:
                problems.append(('geometry', f'{side}: target {rng:.3f} m from the vergence '
                                 f'centre, not beyond the optical centre ({w:.3f} m)'))
        if problems:
            return HeadIK(False, None, 'unreachable: ' + '; '.join(t for _, t in problems),
                          tuple(n for n, _ in problems))
        return HeadIK(True, state)

    @staticmethod
    def _unreachable(text):
        return HeadIK(False, None, f'unreachable: {text}', ('geometry',))

    def ik_vergence_on_gaze(self, target, state=None):
        """Fixation IK with the vergence on the gaze direction (eq. 11).

        Solves pan, elevation and vergence (``vergence_right = -vergence_left``) so that both
        optical axes meet at ``target`` (3,) (m, in B) on the cyclopean gaze line. Roll, the
        baseline, the neck elevation (Helmholtz) and cyclotorsion are kept from ``state``
        (HOME by default). The elevation stage used: Helmholtz, both eye elevations (before the
        vergence); Fick, the neck elevation if this head moves it, else both Fick eye
        elevations (symmetric eyes fixate on their mirror plane).

        Returns
        -------
        HeadIK
        """
        self._check_optics()
        state = self.home() if state is None else state
        target = np.asarray(target, dtype=float)
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            raise ValueError(f'target must be 3 finite numbers (m), got {target!r}')
        d = rot_z(state.roll).T @ target
        pan = math.atan2(d[0], d[2])
        dp = rot_y(pan).T @ d  # on the gaze plane: dp[0] == 0, dp[2] >= 0
        b = state.baseline
        use_eyes_fick = self.configuration == FICK and not self.moves('neck_elevation')
        if use_eyes_fick:
            dy = dp[1] - self.y_cso - self.y_vo
            dz = dp[2] - self.z_cso - self.z_vo
            if dz <= 0.0:
                return self._unreachable('target not in front of the vergence axes')
            v = math.atan2(b, dz)
            ef = math.atan2(dy, math.hypot(b, dz))
            new = state.replace(pan=pan, vergence_left=-v, vergence_right=v,
                                elevation_left=ef, elevation_right=ef)
            rng = math.sqrt(b * b + dy * dy + dz * dz)
            return self._finish(new, {'left': rng, 'right': rng})
        A = dp[2] - self.z_cso
        B = dp[1] - self.y_cso
        rho2 = A * A + B * B - self.y_vo * self.y_vo
        if rho2 <= 0.0:
            return self._unreachable('target within y_Vo of the elevation axis')
        zeta = math.sqrt(rho2)
        e_total = math.atan2(B, A) - math.atan2(self.y_vo, zeta)
        r = zeta - self.z_vo
        if r <= 0.0:
            return self._unreachable('target not in front of the vergence axes')
        v = math.atan2(b, r)
        if self.configuration == HELMHOLTZ:
            e_eye = e_total - state.neck_elevation
            new = state.replace(pan=pan, elevation_left=e_eye, elevation_right=e_eye,
                                vergence_left=-v, vergence_right=v)
        else:
            new = state.replace(pan=pan, neck_elevation=e_total, elevation_left=0.0,
                                elevation_right=0.0, vergence_left=-v, vergence_right=v)
        rng = math.hypot(b, r)
        return self._finish(new, {'left': rng, 'right': rng})

    def ik_version(self, target, state):
        """Fixation IK with the pan held (version, vergence off gaze; eq. 12).

        The pan (slaved elsewhere, e.g. from ``vergence_left + vergence_right``), roll,
        baseline and cyclotorsion stay as in ``state``. Helmholtz: one elevation of both eyes
        brings the target into the vergence plane, then each eye verges on it. Fick: each eye
        verges and elevates on its own (the neck elevation kept); with common elevation both
        eye elevations must come out equal.

        Returns
        -------
        HeadIK
        """
        self._check_optics()
        target = np.asarray(target, dtype=float)
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            raise ValueError(f'target must be 3 finite numbers (m), got {target!r}')
        x_o, y_o, z_o = self._in_pan_frame(target, state, state.pan)
        b = state.baseline
        ranges = {}
        if self.configuration == HELMHOLTZ:
            y1, z1 = y_o - self.y_cso, z_o - self.z_cso
            rho = math.hypot(y1, z1)
            if rho <= abs(self.y_vo):
                return self._unreachable('target within y_Vo of the elevation axis')
            # Rotating by E about x must bring the target to height y_Vo in E, in front.
            e_total = math.acos(self.y_vo / rho) - math.atan2(z1, y1)
            z_e = math.sin(e_total) * y1 + math.cos(e_total) * z1
            changes = {}
            for side in SIDES:
                s = SIGN[side]
                dx, dz = x_o - s * b, z_e - self.z_vo
                if dz <= 0.0:
                    return self._unreachable(f'target not in front of the {side} vergence axis')
                changes[f'vergence_{side}'] = math.atan2(dx, dz)
                changes[f'elevation_{side}'] = e_total - state.neck_elevation
                ranges[side] = math.hypot(dx, dz)
            return self._finish(state.replace(**changes), ranges)
        changes = {}
        e = state.neck_elevation
        for side in SIDES:
            s = SIGN[side]
            p_cs = np.array([x_o - s * b, y_o - self.y_cso, z_o - self.z_cso])
            p_e = rot_x(-e).T @ p_cs
            d = p_e - np.array([0.0, self.y_vo, self.z_vo])
            if d[2] <= 0.0:
                return self._unreachable(f'target not in front of the {side} vergence axis')
            changes[f'vergence_{side}'] = math.atan2(d[0], d[2])
            changes[f'elevation_{side}'] = math.atan2(d[1], math.hypot(d[0], d[2]))
            ranges[side] = float(np.linalg.norm(d))
        return self._finish(state.replace(**changes), ranges)

    # -- singularities ------------------------------------------------------------------------

    def singularities(self, state, mode='vergence_on_gaze', angle_tol=1e-3, length_tol=1e-4,
                      rank_tol=1e-6):
        """The singular and ill-conditioned cases of paper 000 at ``state``, named.

        Parameters
        ----------
        state : HeadState
        mode : str
            ``'vergence_on_gaze'`` (Jacobian of pan, elevation, vergence), ``'version'``
            (elevation and the two vergences, pan held) or ``'constrained'`` (the 3 x 5).
        angle_tol : float
            Angles (rad) this close to a singular value count as singular.
        length_tol : float
            Distances (m) this close to zero count as singular.
        rank_tol : float
            A Jacobian whose smallest / largest singular value falls below this has lost rank.

        Returns
        -------
        list of Singularity
            Empty for a well-conditioned configuration. Cases: ``parallel_axes`` (theta_VR -
            theta_VL -> 0: no fixation point, depth lost), ``gaze_origin`` (the cameras point
            at the gaze-frame origin, Delta = 0 of eq. 15: the fixation point is where the gaze
            line passes nearest the elevation axis, so elevation only slides it along the
            gaze), ``fixation_on_pan_axis`` (the pan no longer moves the fixation point),
            ``elevation_90`` and ``vergence_90`` (an angle near +-90 deg, where the IK of
            eq. 11-12 is ill-conditioned), ``rank_deficient`` (a rank drop matching no named
            case).
        """
        if mode not in ('vergence_on_gaze', 'version', 'constrained'):
            raise ValueError(f"mode must be 'vergence_on_gaze', 'version' or 'constrained', "
                             f'got {mode!r}')
        found = []
        half_pi = 0.5 * math.pi
        elevations = [('neck_elevation', state.neck_elevation)]
        for side in SIDES:
            e = getattr(state, f'elevation_{side}')
            if self.configuration == HELMHOLTZ:
                elevations.append((f'elevation_{side} (with the neck)',
                                   e + state.neck_elevation))
            else:
                elevations.append((f'elevation_{side}', e))
        for name, value in elevations:
            if abs(abs(value) - half_pi) < angle_tol:
                found.append(Singularity(ELEVATION_90, f'{name} = {value:.4f} rad, near +-90 '
                                         'deg', value))
        for side in SIDES:
            v = getattr(state, f'vergence_{side}')
            if abs(abs(v) - half_pi) < angle_tol:
                found.append(Singularity(VERGENCE_90, f'vergence_{side} = {v:.4f} rad, near '
                                         '+-90 deg', v))
        pl, zl, _, _ = self._derivatives(state, 'left')
        pr, zr, _, _ = self._derivatives(state, 'right')
        angle = math.atan2(np.linalg.norm(np.cross(zl, zr)), float(zl @ zr))
        point, reason = self.fixation(state)
        if angle < angle_tol or point is None:
            found.append(Singularity(PARALLEL_AXES, reason or f'optical axes {angle:.2e} rad '
                                     'from parallel: depth is lost', angle))
            return found
        frames = self.frames(state, 'left')
        cs = 0.5 * (frames['CS'][:3, 3] + self.frames(state, 'right')['CS'][:3, 3])
        gaze = zl + zr
        gaze /= np.linalg.norm(gaze)
        zeta = float((point - cs) @ gaze)
        if abs(zeta) < length_tol:
            found.append(Singularity(GAZE_ORIGIN, 'the optical axes meet where the gaze line '
                                     f'passes nearest the elevation axis ({zeta:.2e} m): '
                                     'elevation slides the fixation point along the gaze',
                                     zeta))
        if mode == 'vergence_on_gaze':
            P = frames['P']
            rel = point - P[:3, 3]
            radial = float(np.linalg.norm(rel - (rel @ P[:3, 1]) * P[:3, 1]))
            if radial < length_tol:
                found.append(Singularity(PAN_AXIS, f'the fixation point is {radial:.2e} m from '
                                         'the pan axis: pan does not move it', radial))
        J = {'vergence_on_gaze': self.vergence_on_gaze_jacobian,
             'version': self.version_jacobian,
             'constrained': self.constrained_jacobian}[mode](state)
        sv = np.linalg.svd(J, compute_uv=False)
        ratio = float(sv[-1] / sv[0]) if sv[0] > 0.0 else 0.0
        if ratio < rank_tol and not any(f.case in (GAZE_ORIGIN, PAN_AXIS) for f in found):
            found.append(Singularity(RANK_DEFICIENT, f'the {mode} Jacobian lost rank '
                                     f'(singular value ratio {ratio:.2e})', ratio))
        return found


def fixation_derivative(pl, zl, pr, zr, dpl=None, dzl=None, dpr=None, dzr=None,
                        parallel_tol=1e-9):
    """Closest point of two optical axes and, optionally, its derivative.

    Parameters
    ----------
    pl, zl, pr, zr : ndarray, shape (3,)
        Optical centres (m) and unit axes of the left and right camera.
    dpl, dzl, dpr, dzr : ndarray, shape (3, n), optional
        Their derivatives with respect to n joints.
    parallel_tol : float
        Axes closer than this angle (rad) to parallel have no fixation point.

    Returns
    -------
    tuple or str
        ``(point (3,), dpoint (3, n) or None, (t_left, t_right))`` with the point the midpoint
        of the common perpendicular and ``t`` the distances (m) along each axis; a reason
        string for parallel axes or axes whose closest approach lies behind a camera.
    """
    cross = np.cross(zl, zr)
    sine = float(np.linalg.norm(cross))
    if sine < parallel_tol:
        return f'parallel optical axes ({sine:.2e} rad apart): no fixation point'
    b = float(zl @ zr)
    w = pl - pr
    d = float(zl @ w)
    e = float(zr @ w)
    den = sine * sine
    tl = (b * e - d) / den
    tr = (e - b * d) / den
    if tl <= 0.0 or tr <= 0.0:
        return (f'diverging optical axes: closest approach {tl:.3g} m along the left and '
                f'{tr:.3g} m along the right axis')
    point = 0.5 * (pl + tl * zl + pr + tr * zr)
    if dpl is None:
        return point, None, (tl, tr)
    # Differentiate t_l = (b e - d) / (1 - b^2), t_r = (e - b d) / (1 - b^2) column-wise.
    db = dzl.T @ zr + dzr.T @ zl
    dw = dpl - dpr
    dd = dzl.T @ w + dw.T @ zl
    de = dzr.T @ w + dw.T @ zr
    dden = -2.0 * b * db
    dtl = ((db * e + b * de - dd) * den - (b * e - d) * dden) / (den * den)
    dtr = ((de - db * d - b * dd) * den - (e - b * d) * dden) / (den * den)
    dpoint = 0.5 * (dpl + np.outer(zl, dtl) + tl * dzl + dpr + np.outer(zr, dtr) + tr * dzr)
    return point, dpoint, (tl, tr)


# -- the reference robot as a generalized head ------------------------------------------------


@dataclass(frozen=True)
class ReferenceHead:
    """The reference robot of ``docs/robot.md``: a :class:`GeneralizedHead` (Fick, neck elevation).

    Attributes
    ----------
    head : GeneralizedHead
        The generalized model: pan = neck pan, neck elevation = -neck tilt, vergence = eye
        pan, Fick elevation = -eye tilt, optical offsets from the hand-eye transforms.
    B2base : ndarray, shape (4, 4)
        The generalized base frame B (paper style, at the neck centre) in base_link.
    """

    head: GeneralizedHead
    B2base: np.ndarray

    def state_from_head_joints(self, q, base_yaw=0.0):
        """The :class:`HeadState` of head joints ``q`` (6,) (rad, HEAD_JOINTS order).

        The base yaw turns about the same vertical line as the neck pan, so it adds to the pan.
        """
        q = np.asarray(q, dtype=float)
        if q.shape != (6,):
            raise ValueError(f'q must have shape (6,) in HEAD_JOINTS order, got {q.shape}')
        return self.head.home().replace(
            pan=q[0] + base_yaw, neck_elevation=-q[1], vergence_left=q[2],
            elevation_left=-q[3], vergence_right=q[4], elevation_right=-q[5])

    def head_joints_from_state(self, state, base_yaw=0.0):
        """Head joints (6,) (rad, HEAD_JOINTS order) of a :class:`HeadState`."""
        return np.array([state.pan - base_yaw, -state.neck_elevation, state.vergence_left,
                         -state.elevation_left, state.vergence_right,
                         -state.elevation_right])

    def camera_poses(self, q, base_yaw=0.0):
        """``(left_camera2base, right_camera2base)``: ROS optical frames (4 x 4) in base_link."""
        OL, OR = self.head.optical_frames(self.state_from_head_joints(q, base_yaw))
        return (self.B2base @ OL @ HEADSTYLE_OPTICAL_TO_ROS_OPTICAL,
                self.B2base @ OR @ HEADSTYLE_OPTICAL_TO_ROS_OPTICAL)

    def to_base(self, point_B):
        """A point (3,) given in B, in base_link (m)."""
        return self.B2base[:3, :3] @ np.asarray(point_B, dtype=float) + self.B2base[:3, 3]

    def to_B(self, point_base):
        """A base_link point (3,), in B (m)."""
        return self.B2base[:3, :3].T @ (np.asarray(point_base, dtype=float) - self.B2base[:3, 3])


def reference_head(description=None):
    """Build the reference robot as a generalized head from the robot description.

    Raises ``ValueError`` naming what does not fit when the description is not of this form
    (vertical pan axes, horizontal tilt axes, symmetric eyes, no lateral neck-tilt offset).
    """
    d = description if description is not None else load_description()
    j = d.joints

    def need(cond, text):
        if not cond:
            raise ValueError(f'description is not a generalized-head configuration: {text}')

    for name in HEAD_JOINTS:
        need(tuple(j[name].rpy) == (0.0, 0.0, 0.0), f'{name} has a non-zero origin rpy')
        axis = (0.0, 0.0, 1.0) if name.endswith('pan') else (0.0, 1.0, 0.0)
        need(tuple(j[name].axis) == axis, f'{name} axis must be {axis}')
    need(j['neck_tilt'].xyz[1] == 0.0, 'the neck tilt axis must cross the pan axis')
    left, right = j['left_eye_pan'].xyz, j['right_eye_pan'].xyz
    need(left[1] > 0.0 and right[1] == -left[1] and left[0] == right[0] and left[2] == right[2],
         'the eye modules must sit symmetrically about the neck')
    for side in SIDES:
        need(tuple(j[f'{side}_eye_tilt'].xyz) == (0.0, 0.0, 0.0),
             f'{side}_eye_tilt must sit on its pan axis')
    # Paper-style axes (x left, y up, z forward) as columns in REP-103.
    M = REP103_TO_HEADSTYLE.T
    A = transform_from(M, np.zeros(3))
    tilt = j['neck_tilt'].xyz
    optical = {}
    for side in SIDES:
        c = d.cameras[side]
        he = transform_from_xyz_rpy(c.xyz, c.rpy)
        optical[side] = invert_transform(A) @ he @ HEADSTYLE_OPTICAL_TO_ROS_OPTICAL
    limits = {
        'pan': (j['neck_pan'].lower, j['neck_pan'].upper),
        'neck_elevation': (-j['neck_tilt'].upper, -j['neck_tilt'].lower),
    }
    for side in SIDES:
        limits[f'vergence_{side}'] = (j[f'{side}_eye_pan'].lower, j[f'{side}_eye_pan'].upper)
        limits[f'elevation_{side}'] = (-j[f'{side}_eye_tilt'].upper,
                                       -j[f'{side}_eye_tilt'].lower)
    head = GeneralizedHead(configuration=FICK, elevation='independent',
                           half_baseline=float(left[1]), y_cso=float(tilt[2]),
                           z_cso=float(tilt[0]), y_vo=float(left[2]), z_vo=float(left[0]),
                           optical_offsets=optical, limits=limits)
    B2base = transform_from(M, j['neck_pan'].xyz)
    return ReferenceHead(head=head, B2base=B2base)


# Keep dataclass field order and JOINTS in step.
assert tuple(f.name for f in fields(HeadState)) == JOINTS
