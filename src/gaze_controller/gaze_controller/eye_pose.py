"""Eye policies: where both eyes should look for a target given in the head frame.

* ``symmetric``: paper 002's optimal observation pose (``docs/gaze_math.md`` A.6). Both eyes take
  the same pan and the same tilt (the calibrated relative pose of the cameras is kept) so that the
  target's image offsets from the image centres are symmetric, du_l = -du_r and dv_l = -dv_r. With
  one angle fixed, the optical-frame coordinates are linear in (cos, sin) of the other, so each
  condition is a conic on the unit circle, i.e. a quartic in sin(angle). Tilt is solved first with
  the pan pointing from the middle of the eye modules at the target, then pan with that tilt,
  alternating until both hold, each root continued from the previous pass. Roots behind a camera or
  spurious (from squaring) are dropped; the remaining root with the smallest residual wins (ties:
  the one nearest the reference angle). The passes search the eyes' whole front hemisphere; the
  joint ranges apply to the converged pose: a pose outside them means the eyes cannot reach it (the
  head must help), and the best effort holds the angle that is out at its limit while meeting the
  other condition.
* ``verge``: each eye's optical axis through the target (the principal point on the target):
  ``HeadModel.verge_eyes``' closed form, in the paper's frames.

All angles here are paper angles (camera style, pan positive to the right, tilt positive
down, rad); ``geometry.HeadGeometry`` converts from and to URDF joints. Pure Python/numpy.
"""

from dataclasses import dataclass
import math

import numpy as np

from .geometry import pan_tilt_matrix

__all__ = [
    'EyePose',
    'EYE_POLICIES',
    'conic_quartic',
    'solve_conic_on_circle',
    'symmetric_eye_pose',
    'verge_eye_pose',
    'eye_pose',
]

EYE_POLICIES = ('symmetric', 'verge')

_Z_MIN = 1e-3          # m: a target closer to a camera plane than this counts as behind it
_ACCEPT_PX = 1e-3      # px: a polished root with a larger residual is spurious
# rad: the alternation's search range (both angles): the eyes' front hemisphere, short of 90 deg
_FREE_RANGE = 0.5 * math.pi - 1e-6


@dataclass
class EyePose:
    """Desired eye angles (paper convention, rad) and how well they meet their conditions.

    ``ok`` is False when no valid root exists in the joint ranges (``reason`` says which
    condition failed); the angles are then a best effort (clamped), and the head must help.
    ``residual_u`` / ``residual_v`` are the condition values in px: du_l + du_r and
    dv_l + dv_r for ``symmetric``, the largest |du| and |dv| of both images for ``verge``.
    """

    l_pan: float
    l_tilt: float
    r_pan: float
    r_tilt: float
    ok: bool = True
    residual_u: float = 0.0
    residual_v: float = 0.0
    passes: int = 0
    reason: str = ''

    @property
    def max_abs_pan(self):
        """Largest |pan| of the two eyes (rad)."""
        return max(abs(self.l_pan), abs(self.r_pan))

    @property
    def max_abs_tilt(self):
        """Largest |tilt| of the two eyes (rad)."""
        return max(abs(self.l_tilt), abs(self.r_tilt))


# -- linear forms ------------------------------------------------------------------------------
# A linear form is a triple (k_c, k_s, k_1): the value k_c cos(a) + k_s sin(a) + k_1.

def _mat_vec(G, v):
    return (G[0][0] * v[0] + G[0][1] * v[1] + G[0][2] * v[2],
            G[1][0] * v[0] + G[1][1] * v[1] + G[1][2] * v[2],
            G[2][0] * v[0] + G[2][1] * v[1] + G[2][2] * v[2])


