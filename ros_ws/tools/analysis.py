"""The demo's figures from a recorded run: pixel errors, settle time, travel, stop distance,
3D error of ``target/point``. Pure numpy (messages in, arrays and numbers out; no rclpy).

Time axis: simulated seconds (header stamps). Messages without a usable stamp are placed on
the sim clock through the recorded ``clock`` (receive time -> sim time).

Definitions (see :func:`summarize`):

* pixel error: the target's TRUE pixel in each rendered image (ground-truth poses and the
  joint angles of the image's instant) against the desired pixel of the eye policy
  (:func:`tools.groundtruth.image_errors`): the image centre for ``verge``; for ``symmetric``
  the symmetric pair (du_l = -du_r, dv_l = -dv_r) with the same disparity.
* statistics cover the run from the first acquisition on (error within ``acquire_band`` px
  for ``hold`` s), so the initial saccade does not count;
* settle time: from the scenario start (or each target jump of ``step``) until the error of
  both images stays within ``settle_band`` px for ``hold`` s;
* travel: summed absolute motion (eyes: the four eye joints; head: neck pan + tilt; base:
  rotation and path length from ``sim/robot_pose``);
* stop distance (approach): the target's forward distance (x in base_link) once the base stood
  still at the end;
* 3D error: ``target/point`` against the true target in base_link at the same stamp.
"""

from dataclasses import dataclass, field

import numpy as np

from .groundtruth import base_from_world, image_errors, in_image, pixels_of_point

__all__ = ['RunData', 'build_run', 'summarize', 'format_summary', 'interp', 'settle_time',
           'target_jumps', 'stats', 'HEAD_JOINTS', 'WHEEL_JOINTS', 'RECORDED_FOR_ANALYSIS']

HEAD_JOINTS = ['neck_pan', 'neck_tilt', 'left_eye_pan', 'left_eye_tilt', 'right_eye_pan',
               'right_eye_tilt']
WHEEL_JOINTS = ['left_wheel', 'right_wheel']

#: The topics :func:`build_run` reads (images are not needed: their camera_info has the stamps).
RECORDED_FOR_ANALYSIS = [
    '/clock', '/joint_states', '/sim/target_pose', '/sim/robot_pose', '/target/point',
    '/target/left_pixel', '/target/right_pixel', '/head_controller/joint_trajectory',
    '/wheel_controller/joint_trajectory', '/gaze/desired_pose', '/base_driver/goal',
    '/gaze/status', '/stereo/left/camera_info', '/odom']


def _stamp(msg):
    s = msg.header.stamp
    return s.sec + 1e-9 * s.nanosec


def interp(t_query, t, values):
    """Linear interpolation of ``values`` (N,) or (N, k) sampled at ``t`` (N,) at ``t_query``.
    NaN outside the sampled span (no extrapolation)."""
    t_query = np.asarray(t_query, dtype=float)
    t = np.asarray(t, dtype=float)
    values = np.asarray(values, dtype=float)
    if len(t) == 0:
        shape = (len(t_query),) + values.shape[1:]
        return np.full(shape, np.nan)
    order = np.argsort(t, kind='stable')
    t, values = t[order], values[order]
    outside = (t_query < t[0] - 1e-9) | (t_query > t[-1] + 1e-9)
    if values.ndim == 1:
        out = np.interp(t_query, t, values)
    else:
        out = np.stack([np.interp(t_query, t, values[:, k]) for k in range(values.shape[1])],
                       axis=1)
    out[outside] = np.nan
    return out


def stats(values):
    """``{'median', 'p95', 'max', 'n'}`` of the absolute finite values (NaN if none)."""
    v = np.abs(np.asarray(values, dtype=float))
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {'median': float('nan'), 'p95': float('nan'), 'max': float('nan'), 'n': 0}
    return {'median': float(np.median(v)), 'p95': float(np.percentile(v, 95)),
            'max': float(v.max()), 'n': int(v.size)}


