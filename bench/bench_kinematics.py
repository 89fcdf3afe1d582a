"""Speed of the head kinematics: FK of both cameras, Jacobians, fixation IK vs least squares.

``python bench/bench_kinematics.py`` prints a table and one JSON line; ``run()`` returns the
same figures as a dict (``bench/run_all`` imports it). Targets on the project's 2-core machine:
FK of both cameras <= 30 us a call and <= 2 us per configuration in a batch; the closed-form
fixation IK at least 20 times faster than ``scipy.optimize.least_squares`` solving the same
fixation, with the same answer within 1e-6 rad.
"""

import json
import os
from pathlib import Path
import sys
import time

import numpy as np
from scipy.optimize import least_squares

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'src' / 'head_kinematics'))

from head_kinematics.generalized import reference_head  # noqa: E402
from head_kinematics.robot_model import HeadModel  # noqa: E402

FK_SINGLE_TARGET_US = 30.0
FK_BATCH_TARGET_US = 2.0
IK_SPEEDUP_TARGET = 20.0
IK_AGREEMENT_RAD = 1e-6


def best_time(fn, number, repeat=5):
    """Best (least disturbed) mean CPU seconds per call of ``fn`` over ``repeat`` runs.

    CPU time of this process, not wall time: the machine is shared, and time spent waiting
    for a core says nothing about the code.
    """
    best = float('inf')
    for _ in range(repeat):
        start = time.process_time()
        for _ in range(number):
            fn()
        best = min(best, (time.process_time() - start) / number)
    return best