def _camera_forms(geom, side, p_head, pan, tilt, solve_for):
    """Optical-frame (X, Y, Z) of the target as linear forms in the ``solve_for`` angle.

    The other angle is held at its given value. Returns three linear forms.
    """
    m = geom.module[side]
    d = (p_head[0] - m[0], p_head[1] - m[1], p_head[2] - m[2])
    ph = geom.hand_eye_p[side]
    G = geom.hand_eye_G[side]
    if solve_for == 'tilt':
        cp, sp = math.cos(pan), math.sin(pan)
        w = (cp * d[0] - sp * d[2], d[1], sp * d[0] + cp * d[2])  # R_p(pan)^T d
        # R_t(t)^T w = cos t (0, w_y, w_z) + sin t (0, -w_z, w_y) + (w_x, 0, 0)
        U = _mat_vec(G, (0.0, w[1], w[2]))
        V = _mat_vec(G, (0.0, -w[2], w[1]))
        W = _mat_vec(G, (w[0] - ph[0], -ph[1], -ph[2]))
    else:
        ct, st = math.cos(tilt), math.sin(tilt)

        def rt(v):  # R_t(tilt)^T v
            return (v[0], ct * v[1] - st * v[2], st * v[1] + ct * v[2])

        # R_p(p)^T d = cos p (d_x, 0, d_z) + sin p (-d_z, 0, d_x) + (0, d_y, 0)
        U = _mat_vec(G, rt((d[0], 0.0, d[2])))
        V = _mat_vec(G, rt((-d[2], 0.0, d[0])))
        r = rt((0.0, d[1], 0.0))
        W = _mat_vec(G, (r[0] - ph[0], r[1] - ph[1], r[2] - ph[2]))
    return tuple((U[i], V[i], W[i]) for i in range(3))


def _condition_forms(geom, p_head, pan, tilt, solve_for, axis):
    """(n_l, z_l, n_r, z_r): numerators f X + o Z (axis 0 = u, 1 = v) and depths, per side."""
    out = []
    for side in ('left', 'right'):
        X, Y, Z = _camera_forms(geom, side, p_head, pan, tilt, solve_for)
        f = geom.f[side][axis]
        o = geom.offset[side][axis]
        N = X if axis == 0 else Y
        out.append((f * N[0] + o * Z[0], f * N[1] + o * Z[1], f * N[2] + o * Z[2]))
        out.append(Z)
    return tuple(out)


def _form(k, c, s):
    return k[0] * c + k[1] * s + k[2]


def _dform(k, c, s):
    return -k[0] * s + k[1] * c


def _symmetric_residual(forms, a):
    """du_l + du_r (or dv_l + dv_r) in px at angle ``a``, its derivative, and the depths."""
    nl, zl, nr, zr = forms
    c, s = math.cos(a), math.sin(a)
    Zl, Zr = _form(zl, c, s), _form(zr, c, s)
    Nl, Nr = _form(nl, c, s), _form(nr, c, s)
    if Zl <= _Z_MIN or Zr <= _Z_MIN:
        return math.inf, 0.0, Zl, Zr
    g = Nl / Zl + Nr / Zr
    dg = ((_dform(nl, c, s) * Zl - Nl * _dform(zl, c, s)) / (Zl * Zl)
          + (_dform(nr, c, s) * Zr - Nr * _dform(zr, c, s)) / (Zr * Zr))
    return g, dg, Zl, Zr


def _conic(forms):
    """Coefficients (A, B, C, D, E, F) of n_l z_r + n_r z_l = 0 in (cos, sin)."""
    nl, zl, nr, zr = forms
    coeffs = [0.0] * 6
    for n, z in ((nl, zr), (nr, zl)):
        coeffs[0] += n[0] * z[0]
        coeffs[1] += n[0] * z[1] + n[1] * z[0]
        coeffs[2] += n[1] * z[1]
        coeffs[3] += n[0] * z[2] + n[2] * z[0]
        coeffs[4] += n[1] * z[2] + n[2] * z[1]
        coeffs[5] += n[2] * z[2]
    return coeffs


