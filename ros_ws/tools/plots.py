"""The demo's figures, in the manner of paper 002's figures 11 (in-situ tracking) and 13
(approach): image coordinates, motor positions, angles, the target in world and robot frames.

Each function takes a :class:`tools.analysis.RunData` and writes one PNG; :func:`write_all`
writes all four. Time axes are simulated seconds since the scenario started.
"""

import matplotlib

matplotlib.use('Agg')

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .analysis import angles, HEAD_JOINTS, image_samples, interp, WHEEL_JOINTS  # noqa: E402

__all__ = ['plot_image_coordinates', 'plot_motors', 'plot_angles', 'plot_target', 'write_all']

_TRUE = dict(color='tab:blue', lw=1.6, label='actual (ground truth)')
_DESIRED = dict(color='tab:red', lw=1.2, ls='--', label='desired')
_SEEN = dict(color='tab:green', s=6, alpha=0.6, label='detected (target/*_pixel)')


def _title(run, what):
    return f'{what}: scenario {run.scenario}, eye policy {run.policy}'


def _save(fig, path):
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _rel(run, t):
    return np.asarray(t, dtype=float) - run.t_start


def _since_start(run, t, values):
    """``(t - t_start, values)`` of the samples from the run's start on: a command sent before
    a reset of the simulation (which puts the joints home) says nothing about the run."""
    t = np.asarray(t, dtype=float)
    keep = t >= run.t_start
    return t[keep] - run.t_start, np.asarray(values)[keep]


def plot_image_coordinates(run, path):
    """u and v of the target in both images (px) with the desired values (fig. 11/13 a-d)."""
    s = image_samples(run)
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    panels = [('left', 0, 'u'), ('left', 1, 'v'), ('right', 0, 'u'), ('right', 1, 'v')]
    seen = {'left': (run.t_lpix, run.lpix), 'right': (run.t_rpix, run.rpix)}
    limits = {'u': run.width, 'v': run.height}
    for ax, (side, k, axis) in zip(axes.ravel(order='F'), panels):
        t = _rel(run, s['t'])
        _shade_out_of_view(ax, t, s['visible'])
        ax.plot(t, s[side][:, k], **_TRUE)
        ax.plot(t, s[f'desired_{side}'][:, k], **_DESIRED)
        ts, uv = seen[side]
        sel = (ts >= run.t_start) & (ts <= run.t_end)
        if sel.any():
            ax.scatter(_rel(run, ts[sel]), uv[sel, k], **_SEEN)
        centre = run.centre[k]
        ax.axhline(centre, color='0.6', lw=0.8, ls=':', label='image centre')
        ax.set_title(f'{side} image: {axis}')
        ax.set_ylabel(f'{axis} (px)')
        _fit_ylim(ax, s[side][:, k], s[f'desired_{side}'][:, k], centre, limits[axis])
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel('time (s, simulated)')
    axes[0, 0].legend(loc='best', fontsize=8)
    fig.suptitle(_title(run, 'Target in the images'))
    fig.tight_layout()
    return _save(fig, path)


def _shade_out_of_view(ax, t, visible):
    """Grey bands where the target is outside one of the images (nothing can see it)."""
    labelled = False
    start = None
    for i, ok in enumerate(list(visible) + [True]):
        if not ok and start is None:
            start = i
        elif ok and start is not None:
            end = t[min(i, len(t) - 1)]
            ax.axvspan(t[start], end, color='0.85', zorder=0,
                       label=None if labelled else 'target outside an image')
            labelled = True
            start = None


def _fit_ylim(ax, a, b, centre, size):
    values = np.concatenate([np.asarray(a, float), np.asarray(b, float), [centre]])
    values = values[np.isfinite(values) & (values > -0.5 * size) & (values < 1.5 * size)]
    if values.size == 0:
        return
    lo = min(np.percentile(values, 1), centre)
    hi = max(np.percentile(values, 99), centre)
    pad = max(5.0, 0.15 * (hi - lo))
    ax.set_ylim(max(-0.1 * size, lo - pad), min(1.1 * size, hi + pad))


