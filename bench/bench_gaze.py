"""Speed of the gaze controller: desired pose by the hierarchy vs a generic numerical solver, and
the controller's time per cycle.

``python bench/bench_gaze.py`` prints a table and one JSON line; ``run()`` returns the same
figures as a dict (``bench/run_all`` imports it). Targets (issue 7): the closed-form desired
pose at least 10 times faster than ``scipy.optimize.least_squares`` solving the same conditions
on the generic kinematic model (HeadModel's projections), with the same answer; the
controller's cycle (one target point in, commands out) at most 1 ms median.

Each strategy has a section: a function ``section_<name>() -> dict`` listed in ``SECTIONS``;
``run()`` merges them under their names.
"""

import json
import math
import os
from pathlib import Path
import statistics
import sys
import time

import numpy as np
from scipy.optimize import least_squares

REPO = Path(__file__).resolve().parents[1]
for _pkg in ('head_kinematics', 'gaze_controller'):
    sys.path.insert(0, str(REPO / 'src' / _pkg))

from gaze_controller.controller import GazeController  # noqa: E402
from gaze_controller.eye_pose import symmetric_eye_pose, verge_eye_pose  # noqa: E402
from gaze_controller.geometry import HeadGeometry  # noqa: E402
from gaze_controller.strategy import BaseState, make_strategy  # noqa: E402
from head_kinematics.description import ALL_JOINTS, HEAD_JOINTS  # noqa: E402
from head_kinematics.robot_model import HeadModel  # noqa: E402

SPEEDUP_TARGET = 10.0
CYCLE_TARGET_US = 1000.0
AGREEMENT_RAD = 1e-6


def best_time(fn, number, repeat=5):
    """Best mean CPU seconds per call of ``fn`` over ``repeat`` runs (the machine is shared)."""
    best = float('inf')
    for _ in range(repeat):
        start = time.process_time()
        for _ in range(number):
            fn()
        best = min(best, (time.process_time() - start) / number)
    return best