def _horner(poly, x):
    v = 0.0
    for k in poly:
        v = v * x + k
    return v


def _cubic_real_roots(a, b, c, d):
    """Real roots of a x^3 + b x^2 + c x + d (any degree down to 1), unsorted."""
    if abs(a) < 1e-14 * max(abs(b), abs(c), abs(d), 1e-300):
        if abs(b) < 1e-14 * max(abs(c), abs(d), 1e-300):
            return [-d / c] if c != 0.0 else []
        disc = c * c - 4.0 * b * d
        if disc < 0.0:
            return []
        r = math.sqrt(disc)
        q = -0.5 * (c + math.copysign(r, c))
        out = [q / b]
        if q != 0.0:
            out.append(d / q)
        return out
    b, c, d = b / a, c / a, d / a
    # Depressed cubic t^3 + p t + q with x = t - b/3.
    p = c - b * b / 3.0
    q = 2.0 * b ** 3 / 27.0 - b * c / 3.0 + d
    shift = -b / 3.0
    disc = q * q / 4.0 + p ** 3 / 27.0
    if disc > 0.0:
        r = math.sqrt(disc)
        u = -q / 2.0 + r
        v = -q / 2.0 - r
        return [math.copysign(abs(u) ** (1.0 / 3.0), u)
                + math.copysign(abs(v) ** (1.0 / 3.0), v) + shift]
    if p == 0.0:
        return [shift]
    m = 2.0 * math.sqrt(-p / 3.0)
    arg = max(-1.0, min(1.0, 3.0 * q / (p * m)))
    phi = math.acos(arg) / 3.0
    return [m * math.cos(phi - 2.0 * math.pi * k / 3.0) + shift for k in range(3)]


def _real_roots_in(poly, lo, hi):
    """Real roots of a quartic (coefficients highest first) inside [lo, hi].

    The derivative's real roots split the interval into monotone pieces; a piece whose ends
    differ in sign holds one root, found by Newton steps safeguarded by bisection.
    """
    a4, a3, a2, a1, a0 = poly
    cuts = [x for x in _cubic_real_roots(4.0 * a4, 3.0 * a3, 2.0 * a2, a1) if lo < x < hi]
    edges = [lo] + sorted(cuts) + [hi]
    dpoly = (4.0 * a4, 3.0 * a3, 2.0 * a2, a1)
    roots = []
    # A root where the quartic only touches zero (a double root: e.g. a tilt of 0 and its
    # mirror at 180 deg share sin = 0) has no sign change; take critical points near zero.
    for x in cuts:
        if abs(_horner(poly, x)) <= 1e-10:
            roots.append(x)
    f_left = _horner(poly, lo)
    for i in range(len(edges) - 1):
        x0, x1 = edges[i], edges[i + 1]
        f0, f1 = f_left, _horner(poly, x1)
        f_left = f1
        if f0 == 0.0:
            roots.append(x0)
            continue
        if f0 * f1 > 0.0:
            continue
        # Newton from the secant point, kept inside the shrinking bracket [x0, x1].
        x = x0 - f0 * (x1 - x0) / (f1 - f0)
        for _ in range(40):
            fx = _horner(poly, x)
            if abs(fx) <= 1e-15:
                break
            if (fx < 0.0) == (f0 < 0.0):
                x0, f0 = x, fx
            else:
                x1 = x
            d = _horner(dpoly, x)
            xn = x - fx / d if d != 0.0 else x0 - 1.0
            if not x0 < xn < x1:
                xn = 0.5 * (x0 + x1)
            if abs(xn - x) <= 1e-15:
                x = xn
                break
            x = xn
        roots.append(x)
    if _horner(poly, hi) == 0.0:
        roots.append(hi)
    return roots