def settle_time(t, error, t0, band, hold, t_end=None):
    """Seconds from ``t0`` until ``error`` (N,) stays within ``band`` for ``hold`` s (before
    ``t_end``); None if it never does. NaN errors count as outside the band."""
    t = np.asarray(t, dtype=float)
    err = np.asarray(error, dtype=float)
    t_end = np.inf if t_end is None else t_end
    ok = np.isfinite(err) & (np.abs(err) <= band)
    sel = (t >= t0) & (t < t_end)
    idx = np.flatnonzero(sel)
    for k, i in enumerate(idx):
        if not ok[i]:
            continue
        window = idx[k:]
        window = window[t[window] <= t[i] + hold]
        if t[window[-1]] < t[i] + hold - 1.5 * _period(t):
            return None   # not enough samples left to prove the hold
        if np.all(ok[window]):
            return float(t[i] - t0)
    return None


def _period(t):
    d = np.diff(t)
    d = d[d > 0]
    return float(np.median(d)) if d.size else 0.0


def target_jumps(t, p_world, threshold=0.05):
    """Times (s) at which the target jumps by more than ``threshold`` m between two samples."""
    p = np.asarray(p_world, dtype=float)
    if len(p) < 2:
        return []
    step = np.linalg.norm(np.diff(p, axis=0), axis=1)
    return [float(t[i + 1]) for i in np.flatnonzero(step > threshold)]


@dataclass
class RunData:
    """Time series of one run (sim time, s), built by :func:`build_run`."""

    scenario: str = 'orbit'
    policy: str = 'symmetric'
    t_start: float = None
    t_end: float = None
    width: int = 400
    height: int = 300
    centre: tuple = (199.5, 149.5)
    t_js: np.ndarray = None
    q_head: np.ndarray = None
    q_wheel: np.ndarray = None
    t_target: np.ndarray = None
    target_world: np.ndarray = None
    t_robot: np.ndarray = None
    robot_xyz: np.ndarray = None
    robot_yaw: np.ndarray = None
    t_point: np.ndarray = None
    point: np.ndarray = None
    t_lpix: np.ndarray = None
    lpix: np.ndarray = None
    t_rpix: np.ndarray = None
    rpix: np.ndarray = None
    t_cmd: np.ndarray = None
    q_cmd: np.ndarray = None
    t_des: np.ndarray = None
    q_des: np.ndarray = None
    base_des: np.ndarray = None
    t_wcmd: np.ndarray = None
    wheel_cmd: np.ndarray = None
    t_goal: np.ndarray = None
    goal: np.ndarray = None
    t_images: np.ndarray = None
    status: list = field(default_factory=list)


def _empty(k=None):
    return np.zeros((0,) if k is None else (0, k))