def plot_motors(run, path):
    """Each motor's desired, commanded and actual position (fig. 11/13 e-i, plus the wheels)."""
    order = ['left_eye_tilt', 'left_eye_pan', 'right_eye_tilt', 'right_eye_pan', 'neck_pan',
             'neck_tilt']
    fig, axes = plt.subplots(4, 2, figsize=(12, 11), sharex=True)
    flat = axes.ravel()
    for ax, name in zip(flat, order):
        k = HEAD_JOINTS.index(name)
        if len(run.t_des):
            ax.plot(*_since_start(run, run.t_des, np.degrees(run.q_des[:, k])), color='tab:red',
                    lw=1.2, ls='--', label='desired (gaze/desired_pose)')
        if len(run.t_cmd):
            ax.step(*_since_start(run, run.t_cmd, np.degrees(run.q_cmd[:, k])), where='post',
                    color='tab:orange', lw=1.0, label='commanded (head_controller)')
        ax.plot(_rel(run, run.t_js), np.degrees(run.q_head[:, k]), color='tab:blue', lw=1.6,
                label='actual (joint_states)')
        ax.set_title(name.replace('_', ' '))
        ax.set_ylabel('angle (deg)')
        _min_span(ax, 1.0)   # a joint that holds still shows as flat, not as step noise
        ax.grid(alpha=0.3)
    for ax, (k, name) in zip(flat[6:], enumerate(WHEEL_JOINTS)):
        if len(run.t_wcmd):
            ax.step(*_since_start(run, run.t_wcmd, run.wheel_cmd[:, k]), where='post',
                    color='tab:orange', lw=1.0, label='commanded (wheel_controller)')
        ax.plot(_rel(run, run.t_js), run.q_wheel[:, k], color='tab:blue', lw=1.6,
                label='actual (joint_states)')
        ax.set_title(name.replace('_', ' '))
        ax.set_ylabel('angle (rad)')
        _min_span(ax, 0.2)
        ax.grid(alpha=0.3)
        ax.legend(loc='best', fontsize=8)
    flat[0].legend(loc='best', fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel('time (s, simulated)')
    _clip_x(run, flat)
    fig.suptitle(_title(run, 'Motor positions'))
    fig.tight_layout()
    return _save(fig, path)


def _min_span(ax, span):
    lo, hi = ax.get_ylim()
    if hi - lo < span:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - span / 2, mid + span / 2)


def _clip_x(run, axes):
    for ax in axes:
        ax.set_xlim(0.0, max(run.t_end - run.t_start, 1e-3))


def plot_angles(run, path):
    """Head-target, robot-target, robot-rotation and target-origin angles (fig. 11/13 j)."""
    a = angles(run)
    t = _rel(run, a['t'])
    fig, ax = plt.subplots(figsize=(10, 5))
    labels = {'T-h': 'T-h: target from the head (deg)', 'T-r': 'T-r: target from the robot',
              'R-r': 'R-r: robot rotation since the start', 'T-o': 'T-o: target from the start'}
    styles = {'T-h': dict(color='tab:purple'), 'T-r': dict(color='tab:orange'),
              'R-r': dict(color='tab:green'), 'T-o': dict(color='tab:blue', ls='--')}
    for key, label in labels.items():
        ax.plot(t, np.degrees(a[key]), lw=1.6, label=label, **styles[key])
    ax.axhline(0.0, color='0.6', lw=0.8)
    ax.set_xlabel('time (s, simulated)')
    ax.set_ylabel('angle (deg, positive = to the left)')
    ax.set_xlim(0.0, max(run.t_end - run.t_start, 1e-3))
    ax.grid(alpha=0.3)
    ax.legend(loc='best', fontsize=9)
    ax.set_title(_title(run, 'Angles'))
    fig.tight_layout()
    return _save(fig, path)