def conic_quartic(A, B, C, D, E, F):
    """The quartic (a4, a3, a2, a1, a0) in s = sin(a) of the conic of ``docs/gaze_math.md`` A.6.

    From A c^2 + B c s + C s^2 + D c + E s + F = 0 with c^2 = 1 - s^2:
    c (B s + D) = -((C - A) s^2 + E s + A + F), squared.
    """
    amc = A - C
    apf = A + F
    return (amc * amc + B * B, 2.0 * (B * D - E * amc), E * E + D * D - B * B - 2.0 * amc * apf,
            2.0 * (E * apf - B * D), apf * apf - D * D)


def solve_conic_on_circle(A, B, C, D, E, F, angle_range=(-math.pi, math.pi)):
    """Angles a (rad) in ``angle_range`` with A c^2 + B c s + C s^2 + D c + E s + F = 0.

    c = cos a, s = sin a. Solves the quartic of :func:`conic_quartic` for its real roots s
    (restricted to sin(range) when the range lies inside (-pi/2, pi/2)) and, for each, keeps the
    cosine sign that satisfies the unsquared conic best (both when they tie). Spurious roots
    (from squaring) are filtered later by the caller's residual.
    """
    poly = conic_quartic(A, B, C, D, E, F)
    scale = max(abs(v) for v in poly)
    if scale == 0.0 or not math.isfinite(scale):
        return []
    poly = tuple(v / scale for v in poly)
    lo, hi = angle_range
    if -0.5 * math.pi < lo and hi < 0.5 * math.pi:
        s_lo, s_hi, signs = math.sin(lo) - 1e-9, math.sin(hi) + 1e-9, (1.0,)
    else:
        s_lo, s_hi, signs = -1.0, 1.0, (1.0, -1.0)
    out = []
    for s in _real_roots_in(poly, max(-1.0, s_lo), min(1.0, s_hi)):
        c0 = math.sqrt(max(0.0, 1.0 - s * s))
        best = None
        for c in (c0 * sg for sg in signs):
            res = abs(A * c * c + B * c * s + C * s * s + D * c + E * s + F)
            if best is None or res < best[0] - 1e-12:
                best = (res, [c])
            elif abs(res - best[0]) <= 1e-12:
                best[1].append(c)
        for c in best[1]:
            out.append(math.atan2(s, c))
    return out


def _solve_symmetric_angle(forms, lo, hi, ref):
    """Best root (angle, residual px) of one symmetric condition inside [lo, hi], or None."""
    best = None
    for a in solve_conic_on_circle(*_conic(forms), angle_range=(lo, hi)):
        g, dg, _, _ = _symmetric_residual(forms, a)
        # Newton polish on the pixel condition itself removes the quartic's round-off (and
        # the inexact position of a double root).
        for _ in range(4):
            if not math.isfinite(g) or abs(g) <= 1e-10 or dg == 0.0:
                break
            a -= g / dg
            g, dg, _, _ = _symmetric_residual(forms, a)
        if not (lo - 1e-12 <= a <= hi + 1e-12):
            continue
        if not math.isfinite(g) or abs(g) > _ACCEPT_PX:
            continue
        key = (abs(g) > 1e-9, abs(g) if abs(g) > 1e-9 else 0.0, abs(a - ref))
        if best is None or key < best[0]:
            best = (key, min(hi, max(lo, a)), g)
    if best is None:
        return None
    return best[1], best[2]