def build_run(messages, scenario='orbit', policy='symmetric', t_start=None, t_end=None,
              width=400, height=300, centre=(199.5, 149.5)):
    """:class:`RunData` from ``(topic, message, log_time_ns)`` tuples (any order)."""
    by_topic = {}
    for topic, msg, log_ns in messages:
        by_topic.setdefault(topic if topic.startswith('/') else '/' + topic, []).append(
            (msg, log_ns))
    clock = sorted((m.clock.sec + 1e-9 * m.clock.nanosec, ns * 1e-9)
                   for m, ns in by_topic.get('/clock', []))
    clock_sim = np.array([c[0] for c in clock])
    clock_wall = np.array([c[1] for c in clock])

    def sim_time(msg, log_ns):
        t = _stamp(msg) if hasattr(msg, 'header') else 0.0
        if t > 0.0 or len(clock_sim) == 0:
            return t
        return float(np.interp(log_ns * 1e-9, clock_wall, clock_sim))

    run = RunData(scenario=scenario, policy=policy, t_start=t_start, t_end=t_end,
                  width=width, height=height, centre=tuple(centre))

    def series(topic, extract, k):
        rows, times = [], []
        for msg, ns in by_topic.get(topic, []):
            try:
                row = extract(msg)
            except (KeyError, IndexError, ValueError):
                continue   # a malformed message (for example a garbage test's) is skipped
            if row is None:
                continue
            rows.append(row)
            times.append(sim_time(msg, ns))
        if not rows:
            return _empty(), _empty(k)
        t = np.array(times)
        v = np.array(rows, dtype=float)
        order = np.argsort(t, kind='stable')
        return t[order], v[order]

    def joints(msg):
        if len(msg.position) != len(msg.name):
            return None
        index = {n: i for i, n in enumerate(msg.name)}
        if not all(n in index for n in HEAD_JOINTS + WHEEL_JOINTS):
            return None
        return [msg.position[index[n]] for n in HEAD_JOINTS + WHEEL_JOINTS]

    t, v = series('/joint_states', joints, 8)
    run.t_js, run.q_head, run.q_wheel = t, v[:, :6], v[:, 6:]

    def position(msg):
        p = msg.pose.position
        return [p.x, p.y, p.z]

    run.t_target, run.target_world = series('/sim/target_pose', position, 3)

    def pose_xyz_yaw(msg):
        p, q = msg.pose.position, msg.pose.orientation
        yaw = np.arctan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
        return [p.x, p.y, p.z, yaw]

    t, v = series('/sim/robot_pose', pose_xyz_yaw, 4)
    run.t_robot, run.robot_xyz, run.robot_yaw = t, v[:, :3], np.unwrap(v[:, 3])

    def point(msg):
        return [msg.point.x, msg.point.y, msg.point.z]

    run.t_point, run.point = series('/target/point', point, 3)
    t, v = series('/target/left_pixel', point, 3)
    run.t_lpix, run.lpix = t, v[:, :2]
    t, v = series('/target/right_pixel', point, 3)
    run.t_rpix, run.rpix = t, v[:, :2]

    # Head commands may name any subset of the joints: hold the last commanded value of each.
    cmds = []
    for msg, ns in by_topic.get('/head_controller/joint_trajectory', []):
        if not msg.points or len(msg.points[-1].positions) != len(msg.joint_names):
            continue
        cmds.append((sim_time(msg, ns), dict(zip(msg.joint_names, msg.points[-1].positions))))
    cmds.sort(key=lambda c: c[0])
    last = {n: np.nan for n in HEAD_JOINTS}
    rows = []
    for _, named in cmds:
        last.update({n: v for n, v in named.items() if n in last})
        rows.append([last[n] for n in HEAD_JOINTS])
    run.t_cmd = np.array([c[0] for c in cmds])
    run.q_cmd = np.array(rows, dtype=float) if rows else _empty(6)

    def desired(msg):
        index = {n: i for i, n in enumerate(msg.name)}
        q = [msg.position[index[n]] if n in index else np.nan for n in HEAD_JOINTS]
        extra = [msg.position[index[n]] if n in index else np.nan
                 for n in ('base_yaw', 'base_forward')]
        return q + extra

    t, v = series('/gaze/desired_pose', desired, 8)
    run.t_des, run.q_des, run.base_des = t, v[:, :6], v[:, 6:]

    def wheel_cmd(msg):
        named = dict(zip(msg.joint_names, msg.points[-1].positions))
        return [named[n] for n in WHEEL_JOINTS]

    run.t_wcmd, run.wheel_cmd = series('/wheel_controller/joint_trajectory', wheel_cmd, 2)

    def goal(msg):
        q = msg.pose.orientation
        yaw = np.arctan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
        return [yaw, msg.pose.position.x]

    run.t_goal, run.goal = series('/base_driver/goal', goal, 2)

    stamps = sorted(_stamp(m) for m, _ in by_topic.get('/stereo/left/camera_info', []))
    run.t_images = np.unique(np.array(stamps, dtype=float))

    for msg, ns in by_topic.get('/gaze/status', []):
        for st in msg.status:
            run.status.append((sim_time(msg, ns), st.name, st.message,
                               {kv.key: kv.value for kv in st.values}))
    if run.t_start is None:
        candidates = [a[0] for a in (run.t_js, run.t_images) if len(a)]
        run.t_start = float(min(candidates)) if candidates else 0.0
    if run.t_end is None:
        candidates = [a[-1] for a in (run.t_js, run.t_images) if len(a)]
        run.t_end = float(max(candidates)) if candidates else run.t_start
    return run


# -- derived series ----------------------------------------------------------------------------