def reachable_targets(model, n, seed):
    """``n`` seeded (target, neck) pairs the eyes can fixate, targets 0.5-4 m ahead."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        r, az, el = rng.uniform(0.5, 4.0), rng.uniform(-0.6, 0.6), rng.uniform(-0.4, 0.4)
        target = np.array([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az),
                           1.25 + r * np.sin(el)])
        neck = rng.uniform(-0.2, 0.2, 2)
        if model.verge_eyes(target, *neck).reachable:
            out.append((target, neck))
    return out


def least_squares_verge(model, target, neck):
    """The same fixation by least squares: the 4 eye angles that centre ``target`` in both
    cameras (normalised image coordinates x/z, y/z zero), inside the joint ranges."""
    def residuals(eyes):
        q = np.concatenate([neck, eyes])
        out = []
        for T in model.camera_poses(q):
            p = T[:3, :3].T @ (target - T[:3, 3])
            out += [p[0] / p[2], p[1] / p[2]]
        return out

    sol = least_squares(residuals, np.zeros(4), bounds=(model.lower[2:], model.upper[2:]),
                        xtol=1e-14, ftol=1e-14, gtol=1e-14)
    return np.concatenate([neck, sol.x])


def run(n_targets=100, batch=2000):
    """Measure; returns a dict of figures (us per call unless named otherwise)."""
    model = HeadModel()
    ref = reference_head(model.description)
    rng = np.random.default_rng(7)
    q = rng.uniform(model.lower, model.upper)
    Q = rng.uniform(model.lower, model.upper, (batch, 6))
    lengths = np.array([1.2, 1.3])
    us = 1e6
    fig = {}
    fig['fk_single_us'] = best_time(lambda: model.camera_poses(q), 2000) * us
    fig['fk_single_yaw_us'] = best_time(lambda: model.camera_poses(q, 0.3), 2000) * us
    fig['fk_generic_chain_us'] = best_time(lambda: model.link_transforms(q), 300) * us
    fig['fk_batch_us_per_config'] = best_time(lambda: model.camera_poses_batch(Q), 10) * us / batch
    fig['fk_batch_size'] = batch
    fig['vm_jacobian_us'] = best_time(lambda: model.vm_jacobian(q, lengths, 0.2), 1000) * us
    fig['gaze_state_us'] = best_time(lambda: model.gaze_state(q), 1000) * us
    state = ref.state_from_head_joints(np.array([0.1, -0.1, -0.2, 0.1, 0.15, 0.1]))
    fig['generalized_head_jacobian_us'] = best_time(lambda: ref.head.head_jacobian(state),
                                                    200) * us

    pairs = reachable_targets(model, n_targets, seed=8)
    ik = [model.verge_eyes(t, *neck).q for t, neck in pairs]

    def all_ik():
        for t, neck in pairs:
            model.verge_eyes(t, *neck)

    fig['verge_ik_us'] = best_time(all_ik, 1, repeat=5) * us / len(pairs)
    start = time.process_time()
    ls = [least_squares_verge(model, t, neck) for t, neck in pairs]
    fig['least_squares_us'] = (time.process_time() - start) * us / len(pairs)
    wall = time.perf_counter()
    for _ in range(200):
        model.camera_poses(q)
    fig['fk_single_wall_us'] = (time.perf_counter() - wall) * us / 200
    fig['load_average_1min'] = os.getloadavg()[0]
    fig['ik_targets'] = len(pairs)
    fig['ik_vs_least_squares_max_diff_rad'] = float(np.max(np.abs(np.array(ik) - np.array(ls))))
    fig['ik_speedup'] = fig['least_squares_us'] / fig['verge_ik_us']

    def all_generalized_ik():
        for t, neck in pairs:
            ref.head.ik_version(ref.to_B(t), ref.state_from_head_joints(
                np.concatenate([neck, np.zeros(4)])))

    fig['generalized_version_ik_us'] = best_time(all_generalized_ik, 1, repeat=3) * us / len(
        pairs)
    fig['fk_single_ok'] = fig['fk_single_us'] <= FK_SINGLE_TARGET_US
    fig['fk_batch_ok'] = fig['fk_batch_us_per_config'] <= FK_BATCH_TARGET_US
    fig['ik_speedup_ok'] = fig['ik_speedup'] >= IK_SPEEDUP_TARGET
    fig['ik_agreement_ok'] = fig['ik_vs_least_squares_max_diff_rad'] <= IK_AGREEMENT_RAD
    return fig


def main():
    """Print the table and the JSON line."""
    fig = run()
    rows = [
        ('FK both cameras, single call', f'{fig["fk_single_us"]:.1f} us',
         f'<= {FK_SINGLE_TARGET_US:g} us', fig['fk_single_ok']),
        ('FK both cameras, single call with base yaw', f'{fig["fk_single_yaw_us"]:.1f} us', '',
         None),
        (f'FK single call, wall clock (load average {fig["load_average_1min"]:.1f})',
         f'{fig["fk_single_wall_us"]:.1f} us', '', None),
        (f'FK both cameras, batch of {fig["fk_batch_size"]}, per configuration',
         f'{fig["fk_batch_us_per_config"]:.2f} us', f'<= {FK_BATCH_TARGET_US:g} us',
         fig['fk_batch_ok']),
        ('FK generic 4x4 chain (reference implementation)',
         f'{fig["fk_generic_chain_us"]:.1f} us', '', None),
        ('virtual-mechanism Jacobian 6 x 9', f'{fig["vm_jacobian_us"]:.1f} us', '', None),
        ('gaze state (FK, fixation, vergence, version)', f'{fig["gaze_state_us"]:.1f} us', '',
         None),
        ('generalized head Jacobian 3 x 7', f'{fig["generalized_head_jacobian_us"]:.1f} us',
         '', None),
        ('verge IK, closed form', f'{fig["verge_ik_us"]:.1f} us', '', None),
        ('verge IK, scipy least_squares', f'{fig["least_squares_us"]:.1f} us', '', None),
        ('IK speed-up over least squares', f'{fig["ik_speedup"]:.0f} x',
         f'>= {IK_SPEEDUP_TARGET:g} x', fig['ik_speedup_ok']),
        (f'IK vs least squares, max difference ({fig["ik_targets"]} targets)',
         f'{fig["ik_vs_least_squares_max_diff_rad"]:.1e} rad', f'<= {IK_AGREEMENT_RAD:g} rad',
         fig['ik_agreement_ok']),
        ('generalized version IK (reference robot)',
         f'{fig["generalized_version_ik_us"]:.1f} us', '', None),
    ]
    width = max(len(r[0]) for r in rows)
    print('CPU time per call of this process (the machine is shared)')
    print(f'{"measurement":<{width}}  {"value":>12}  {"target":>12}  ok')
    for name, value, target, ok in rows:
        mark = '' if ok is None else ('yes' if ok else 'NO')
        print(f'{name:<{width}}  {value:>12}  {target:>12}  {mark}')
    print(json.dumps({'bench': 'kinematics', **fig}))


if __name__ == '__main__':
    main()