def _continue_root(forms, lo, hi, a_prev):
    """The quartic's root next to ``a_prev`` (Newton from sin(a_prev)), or None.

    Later refinement passes move each angle only a little, so continuing the previous pass's
    root is enough; a failed continuation falls back to the full root selection.
    """
    poly = conic_quartic(*_conic(forms))
    scale = max(abs(v) for v in poly)
    if scale == 0.0 or not math.isfinite(scale):
        return None
    poly = tuple(v / scale for v in poly)
    dpoly = (4.0 * poly[0], 3.0 * poly[1], 2.0 * poly[2], poly[3])
    x = math.sin(a_prev)
    for _ in range(6):
        d = _horner(dpoly, x)
        if d == 0.0:
            return None
        step = _horner(poly, x) / d
        x -= step
        if abs(step) <= 1e-15:
            break
    if not -1.0 <= x <= 1.0:
        return None
    a = math.atan2(x, math.copysign(math.sqrt(1.0 - x * x), math.cos(a_prev)))
    g, dg, _, _ = _symmetric_residual(forms, a)
    if math.isfinite(g) and abs(g) > 1e-10 and dg != 0.0:
        a -= g / dg
        g = _symmetric_residual(forms, a)[0]
    if not (lo - 1e-12 <= a <= hi + 1e-12) or not math.isfinite(g) or abs(g) > _ACCEPT_PX:
        return None
    return min(hi, max(lo, a)), g


def _symmetric_angle(forms, lo, hi, ref, a_prev):
    if a_prev is not None:
        sol = _continue_root(forms, lo, hi, a_prev)
        if sol is not None:
            return sol
    return _solve_symmetric_angle(forms, lo, hi, ref)


def symmetric_eye_pose(geom, p_head, pan_range=None, tilt_range=None, max_passes=8,
                       tol_px=1e-7, pan_ref=0.0, tilt_ref=0.0):
    """Paper 002's optimal observation pose for a head-frame target (camera style, m).

    The alternation of A.6 runs on the eyes' whole front hemisphere (angles within
    ``_FREE_RANGE`` of straight ahead), not on the joint ranges: an intermediate pass sits at
    the other angle's current value, not at the solution, and may need an angle the solution
    does not (with the pan still at 0, a target low and to one side needs more tilt than with
    the pan turned toward it). The joint ranges are checked on the converged pose only.

    Parameters
    ----------
    geom : HeadGeometry
    p_head : sequence of 3 floats
        Target in the head frame H (m, camera style).
    pan_range, tilt_range : (lo, hi), optional
        Allowed common pan / tilt (paper angles, rad); default the joint ranges.
    max_passes : int
        Tilt-then-pan refinement passes at most (A.6: six converge on a 25 mm hand-eye rig);
        a pose not converged by then is finished by Newton steps on both conditions at once.
    tol_px : float
        Stop when both |du_l + du_r| and |dv_l + dv_r| are below this (px).
    pan_ref, tilt_ref : float
        Reference angles (rad) that break ties between equally good roots.

    Returns
    -------
    EyePose
        ``ok`` False when the pose needs an angle outside its range (``reason`` names the
        angle) or does not exist; the angles are then the constrained best effort of
        :func:`_best_effort`.
    """
    pan_lo, pan_hi = pan_range or geom.eye_pan_range
    tilt_lo, tilt_hi = tilt_range or geom.eye_tilt_range
    p_head = (float(p_head[0]), float(p_head[1]), float(p_head[2]))
    free_lo, free_hi = -_FREE_RANGE, _FREE_RANGE
    # Start from the direction of the target seen from between the eye modules (the pose
    # without hand-eye offsets and with a far target): the first tilt pass sits near the
    # solution's pan instead of at 0, and both first roots are continued from there (the full
    # root selection only if that fails).
    ml, mr = geom.module['left'], geom.module['right']
    guess = _direction_angles([p_head[i] - 0.5 * (ml[i] + mr[i]) for i in range(3)])
    prev_pan, prev_tilt = (min(free_hi, max(free_lo, a)) for a in guess)
    pan, tilt = prev_pan, tilt_ref
    res_u = res_v = math.inf
    converged = False
    k = 0
    for k in range(1, max_passes + 1):
        forms_v = _condition_forms(geom, p_head, pan, tilt, 'tilt', 1)
        tilt_sol = _symmetric_angle(forms_v, free_lo, free_hi, tilt_ref, prev_tilt)
        if tilt_sol is None:
            break
        tilt = tilt_sol[0]
        forms_u = _condition_forms(geom, p_head, pan, tilt, 'pan', 0)
        pan_sol = _symmetric_angle(forms_u, free_lo, free_hi, pan if k == 1 else pan_ref,
                                   prev_pan)
        if pan_sol is None:
            break
        pan, res_u = pan_sol
        res_v = _symmetric_residual(_condition_forms(geom, p_head, pan, tilt, 'tilt', 1),
                                    tilt)[0]
        if abs(res_v) <= tol_px and abs(res_u) <= tol_px:
            converged = True
            break
        prev_pan, prev_tilt = pan, tilt
    if not converged and math.isfinite(res_u) and math.isfinite(res_v):
        pan, tilt, res_u, res_v = _newton_both(geom, p_head, pan, tilt)
        converged = max(abs(res_u), abs(res_v)) <= _ACCEPT_PX
    if not converged:
        return _best_effort(geom, p_head, 'no symmetric pose in front of both cameras', k,
                            pan_range, tilt_range)
    outside = []
    if not tilt_lo - 1e-12 <= tilt <= tilt_hi + 1e-12:
        outside.append(f'tilt {tilt:.4f} rad outside [{tilt_lo:.4f}, {tilt_hi:.4f}]')
    if not pan_lo - 1e-12 <= pan <= pan_hi + 1e-12:
        outside.append(f'pan {pan:.4f} rad outside [{pan_lo:.4f}, {pan_hi:.4f}]')
    if outside:
        return _best_effort(geom, p_head, 'no root in range: ' + '; '.join(outside), k,
                            pan_range, tilt_range, pan, tilt)
    pan = min(pan_hi, max(pan_lo, pan))
    tilt = min(tilt_hi, max(tilt_lo, tilt))
    return EyePose(pan, tilt, pan, tilt, True, res_u, res_v, k)