def image_samples(run):
    """Per image instant: times, true pixels (left, right), errors (N, 4), desired pixels and
    whether the target was inside both images. Uses camera_info stamps (else joint stamps)."""
    t = run.t_images if len(run.t_images) else run.t_js
    t = t[(t >= run.t_start) & (t <= run.t_end)] if len(t) else t
    q = interp(t, run.t_js, run.q_head)
    target = interp(t, run.t_target, run.target_world)
    xyz = interp(t, run.t_robot, run.robot_xyz)
    yaw = interp(t, run.t_robot, run.robot_yaw)
    ok = np.all(np.isfinite(q), axis=1) & np.all(np.isfinite(target), axis=1) & \
        np.all(np.isfinite(xyz), axis=1) & np.isfinite(yaw)
    t, q, target, xyz, yaw = t[ok], q[ok], target[ok], xyz[ok], yaw[ok]
    p_base = base_from_world(target, xyz, yaw) if len(t) else _empty(3)
    left, right = pixels_of_point(q, p_base)
    errors, (des_l, des_r) = image_errors(left, right, run.policy, run.centre)
    visible = in_image(left, run.width, run.height) & in_image(right, run.width, run.height)
    return {'t': t, 'left': left, 'right': right, 'errors': errors, 'desired_left': des_l,
            'desired_right': des_r, 'visible': visible, 'target_base': p_base, 'q': q}


def angles(run, t=None):
    """Paper 002's angle panel (rad, unwrapped) at times ``t`` (default: joint stamps):
    ``T-h`` head to target, ``T-r`` robot to target, ``R-r`` robot rotation since the start,
    ``T-o`` target bearing from the start position."""
    t = run.t_js if t is None else t
    target = interp(t, run.t_target, run.target_world)
    xyz = interp(t, run.t_robot, run.robot_xyz)
    yaw = interp(t, run.t_robot, run.robot_yaw)
    neck = interp(t, run.t_js, run.q_head[:, 0]) if len(run.t_js) else np.full(len(t), np.nan)
    ok = np.all(np.isfinite(target), axis=1) & np.all(np.isfinite(xyz), axis=1)
    p_base = np.full((len(t), 3), np.nan)
    if ok.any():
        p_base[ok] = base_from_world(target[ok], xyz[ok], yaw[ok])
    t_r = np.arctan2(p_base[:, 1], p_base[:, 0])
    origin = run.robot_xyz[0] if len(run.robot_xyz) else np.zeros(3)
    yaw0 = run.robot_yaw[0] if len(run.robot_yaw) else 0.0
    rel = target - origin
    t_o = np.arctan2(rel[:, 1], rel[:, 0]) - yaw0
    return {'t': t, 'T-h': _unwrap_nan(t_r - neck), 'T-r': _unwrap_nan(t_r),
            'R-r': yaw - yaw0, 'T-o': _unwrap_nan(t_o), 'target_base': p_base}


def _unwrap_nan(a):
    a = np.asarray(a, dtype=float).copy()
    ok = np.isfinite(a)
    if ok.any():
        a[ok] = np.unwrap(a[ok])
    return a


def _travel(values):
    v = np.asarray(values, dtype=float)
    if len(v) < 2:
        return 0.0
    d = np.abs(np.diff(v, axis=0))
    return float(np.nansum(d))


# -- the summary -----------------------------------------------------------------------------

