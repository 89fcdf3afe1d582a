"""Benchmark of sim_bridge: render time, stereo pairs per second, achieved real-time factor.

Two parts:

* in-process: the time to render one 400 x 300 image of SimWorld (head in random poses) and
  one physics step;
* the installed ``sim_bridge`` executable at its defaults (30 Hz stereo, 120 Hz joint states,
  240 Hz physics, real-time factor 1.0) with a subscriber to both image topics and
  ``joint_states``: stereo pairs and joint states received per wall second, the achieved
  real-time factor (simulated seconds on ``clock`` per wall second), the CPU the node used,
  and the figures the node itself reports on ``sim/stats``.

Run: ``. ros_ws/env.sh && python bench/bench_sim.py [seconds]``. The last line printed is a JSON
object of the figures; :func:`run` returns the same dict.
"""

import json
import os
from pathlib import Path
import sys
import time

import numpy as np

REPO = Path(__file__).resolve().parents[1]
for path in (REPO / 'tests', REPO / 'src' / 'sim_bridge', REPO / 'src' / 'head_kinematics'):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))


def _cpu_seconds(pid):
    """User + system CPU time (s) a process used so far."""
    with open(f'/proc/{pid}/stat') as stream:
        fields = stream.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def bench_render(frames=100, seed=0):
    """Mean / 95th percentile ms to render one image, and ms per physics step, in process."""
    from head_kinematics.description import load_description
    from sim_bridge.world import SimWorld
    desc = load_description()
    world = SimWorld(desc)
    rng = np.random.default_rng(seed)
    times = []
    try:
        world.render_stereo()  # warm-up
        for _ in range(frames):
            world.set_head_joint_positions(rng.uniform(desc.lower_limits, desc.upper_limits))
            t0 = time.perf_counter()
            world.render_stereo()
            times.append((time.perf_counter() - t0) / 2.0)
        world.set_wheel_targets(20.0, 20.0)
        t0 = time.perf_counter()
        world.step(480)
        step_ms = (time.perf_counter() - t0) / 480 * 1e3
    finally:
        world.close()
    times = np.array(times) * 1e3
    return {'render_ms_per_image': float(times.mean()),
            'render_ms_per_image_p95': float(np.percentile(times, 95)),
            'physics_step_ms': float(step_ms)}


def bench_node(seconds=12.0, domain=None):
    """Run the installed node with a subscriber; figures over ``seconds`` of wall time."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rosgraph_msgs.msg import Clock
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image, JointState
    from support.rosgraph import new_domain_id, NodeProcess, Probe, wait_for

    domain = new_domain_id() if domain is None else domain
    node = NodeProcess('sim_bridge', 'sim_bridge', domain, params={'stats_period': 2.0},
                       name='sim_bridge')
    probe = Probe(domain, name='bench_probe')
    count = {'left': 0, 'right': 0, 'joints': 0, 'clock': 0}
    latest = {}

    def counter(key):
        def callback(msg):
            count[key] += 1
            latest[key] = msg
        return callback
    try:
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        subs = [probe.node.create_subscription(Image, f'stereo/{s}/image_raw', counter(s), qos)
                for s in ('left', 'right')]
        subs.append(probe.node.create_subscription(JointState, 'joint_states',
                                                   counter('joints'), qos))
        subs.append(probe.node.create_subscription(Clock, 'clock', counter('clock'), qos))
        stats = probe.recorder(DiagnosticArray, 'sim/stats')
        wait_for(lambda: all(sub.get_publisher_count() for sub in subs), 30.0, 'the node')
        wait_for(lambda: count['left'] > 0, 30.0, 'images')
        time.sleep(1.0)  # let start-up transients pass before measuring

        def snapshot():
            clock = latest['clock'].clock
            return (time.monotonic(), clock.sec + 1e-9 * clock.nanosec, count['left'],
                    count['right'], count['joints'], _cpu_seconds(node.proc.pid))
        start = snapshot()
        stats.clear()
        time.sleep(seconds)
        end = snapshot()
        wait_for(lambda: len(stats) >= 1, 10.0, 'sim/stats')
    finally:
        probe.close()
        node.stop()
    wall = end[0] - start[0]
    reported = {}
    for msg in stats.snapshot():
        for kv in msg.status[0].values:
            if kv.key in ('real_time_factor', 'stereo_pairs_per_s', 'render_ms_per_image'):
                reported.setdefault(kv.key, []).append(float(kv.value))
    pairs = min(end[2] - start[2], end[3] - start[3]) / wall
    return {
        'wall_s': wall,
        'real_time_factor': (end[1] - start[1]) / wall,
        'stereo_pairs_per_s': pairs,
        'stereo_pairs_per_sim_s': min(end[2] - start[2], end[3] - start[3]) / (end[1] -
                                                                               start[1]),
        'joint_states_per_s': (end[4] - start[4]) / wall,
        'node_cpu_cores': (end[5] - start[5]) / wall,
        # CPU the node needs per simulated second: what RTF 1 costs, whatever the load.
        'node_cpu_s_per_sim_s': (end[5] - start[5]) / (end[1] - start[1]),
        'node_reported': {k: float(np.mean(v)) for k, v in reported.items()},
    }


def run(seconds=12.0):
    """All figures of this benchmark as a dict (see the module docstring)."""
    figures = {'benchmark': 'sim_bridge', 'cpu_count': os.cpu_count(),
               'load_average_1min_before': os.getloadavg()[0]}
    figures.update(bench_render())
    figures.update(bench_node(seconds))
    # The machine is shared: figures in wall time fall when other processes hold the cores.
    figures['load_average_1min_after'] = os.getloadavg()[0]
    return figures


def main(argv=None):
    """Print the figures, then one JSON line of them."""
    argv = sys.argv[1:] if argv is None else argv
    figures = run(float(argv[0]) if argv else 12.0)
    print(f'render time per image: {figures["render_ms_per_image"]:.2f} ms '
          f'(p95 {figures["render_ms_per_image_p95"]:.2f} ms); physics step '
          f'{figures["physics_step_ms"]:.3f} ms')
    print(f'stereo pairs per second: {figures["stereo_pairs_per_s"]:.1f} '
          f'({figures["stereo_pairs_per_sim_s"]:.1f} per simulated second)')
    print(f'achieved real-time factor: {figures["real_time_factor"]:.3f} with 30 Hz stereo and '
          f'{figures["joint_states_per_s"]:.0f} joint states/s; node CPU '
          f'{figures["node_cpu_cores"]:.2f} cores')
    print(f'node CPU per simulated second: {figures["node_cpu_s_per_sim_s"]:.2f} s; load '
          f'average {figures["load_average_1min_before"]:.2f} -> '
          f'{figures["load_average_1min_after"]:.2f} on {figures["cpu_count"]} cores')
    print(f'node-reported: {figures["node_reported"]}')
    print(json.dumps(figures))
    return figures


if __name__ == '__main__':
    main()