def _symmetric_offsets(geom, p_head, pan, tilt):
    """(du_l + du_r, dv_l + dv_r) (px) with both eyes at (pan, tilt); NaN behind a camera."""
    (dul, dvl), (dur, dvr) = geom.offsets(p_head, pan, tilt, pan, tilt)
    return dul + dur, dvl + dvr


def _newton_both(geom, p_head, pan, tilt, steps=8, h=1e-7):
    """Newton steps (finite-difference Jacobian) on both symmetric conditions at once.

    Returns (pan, tilt, residual_u, residual_v) (rad, px): the last iterate. Used when the
    alternation did not converge in its passes (strongly coupled angles).
    """
    gu, gv = _symmetric_offsets(geom, p_head, pan, tilt)
    for _ in range(steps):
        if not (math.isfinite(gu) and math.isfinite(gv)):
            break
        if max(abs(gu), abs(gv)) <= 1e-10:
            break
        up, vp = _symmetric_offsets(geom, p_head, pan + h, tilt)
        ut, vt = _symmetric_offsets(geom, p_head, pan, tilt + h)
        a, b = (up - gu) / h, (ut - gu) / h
        c, d = (vp - gv) / h, (vt - gv) / h
        det = a * d - b * c
        if not math.isfinite(det) or det == 0.0:
            break
        pan -= (d * gu - b * gv) / det
        tilt -= (a * gv - c * gu) / det
        if abs(pan) >= _FREE_RANGE or abs(tilt) >= _FREE_RANGE:
            break
        gu, gv = _symmetric_offsets(geom, p_head, pan, tilt)
    return pan, tilt, gu, gv


def _direction_angles(p):
    """Paper pan and tilt (rad) that point a frame's +Z along vector p."""
    return math.atan2(p[0], p[2]), math.atan2(p[1], math.hypot(p[0], p[2]))