def summarize(run, settle_band=None, acquire_band=10.0, hold=0.3):
    """The demo's summary as a dict (see the module docstring for the definitions)."""
    if settle_band is None:
        settle_band = 2.0 if run.scenario in ('static', 'step') else 5.0
    s = image_samples(run)
    t, err = s['t'], s['errors']
    worst = np.full(len(t), np.inf)    # worst pixel error of each pair; inf out of view
    if np.any(s['visible']):
        worst[s['visible']] = np.nanmax(np.abs(err[s['visible']]), axis=1)
    out = {'scenario': run.scenario, 'policy': run.policy,
           'duration_s': float(run.t_end - run.t_start), 'image_samples': int(len(t)),
           'in_view_fraction': float(np.mean(s['visible'])) if len(t) else float('nan'),
           'settle_band_px': settle_band}

    acquire = settle_time(t, worst, run.t_start, acquire_band, hold) if len(t) else None
    t_from = run.t_start + (acquire or 0.0)
    sel = (t >= t_from) & s['visible']
    out['acquired_after_s'] = acquire
    out['pixel_error'] = {name: stats(err[sel, k]) for k, name in enumerate(
        ['left_u', 'left_v', 'right_u', 'right_v'])} if len(t) else {}

    # settle time of the eyes: from the start, or from each jump of the target (step)
    jumps = target_jumps(run.t_target, run.target_world) if run.scenario == 'step' else []
    jumps = [j for j in jumps if run.t_start < j < run.t_end]
    starts = [run.t_start] + jumps
    settles = []
    for k, t0 in enumerate(starts):
        t_end = starts[k + 1] if k + 1 < len(starts) else None
        settles.append(settle_time(t, worst, t0, settle_band, hold, t_end) if len(t) else None)
    out['settle_time_s'] = settles[0]
    if jumps:
        found = [x for x in settles[1:] if x is not None]
        out['step_settle_s'] = {'jumps': len(jumps), 'settled': len(found),
                                'median': float(np.median(found)) if found else None,
                                'max': float(np.max(found)) if found else None}

    in_run = (run.t_js >= run.t_start) & (run.t_js <= run.t_end)
    q = run.q_head[in_run]
    r_in = (run.t_robot >= run.t_start) & (run.t_robot <= run.t_end)
    xyz, yaw = run.robot_xyz[r_in], run.robot_yaw[r_in]
    out['travel'] = {
        'eyes_deg': float(np.degrees(_travel(q[:, 2:6]))) if len(q) else 0.0,
        'head_pan_deg': float(np.degrees(_travel(q[:, 0]))) if len(q) else 0.0,
        'head_tilt_deg': float(np.degrees(_travel(q[:, 1]))) if len(q) else 0.0,
        'base_rotation_deg': float(np.degrees(_travel(yaw))),
        'base_net_rotation_deg': float(np.degrees(yaw[-1] - yaw[0])) if len(yaw) else 0.0,
        'base_path_m': float(np.sum(np.linalg.norm(np.diff(xyz[:, :2], axis=0), axis=1)))
        if len(xyz) > 1 else 0.0,
    }
    out['travel']['head_deg'] = out['travel']['head_pan_deg'] + out['travel']['head_tilt_deg']

    if run.scenario == 'approach' and len(run.t_target) and len(xyz):
        p_end = base_from_world(run.target_world[-1:], xyz[-1:], yaw[-1:])[0]
        speed = _speed(run.t_robot[r_in], xyz)
        moving = np.flatnonzero(speed > 0.02)
        out['approach'] = {
            'stop_forward_m': float(p_end[0]), 'stop_lateral_m': float(p_end[1]),
            'stop_distance_m': float(np.hypot(p_end[0], p_end[1])),
            'max_speed_m_s': float(speed.max()) if len(speed) else 0.0,
            'stopped_at_s': (float(run.t_robot[r_in][moving[-1] + 1] - run.t_start)
                             if len(moving) else None)}
        driving = np.zeros(len(t), bool)
        if len(speed):
            driving = interp(t, run.t_robot[r_in][1:], speed) > 0.05
        out['pixel_error_driving'] = {name: stats(err[driving & s['visible'], k])
                                      for k, name in enumerate(
                                          ['left_u', 'left_v', 'right_u', 'right_v'])}

    # 3D error of the perceived target against the truth at the same stamp
    tp = run.t_point
    sel = (tp >= run.t_start) & (tp <= run.t_end)
    tp, pts = tp[sel], run.point[sel]
    target = interp(tp, run.t_target, run.target_world)
    rxyz = interp(tp, run.t_robot, run.robot_xyz)
    ryaw = interp(tp, run.t_robot, run.robot_yaw)
    ok = np.all(np.isfinite(target), axis=1) & np.all(np.isfinite(rxyz), axis=1) & \
        np.all(np.isfinite(pts), axis=1)
    if ok.any():
        truth = base_from_world(target[ok], rxyz[ok], ryaw[ok])
        e = np.linalg.norm(pts[ok] - truth, axis=1) * 1000.0
        depth = np.linalg.norm(truth, axis=1)
        out['point_error_mm'] = stats(e)
        out['point_error_mm']['relative_median'] = float(np.median(e / 1000.0 / depth))
    else:
        out['point_error_mm'] = stats([])
    out['target_point_rate_hz'] = (float(len(tp) / (run.t_end - run.t_start))
                                   if run.t_end > run.t_start else float('nan'))
    return out