def targets(n, seed):
    """Seeded base_link targets 0.6-3 m away, +-60 deg azimuth, +-15 deg elevation: some for
    the eyes alone, some needing the head."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        r, az, el = rng.uniform(0.6, 3.0), rng.uniform(-1.0, 1.0), rng.uniform(-0.25, 0.25)
        out.append(np.array([r * math.cos(el) * math.cos(az), r * math.cos(el) * math.sin(az),
                             1.25 + r * math.sin(el)]))
    return out


def numerical_desired_pose(model, geom, params, point, q_closed, level):
    """The same desired pose by least squares on the generic model.

    Eyes level: the symmetric conditions du_l + du_r = 0, dv_l + dv_r = 0 over a common eye
    pan and tilt. Head level: also the A.4 condition (the limiting eye sees the target at its
    working pan limit) over the neck pan, with the neck tilt the closed form chose.
    """
    fx = model.camera['left'].fx
    cx, cy = model.camera['left'].cx, model.camera['left'].cy
    e_p = params['hierarchy.eye_pan_working_limit']
    lo, hi = model.lower, model.upper

    def image_conditions(q):
        uv_l, uv_r = model.project_both(q, point)
        return [uv_l[0] - cx + uv_r[0] - cx, uv_l[1] - cy + uv_r[1] - cy]

    if level == 'eyes':
        def res(x):
            return image_conditions(np.array([q_closed[0], q_closed[1], x[0], x[1], x[0],
                                              x[1]]))
        sol = least_squares(res, [0.0, 0.0], bounds=(lo[2:4], hi[2:4]), xtol=1e-15,
                            ftol=1e-15, gtol=1e-15)
        return np.array([q_closed[0], q_closed[1], sol.x[0], sol.x[1], sol.x[0], sol.x[1]])
    side = 'right' if point[1] > 0.0 else 'left'  # target left: the right eye limits

    def res(x):
        q = np.array([x[0], q_closed[1], x[1], x[2], x[1], x[2]])
        links = model.link_transforms(np.array([x[0], q_closed[1], 0, 0, 0, 0]))
        pan_link = links[f'{side}_eye_pan_link']
        d = pan_link[:3, :3].T @ (point - pan_link[:3, 3])  # target from the module (REP)
        # Seen from the module, the target's pan angle must equal the working limit.
        limit = math.atan2(d[1], d[0]) - (e_p if side == 'right' else -e_p)
        return image_conditions(q) + [fx * limit]
    sol = least_squares(res, [0.0, 0.0, 0.0], bounds=([lo[0], lo[2], lo[3]],
                                                      [hi[0], hi[2], hi[3]]),
                        xtol=1e-15, ftol=1e-15, gtol=1e-15)
    return np.array([sol.x[0], q_closed[1], sol.x[1], sol.x[2], sol.x[1], sol.x[2]])


def section_hierarchy():
    """Figures of the hierarchy strategy and of the controller cycle around it."""
    model = HeadModel()
    geom = HeadGeometry(model)
    params = {'eye_policy': 'symmetric', 'actuation_lead': 0.0}
    strategy = make_strategy('hierarchy', model, params)
    params.update({spec.name: spec.default for spec in type(strategy).PARAMETERS})
    q0 = np.zeros(6)
    state = BaseState(mode='track')
    us = 1e6
    fig = {}

    # Desired pose from scratch (the strategy reset before each), mixed levels.
    cases = []
    for point in targets(200, seed=3):
        strategy.reset(q0)
        cmd = strategy.solve(point, q0, state, 0.0, 0.0)
        # Within the neck's range only: the numerical counterpart has no base.
        if cmd.level in ('eyes', 'head') and cmd.diagnostics['eye_pose_ok'] == 1.0 \
                and cmd.head[1] == 0.0:
            # The command's eyes are solved for where the neck is on its way to; the desired
            # pose proper has them at the commanded neck.
            hp, ht, *_ = geom.paper_from_joints(cmd.head)
            eyes = symmetric_eye_pose(geom, geom.head_from_robot(geom.robot_from_base(point),
                                                                 hp, ht))
            desired = geom.joints_from_paper(hp, ht, eyes.l_pan, eyes.l_tilt, eyes.r_pan,
                                             eyes.r_tilt)
            # The level that acted: the head only if the neck pan moved (a tilt trigger may
            # engage the head level while the eyes still suffice: the neck then holds).
            cases.append((point, desired, 'head' if cmd.head[0] != 0.0 else 'eyes'))

    def all_closed():
        for point, _, _ in cases:
            strategy.reset(q0)
            strategy.solve(point, q0, state, 0.0, 0.0)
    fig['desired_pose_us'] = best_time(all_closed, 1, repeat=5) * us / len(cases)
    fig['desired_pose_cases'] = len(cases)
    fig['desired_pose_head_cases'] = sum(1 for c in cases if c[2] == 'head')
    start = time.process_time()
    numeric = [numerical_desired_pose(model, geom, params, p, q, lv) for p, q, lv in cases]
    fig['numerical_us'] = (time.process_time() - start) * us / len(cases)
    fig['speedup'] = fig['numerical_us'] / fig['desired_pose_us']
    # Eyes already at the desired pose: the solver is called with the neck it commands.
    fig['max_diff_rad'] = float(max(np.max(np.abs(n - c[1])) for n, c in zip(numeric, cases)))

    # The eye policies alone, head frame targets straight from the robot frame.
    heads = [geom.robot_from_base(p) for p, _, lv in cases if lv == 'eyes']
    fig['symmetric_eye_pose_us'] = best_time(
        lambda: [symmetric_eye_pose(geom, h) for h in heads], 1) * us / len(heads)
    fig['verge_eye_pose_us'] = best_time(
        lambda: [verge_eye_pose(geom, h) for h in heads], 1) * us / len(heads)

    # The controller's cycle on an orbiting target: 4 joint states, then one point.
    ctrl = GazeController(model, {'mode': 'track', 'strategy': 'hierarchy',
                                  'eye_policy': 'symmetric'})
    q = np.zeros(6)
    times = []
    for k in range(900):
        t = 1.0 + k / 30.0
        for j in range(4):
            js = {n: (float(v), 0.0) for n, v in zip(HEAD_JOINTS, q)}
            js.update({n: (0.0, 0.0) for n in ALL_JOINTS[6:]})
            ctrl.on_joint_state(t - (3 - j) / 120.0, js)
        az = math.radians(10.0) * (k / 30.0)
        point = np.array([1.2 * math.cos(az), 1.2 * math.sin(az), 1.25])
        start = time.perf_counter()
        out = ctrl.on_target(t, point, t + 0.03)
        times.append(time.perf_counter() - start)
        if out is not None and not isinstance(out, tuple) and out.head is not None:
            q = out.head
    fig['cycle_median_us'] = statistics.median(times) * us
    fig['cycle_p95_us'] = float(np.percentile(times, 95)) * us
    fig['load_average_1min'] = os.getloadavg()[0]
    fig['speedup_ok'] = fig['speedup'] >= SPEEDUP_TARGET
    fig['agreement_ok'] = fig['max_diff_rad'] <= AGREEMENT_RAD
    fig['cycle_ok'] = fig['cycle_median_us'] <= CYCLE_TARGET_US
    return fig


# -- section virtual_mechanism (paper 001) -------------------------------------------------


def section_virtual_mechanism():
    """Time per control cycle of the virtual_mechanism strategy (alone and in the controller)."""
    model = HeadModel()
    us = 1e6
    fig = {}
    strategy = make_strategy('virtual_mechanism', model, {})
    # A target swinging +-35 deg round the robot (period 10 s) at 1.2-1.5 m, with its
    # velocity: within reach of the head, past the dead zone of the base posture.
    t = np.arange(900) / 30.0
    az, r = 0.6 * np.sin(0.2 * math.pi * t), 1.35 + 0.15 * np.sin(0.5 * t)
    swing = [np.array([r[k] * math.cos(az[k]), r[k] * math.sin(az[k]), 1.25])
             for k in range(len(t))]
    rates = np.gradient(np.array(swing), t, axis=0)
    q = np.zeros(6)
    strategy.reset(q)
    times = []
    for k, point in enumerate(swing):
        state = BaseState(mode='track', head_velocity=(0.0,) * 6,
                          target_velocity=tuple(rates[k]), lead=0.08)
        start = time.perf_counter()
        cmd = strategy.solve(point, q, state, 0.0 if k == 0 else 1.0 / 30.0, t[k])
        times.append(time.perf_counter() - start)
        q = cmd.head
    fig['solve_median_us'] = statistics.median(times) * us
    fig['solve_p95_us'] = float(np.percentile(times, 95)) * us

    # The controller's cycle with this strategy: 4 joint states, then one point (as
    # section_hierarchy measures it).
    ctrl = GazeController(model, {'mode': 'track', 'strategy': 'virtual_mechanism',
                                  'eye_policy': 'verge'})
    q = np.zeros(6)
    times = []
    for k, point in enumerate(swing):
        t = 1.0 + k / 30.0
        for j in range(4):
            js = {n: (float(v), 0.0) for n, v in zip(HEAD_JOINTS, q)}
            js.update({n: (0.0, 0.0) for n in ALL_JOINTS[6:]})
            ctrl.on_joint_state(t - (3 - j) / 120.0, js)
        start = time.perf_counter()
        out = ctrl.on_target(t, point, t + 0.03)
        times.append(time.perf_counter() - start)
        if out is not None and not isinstance(out, tuple) and out.head is not None:
            q = out.head
    fig['cycle_median_us'] = statistics.median(times) * us
    fig['cycle_p95_us'] = float(np.percentile(times, 95)) * us
    fig['load_average_1min'] = os.getloadavg()[0]
    fig['cycle_ok'] = fig['cycle_median_us'] <= CYCLE_TARGET_US
    return fig


def _rows_virtual_mechanism(fig):
    return [
        ('strategy solve alone, median (wall)', f'{fig["solve_median_us"]:.0f} us', '', None),
        ('strategy solve alone, p95 (wall)', f'{fig["solve_p95_us"]:.0f} us', '', None),
        ('controller cycle, median (wall)', f'{fig["cycle_median_us"]:.0f} us',
         f'<= {CYCLE_TARGET_US:g} us', fig['cycle_ok']),
        (f'controller cycle, p95 (load average {fig["load_average_1min"]:.1f})',
         f'{fig["cycle_p95_us"]:.0f} us', '', None),
    ]


#: (name, function) of every section; a strategy adds its own here.
SECTIONS = [('hierarchy', section_hierarchy),
            ('virtual_mechanism', section_virtual_mechanism)]


def run():
    """Measure every section; returns ``{section: {figure: value}}``."""
    return {name: fn() for name, fn in SECTIONS}


def _rows_hierarchy(fig):
    return [
        (f'desired pose, closed form ({fig["desired_pose_cases"]} poses, '
         f'{fig["desired_pose_head_cases"]} with the head)',
         f'{fig["desired_pose_us"]:.1f} us', '', None),
        ('same conditions, scipy least_squares on HeadModel', f'{fig["numerical_us"]:.0f} us',
         '', None),
        ('speed-up of the closed form', f'{fig["speedup"]:.1f} x', f'>= {SPEEDUP_TARGET:g} x',
         fig['speedup_ok']),
        ('closed form vs least squares, max difference', f'{fig["max_diff_rad"]:.1e} rad',
         f'<= {AGREEMENT_RAD:g} rad', fig['agreement_ok']),
        ('symmetric eye pose alone (quartic, refinement)',
         f'{fig["symmetric_eye_pose_us"]:.1f} us', '', None),
        ('verge eye pose alone (HeadModel.verge_eyes)', f'{fig["verge_eye_pose_us"]:.1f} us',
         '', None),
        ('controller cycle, median (wall)', f'{fig["cycle_median_us"]:.0f} us',
         f'<= {CYCLE_TARGET_US:g} us', fig['cycle_ok']),
        (f'controller cycle, p95 (load average {fig["load_average_1min"]:.1f})',
         f'{fig["cycle_p95_us"]:.0f} us', '', None),
    ]


def main():
    """Print the table and the JSON line."""
    figures = run()
    rows = []
    for name, fig in figures.items():
        make = globals().get(f'_rows_{name}')
        rows += [(f'[{name}] {r[0]}',) + r[1:] for r in (make(fig) if make else [
            (k, f'{v:.4g}' if isinstance(v, float) else str(v), '', None)
            for k, v in fig.items()])]
    width = max(len(r[0]) for r in rows)
    print('CPU time per call of this process unless marked wall (the machine is shared)')
    print(f'{"measurement":<{width}}  {"value":>12}  {"target":>12}  ok')
    for name, value, target, ok in rows:
        mark = '' if ok is None else ('yes' if ok else 'NO')
        print(f'{name:<{width}}  {value:>12}  {target:>12}  {mark}')
    print(json.dumps({'bench': 'gaze', **figures}))


if __name__ == '__main__':
    main()