def _best_effort(geom, p_head, reason, passes, pan_range, tilt_range, pan=None, tilt=None):
    """The pose nearest to the conditions inside the ranges: used when no root is in range.

    With the unconstrained solution (``pan``, ``tilt``) known, each angle outside its range is
    held at its limit and the other one solved for its own condition within its range (one
    angle at a limit leaves the other condition solvable); without it, the clamped direction
    from the middle of the eye modules.
    """
    pan_lo, pan_hi = pan_range or geom.eye_pan_range
    tilt_lo, tilt_hi = tilt_range or geom.eye_tilt_range
    if pan is None or tilt is None:
        ml, mr = geom.module['left'], geom.module['right']
        mid = [0.5 * (ml[i] + mr[i]) for i in range(3)]
        pan, tilt = _direction_angles([p_head[i] - mid[i] for i in range(3)])
        pan = min(pan_hi, max(pan_lo, pan))
        tilt = min(tilt_hi, max(tilt_lo, tilt))
    else:
        tilt_out = not tilt_lo <= tilt <= tilt_hi
        pan_out = not pan_lo <= pan <= pan_hi
        pan = min(pan_hi, max(pan_lo, pan))
        tilt = min(tilt_hi, max(tilt_lo, tilt))
        if tilt_out and not pan_out:
            sol = _solve_symmetric_angle(_condition_forms(geom, p_head, pan, tilt, 'pan', 0),
                                         pan_lo, pan_hi, pan)
            pan = sol[0] if sol is not None else pan
        elif pan_out and not tilt_out:
            sol = _solve_symmetric_angle(_condition_forms(geom, p_head, pan, tilt, 'tilt', 1),
                                         tilt_lo, tilt_hi, tilt)
            tilt = sol[0] if sol is not None else tilt
    (dul, dvl), (dur, dvr) = geom.offsets(p_head, pan, tilt, pan, tilt)
    return EyePose(pan, tilt, pan, tilt, False, dul + dur, dvl + dvr, passes, reason)


def verge_eye_pose(geom, p_head, head_pan=0.0, head_tilt=0.0):
    """Both eyes centred on a head-frame target (camera style, m), head at paper angles (rad).

    The closed form is ``HeadModel.verge_eyes`` (each optical axis through the target, any
    hand-eye offset); this wraps it in the paper's frames. Unreachable poses come back clamped
    into the ranges with ``ok`` False and the limit named in ``reason``.
    """
    R = pan_tilt_matrix(head_pan, head_tilt)
    p_robot = R @ np.asarray(p_head, dtype=float)
    q_neck = geom.joints_from_paper(head_pan, head_tilt, 0.0, 0.0, 0.0, 0.0)[:2]
    sol = geom.model.verge_eyes(geom.base_from_robot(p_robot), float(q_neck[0]),
                                float(q_neck[1]))
    q = sol.q if sol.reachable else sol.q_nearest
    if q is None:
        ml, mr = geom.module['left'], geom.module['right']
        pan, tilt = _direction_angles([p_head[i] - 0.5 * (ml[i] + mr[i]) for i in range(3)])
        lo, hi = geom.eye_pan_range
        tlo, thi = geom.eye_tilt_range
        pan, tilt = min(hi, max(lo, pan)), min(thi, max(tlo, tilt))
        angles = (pan, tilt, pan, tilt)
    else:
        angles = geom.paper_from_joints(q)[2:]
    lp, lt, rp, rt = angles
    (dul, dvl), (dur, dvr) = geom.offsets(p_head, lp, lt, rp, rt)
    return EyePose(lp, lt, rp, rt, bool(sol.reachable), max(abs(dul), abs(dur)),
                   max(abs(dvl), abs(dvr)), 1, sol.reason)


def eye_pose(policy, geom, p_head, **kwargs):
    """Dispatch to ``symmetric_eye_pose`` or ``verge_eye_pose`` by policy name."""
    if policy == 'symmetric':
        return symmetric_eye_pose(geom, p_head, **kwargs)
    if policy == 'verge':
        return verge_eye_pose(geom, p_head, **kwargs)
    raise ValueError(f'unknown eye policy {policy!r}; choose one of {list(EYE_POLICIES)}')