def _speed(t, xyz):
    if len(t) < 2:
        return np.zeros(0)
    dt = np.diff(t)
    dt[dt <= 0] = np.nan
    return np.linalg.norm(np.diff(xyz[:, :2], axis=0), axis=1) / dt


def _fmt(x, digits=1):
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return '-'
    return f'{x:.{digits}f}'


def format_summary(summary):
    """The summary as a plain-text table for the terminal (and summary.txt)."""
    lines = []
    add = lines.append
    add(f"scenario {summary['scenario']}, eye policy {summary['policy']}, "
        f"{summary['duration_s']:.1f} s simulated, {summary['image_samples']} stereo frames, "
        f"target inside both images in {100 * summary['in_view_fraction']:.1f} % of them")
    add('')
    add('pixel error (px, true target pixel vs desired; from acquisition on)')
    add(f"  {'':10s} {'median':>8s} {'p95':>8s} {'max':>8s}")
    labels = {'left_u': 'left  u', 'left_v': 'left  v', 'right_u': 'right u',
              'right_v': 'right v'}
    for key, label in labels.items():
        st = summary['pixel_error'].get(key)
        if st:
            add(f"  {label:10s} {_fmt(st['median'], 2):>8s} {_fmt(st['p95'], 2):>8s} "
                f"{_fmt(st['max'], 2):>8s}")
    if 'pixel_error_driving' in summary:
        add('  while driving:')
        for key, label in labels.items():
            st = summary['pixel_error_driving'][key]
            add(f"  {label:10s} {_fmt(st['median'], 2):>8s} {_fmt(st['p95'], 2):>8s} "
                f"{_fmt(st['max'], 2):>8s}")
    add('')
    settle = summary['settle_time_s']
    band = summary['settle_band_px']
    add(f"eyes' settle time (within {band:g} px for 0.3 s): "
        + (f'{settle:.2f} s' if settle is not None else 'not reached'))
    if 'step_settle_s' in summary:
        st = summary['step_settle_s']
        add(f"  after the target's jumps: {st['settled']} of {st['jumps']} settled, median "
            f"{_fmt(st['median'], 2)} s, max {_fmt(st['max'], 2)} s")
    tr = summary['travel']
    add(f"travel: eyes {tr['eyes_deg']:.1f} deg (4 joints), head {tr['head_deg']:.1f} deg "
        f"(pan {tr['head_pan_deg']:.1f}, tilt {tr['head_tilt_deg']:.1f}), base "
        f"{tr['base_rotation_deg']:.1f} deg turned (net {tr['base_net_rotation_deg']:+.1f}), "
        f"{tr['base_path_m']:.2f} m driven")
    if 'approach' in summary:
        ap = summary['approach']
        add(f"approach: stopped with the target {ap['stop_forward_m']:.3f} m ahead "
            f"({ap['stop_lateral_m']:+.3f} m sideways, {ap['stop_distance_m']:.3f} m away), "
            f"top speed {ap['max_speed_m_s']:.2f} m/s"
            + (f", stopped at {ap['stopped_at_s']:.1f} s" if ap['stopped_at_s'] else ''))
    pe = summary['point_error_mm']
    add(f"target/point 3D error (mm): median {_fmt(pe['median'])}, p95 {_fmt(pe['p95'])}, "
        f"max {_fmt(pe['max'])} over {pe['n']} points "
        f"({summary['target_point_rate_hz']:.1f} Hz)")
    return '\n'.join(lines)