def plot_target(run, path):
    """The target in the world frame and in the robot frame, true and measured (fig. 11/13
    k-l); for approach also the distance driven and the distance to the target."""
    approach = run.scenario == 'approach'
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    ax = axes[0, 0]
    t_rel = _rel(run, run.t_target)
    for k, (axis, color) in enumerate(zip('xyz', ('tab:red', 'tab:green', 'tab:blue'))):
        ax.plot(t_rel, run.target_world[:, k], color=color, lw=1.6, label=f'{axis} (world)')
    ax.set_title('target in the world frame')
    ax.set_xlabel('time (s, simulated)')
    ax.set_ylabel('position (m)')
    ax.legend(loc='best', fontsize=8)

    ax = axes[0, 1]
    ax.plot(run.target_world[:, 0], run.target_world[:, 1], color='tab:red', lw=1.6,
            label='target')
    if len(run.target_world):
        ax.plot(*run.target_world[-1, :2], '*', color='tab:red', ms=12, label='target at the end')
    if len(run.robot_xyz):
        ax.plot(run.robot_xyz[:, 0], run.robot_xyz[:, 1], color='tab:blue', lw=2.0,
                label='robot (base_link)')
        heading = run.robot_yaw[-1]
        ax.annotate('', xy=(run.robot_xyz[-1, 0] + 0.25 * np.cos(heading),
                            run.robot_xyz[-1, 1] + 0.25 * np.sin(heading)),
                    xytext=(run.robot_xyz[-1, 0], run.robot_xyz[-1, 1]),
                    arrowprops=dict(arrowstyle='->', color='tab:blue'))
        ax.plot(*run.robot_xyz[0, :2], 'o', color='tab:blue', label='robot start')
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_title('top view (world frame)')
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.legend(loc='best', fontsize=8)

    ax = axes[1, 0]
    a = angles(run, run.t_target)
    truth = a['target_base']
    sel = (run.t_point >= run.t_start) & (run.t_point <= run.t_end)
    for k, (axis, color) in enumerate(zip('xyz', ('tab:red', 'tab:green', 'tab:blue'))):
        ax.plot(t_rel, truth[:, k], color=color, lw=1.6, label=f'{axis} true')
        if sel.any():
            ax.scatter(_rel(run, run.t_point[sel]), run.point[sel, k], color=color, s=4,
                       alpha=0.5, label=f'{axis} target/point')
    ax.set_title('target in the robot frame (base_link)')
    ax.set_xlabel('time (s, simulated)')
    ax.set_ylabel('position (m)')
    ax.legend(loc='best', fontsize=7, ncol=2)

    ax = axes[1, 1]
    if approach and len(run.robot_xyz):
        driven = np.concatenate([[0.0], np.cumsum(np.linalg.norm(
            np.diff(run.robot_xyz[:, :2], axis=0), axis=1))])
        ax.plot(_rel(run, run.t_robot), driven, color='tab:blue', lw=1.6,
                label='distance driven')
        target = interp(run.t_robot, run.t_target, run.target_world)
        dist = np.linalg.norm((target - run.robot_xyz)[:, :2], axis=1)
        ax.plot(_rel(run, run.t_robot), dist, color='tab:red', lw=1.6,
                label='robot to target (horizontal)')
        ax.set_title('approach: robot forward distance and target distance')
        ax.set_ylabel('distance (m)')
    else:
        if sel.any():
            tp = run.t_point[sel]
            true_p = interp(tp, run.t_target, run.target_world)
            rx = interp(tp, run.t_robot, run.robot_xyz)
            ry = interp(tp, run.t_robot, run.robot_yaw)
            ok = np.all(np.isfinite(true_p), axis=1) & np.all(np.isfinite(rx), axis=1)
            from .groundtruth import base_from_world
            err = np.full(len(tp), np.nan)
            err[ok] = 1000 * np.linalg.norm(
                run.point[sel][ok] - base_from_world(true_p[ok], rx[ok], ry[ok]), axis=1)
            ax.plot(_rel(run, tp), err, color='tab:purple', lw=1.0,
                    label='|target/point - truth|')
        ax.set_title('3D error of target/point')
        ax.set_ylabel('error (mm)')
    ax.set_xlabel('time (s, simulated)')
    ax.legend(loc='best', fontsize=8)
    for ax in (axes[0, 0], axes[1, 0], axes[1, 1]):
        ax.set_xlim(0.0, max(run.t_end - run.t_start, 1e-3))
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    fig.suptitle(_title(run, 'Target position'))
    fig.tight_layout()
    return _save(fig, path)


def write_all(run, out_dir):
    """Write the four figures into ``out_dir``; returns their paths."""
    from pathlib import Path
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [plot_image_coordinates(run, out / 'image_coordinates.png'),
            plot_motors(run, out / 'motors.png'),
            plot_angles(run, out / 'angles.png'),
            plot_target(run, out / 'target.png')]
