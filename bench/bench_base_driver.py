"""Cost of a goal to the base driver's goal-rate estimator as the goals pile up.

``python bench/bench_base_driver.py`` prints a table and one JSON line; ``run()`` returns the
same figures as a dict (``bench/run_all`` imports it).

Two streams of turn goals, each 20,000 long:

* ``flood``: goals 1 us apart, all inside one fitting window (a burst, or a sim clock standing
  still), the case that only the estimator's sample cap bounds;
* ``steady``: goals 1/30 s apart on a moving heading, the controller's normal stream.

Each goal is added, then the line asked for twice (as the control ticks do). The median CPU
time per goal of the first half of the goals (from the goal that fills the estimator's store
up to its cap) and of the second half are compared: a cost that does not grow with the number
of goals gives a ratio near 1 (the target is <= 2). Before the cap every goal of a flood cost
more than the one before: on the project's machine the second half cost 3.9 times the first,
the last goals 18 ms each, the 20,000 goals 217 s of CPU. The same flood through
``BaseDriverCore.on_goal`` (stamp checks, odometry look-up, estimator) gives the figure at the
driver's entry point.
"""

import json
import math
import os
import statistics
from pathlib import Path
import sys
import time

REPO = Path(__file__).resolve().parents[1]
for package in ('base_driver', 'head_kinematics'):
    sys.path.insert(0, str(REPO / 'src' / package))

from base_driver.diff_drive import DiffDrive, limits_from_base, MotionLimits  # noqa: E402
from base_driver.driver import BaseDriverCore, DriverSettings  # noqa: E402
from base_driver.profile import MAX_RATE_SAMPLES, RateEstimator  # noqa: E402
from head_kinematics.description import load_description  # noqa: E402

GOALS = 20_000
BLOCK = 1_000
GROWTH_TARGET = 2.0


def _estimator_stream(kind):
    """Per-goal CPU seconds (list) of ``GOALS`` goals of a ``kind`` stream into a fresh
    estimator set up as the driver sets it up, and the samples it holds at the end."""
    s = DriverSettings()
    est = RateEstimator(s.goal_rate_window, s.goal_stream_timeout, s.goal_rate_tolerance,
                        min_rate=0.01, max_rate=0.75)
    spacing = 1e-6 if kind == 'flood' else 1.0 / 30.0
    costs = []
    for k in range(GOALS):
        stamp = 100.0 + k * spacing
        start = time.process_time_ns()
        est.add(stamp, 0.5 + 0.2 * (stamp - 100.0), stamp + 0.02)
        est.line(stamp + 0.02)
        est.line(stamp + 0.04)
        costs.append((time.process_time_ns() - start) * 1e-9)
    return costs, len(est)


def _driver_flood():
    """Per-goal CPU seconds of ``GOALS`` turn goals 1 us apart into ``BaseDriverCore``."""
    base = load_description().base
    bounds = {k: v for k, (v, _) in limits_from_base(base).items()}
    limits = MotionLimits(bounds['linear_velocity'], 1.0, 1.5, 2.5, bounds['stop_deceleration'])
    core = BaseDriverCore(DiffDrive.from_base(base), limits, base.wheel_max_velocity)
    now = 100.0
    core.on_joint_state(now, now, 0.0, 0.0, 0.0, 0.0)
    costs = []
    for k in range(GOALS):
        t = now + k * 1e-6
        start = time.process_time_ns()
        core.on_goal(t, t, 0.3 + 0.2 * k * 1e-6, 0.0)
        core.heading_tracker.line(t)
        costs.append((time.process_time_ns() - start) * 1e-9)
    return costs, len(core.heading_tracker)


def _summary(costs, held):
    """Median CPU us per goal of the first ``BLOCK`` goals, of the goals from the estimator's
    store filling up to half-way, of the second half and of the last ``BLOCK``; the growth from
    the first of the halves to the second (medians over thousands of goals: a goal that lost
    its core now and then, on a shared machine, does not count)."""
    us = 1e6
    half = len(costs) // 2
    early = statistics.median(costs[MAX_RATE_SAMPLES:half]) * us
    late = statistics.median(costs[half:]) * us
    return {'first_1000_us_per_goal': statistics.median(costs[:BLOCK]) * us,
            'first_half_us_per_goal': early, 'second_half_us_per_goal': late,
            'last_1000_us_per_goal': statistics.median(costs[-BLOCK:]) * us,
            'growth': late / early if early > 0.0 else math.nan,
            'total_s': sum(costs), 'samples_held': held}


def run():
    """Measure; returns a dict of figures (CPU time of this process)."""
    fig = {'goals': GOALS, 'sample_cap': MAX_RATE_SAMPLES}
    for kind in ('flood', 'steady'):
        fig[f'estimator_{kind}'] = _summary(*_estimator_stream(kind))
    fig['driver_flood'] = _summary(*_driver_flood())
    fig['growth_ok'] = all(fig[k]['growth'] <= GROWTH_TARGET
                           for k in ('estimator_flood', 'estimator_steady', 'driver_flood'))
    fig['load_average_1min'] = os.getloadavg()[0]
    return fig


def main():
    """Print the table and the JSON line."""
    fig = run()
    print(f'{GOALS} goals each, sample cap {MAX_RATE_SAMPLES}; CPU time of this process '
          f'(load average {fig["load_average_1min"]:.1f})')
    print('median CPU us per goal: the first 1000 goals, the first and the second half, the '
          'last 1000')
    print(f'{"stream":<18} {"first":>8} {"1st half":>8} {"2nd half":>8} {"last":>8} '
          f'{"growth":>7} {"total":>8} {"held":>5}')
    for key in ('estimator_flood', 'estimator_steady', 'driver_flood'):
        f = fig[key]
        print(f'{key:<18} {f["first_1000_us_per_goal"]:>8.1f} '
              f'{f["first_half_us_per_goal"]:>8.1f} {f["second_half_us_per_goal"]:>8.1f} '
              f'{f["last_1000_us_per_goal"]:>8.1f} {f["growth"]:>7.2f} {f["total_s"]:>6.2f} s '
              f'{f["samples_held"]:>5}')
    print(f'growth <= {GROWTH_TARGET:g}: {"yes" if fig["growth_ok"] else "NO"}')
    print(json.dumps({'bench': 'base_driver', **fig}))


if __name__ == '__main__':
    main()
