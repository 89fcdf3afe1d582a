"""End-to-end benchmark of the running suite (all five nodes, orbit scenario).

Measured over a window of wall time while the target orbits:

* latency from the images' stamp to the head command: the gaze controller publishes each head
  command together with ``gaze/desired_pose``, stamped with its target point's stamp, which is
  the images' stamp, so every command is matched to its stereo pair. Two figures: wall time
  from the pair's arrival here to the desired pose's arrival here (the pipeline's own delay:
  perception, controller, two DDS hops), and sim time from the stamp to the clock when it
  arrived (what the robot sees, including the render and its transport);
* how much of a command's time is left when it arrives: a trajectory ends at its stamp (its
  arrival, for a zero stamp) plus its last point's ``time_from_start``; a joint_trajectory_
  controller rejects one that ends in the past. Per head and wheel command, ms, with its p1;
* rates (per wall second and per simulated second) of stereo pairs, ``target/point``, head
  commands, base goals, wheel set-points and joint states;
* the sim's real-time factor (sim clock over wall clock);
* CPU per node (user + system time from ``/proc/<pid>/stat``), in cores (1.0 = one core
  busy) and in CPU seconds per simulated second.

Run: ``. ros_ws/env.sh && python bench/bench_e2e.py [seconds]``; the last line printed is the
JSON of the figures, :func:`run` returns the same dict. The machine may be shared: the load
average is reported before and after.
"""

import json
import os
from pathlib import Path
import sys
import threading
import time

import numpy as np

REPO = Path(__file__).resolve().parents[1]
for _path in (REPO / 'ros_ws', REPO / 'tests'):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

NODES = ['sim_bridge', 'stereo_perception', 'gaze_controller', 'base_driver',
         'head_state_publisher']


def _cpu_seconds(pid):
    """User + system CPU seconds a process used so far (None once it is gone)."""
    try:
        with open(f'/proc/{pid}/stat') as stream:
            fields = stream.read().rsplit(')', 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _stats_ms(values):
    v = np.asarray(values, dtype=float) * 1e3
    if v.size == 0:
        return {'median': float('nan'), 'p99': float('nan'), 'max': float('nan'), 'n': 0}
    return {'median': float(np.median(v)), 'p99': float(np.percentile(v, 99)),
            'max': float(v.max()), 'n': int(v.size)}


class _Taps:
    """Raw subscriptions that note arrival times (wall, monotonic s) and header stamps."""

    def __init__(self, client):
        from geometry_msgs.msg import PointStamped, PoseStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Image, JointState
        from trajectory_msgs.msg import JointTrajectory

        from tools.recorder import header_stamp_ns
        self._stamp = header_stamp_ns
        self.lock = threading.Lock()
        self.events = {k: [] for k in ('left', 'right', 'point', 'head', 'goal', 'wheel',
                                       'joints', 'desired')}
        self.time_left = {'head': [], 'wheel': []}   # s left of each command on arrival
        self.clock_at = []          # (monotonic, sim s) of each event, for sim-time latency
        self.client = client
        self.recording = False
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        topics = {'left': (Image, '/stereo/left/image_raw'),
                  'right': (Image, '/stereo/right/image_raw'),
                  'point': (PointStamped, '/target/point'),
                  'head': (JointTrajectory, '/head_controller/joint_trajectory'),
                  'goal': (PoseStamped, '/base_driver/goal'),
                  'wheel': (JointTrajectory, '/wheel_controller/joint_trajectory'),
                  'joints': (JointState, '/joint_states'),
                  'desired': (JointState, '/gaze/desired_pose')}
        self.subs = [client.node.create_subscription(
            cls, name, self._callback(key), qos, raw=True)
            for key, (cls, name) in topics.items()]

    def _callback(self, key):
        def on_message(data):
            if not self.recording:
                return
            now = time.monotonic()
            sim = self.client.sim_time
            with self.lock:
                self.events[key].append((now, self._stamp(data) * 1e-9, sim))
            if key in self.time_left and sim is not None:
                self.time_left[key].append(self._time_left(data, sim))
        return on_message

    @staticmethod
    def _time_left(data, sim):
        from rclpy.serialization import deserialize_message
        from trajectory_msgs.msg import JointTrajectory
        msg = deserialize_message(data, JointTrajectory)
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        last = msg.points[-1].time_from_start if msg.points else None
        tfs = 0.0 if last is None else last.sec + 1e-9 * last.nanosec
        return tfs if stamp == 0.0 else stamp + tfs - sim


def run(seconds=15.0, scenario='orbit', domain=None):
    """Run the suite for ``seconds`` of wall time (after start-up); returns the figures."""
    from std_srvs.srv import Trigger
    from support.rosgraph import new_domain_id

    from launcher.suite import node_specs
    from launcher.supervisor import Supervisor
    from tools.demo import wait_until_ready
    from tools.recorder import GraphClient

    domain = new_domain_id() if domain is None else domain
    figures = {'benchmark': 'end-to-end suite', 'scenario': scenario,
               'cpu_count': os.cpu_count(), 'load_average_1min_before': os.getloadavg()[0]}
    log = []
    specs = node_specs(NODES, params={'sim_bridge': {'scenario': scenario}},
                       env={'ROS_DOMAIN_ID': str(domain)})
    sup = Supervisor(specs, sink=log.append)
    client = GraphClient(domain, name='bench_e2e')
    try:
        sup.start_background()
        problem = wait_until_ready(client, sup, NODES, 60.0, [('/sim_bridge/reset', Trigger)])
        if problem:
            raise RuntimeError(f'{problem}\n' + '\n'.join(log[-40:]))
        taps = _Taps(client)
        deadline = time.monotonic() + 20.0
        while not all(s.get_publisher_count() for s in taps.subs[:4]):
            if time.monotonic() > deadline:
                raise RuntimeError('the bench taps found no publishers')
            time.sleep(0.05)
        client.call('/sim_bridge/reset', Trigger)
        time.sleep(3.0)   # the orbit's lead-in, the first saccade and the head turn pass
        pids = sup.pids()
        cpu0 = {n: _cpu_seconds(pid) for n, pid in pids.items()}
        wall0, sim0 = time.monotonic(), client.sim_time
        taps.recording = True
        time.sleep(seconds)
        taps.recording = False
        wall1, sim1 = time.monotonic(), client.sim_time
        cpu1 = {n: _cpu_seconds(pid) for n, pid in pids.items()}
        crashed = sup.failed or set(sup.pids()) != set(pids)
    finally:
        sup.shutdown()
        client.close()
    if crashed:
        raise RuntimeError('a node died during the benchmark:\n' + '\n'.join(log[-40:]))

    wall, sim = wall1 - wall0, sim1 - sim0
    ev = {k: list(v) for k, v in taps.events.items()}
    figures['wall_s'] = wall
    figures['sim_s'] = sim
    figures['real_time_factor'] = sim / wall

    # stereo pairs: stamps seen on both image topics; arrival = the later of the two
    left = {round(s, 6): t for t, s, _ in ev['left']}
    right = {round(s, 6): t for t, s, _ in ev['right']}
    pairs = {s: max(t, right[s]) for s, t in left.items() if s in right}
    rates = {'stereo_pairs': len(pairs), 'target_point': len(ev['point']),
             'head_commands': len(ev['head']), 'base_goals': len(ev['goal']),
             'wheel_setpoints': len(ev['wheel']), 'joint_states': len(ev['joints'])}
    figures['rates_hz'] = {k: n / wall for k, n in rates.items()}
    figures['rates_per_sim_s'] = {k: n / sim for k, n in rates.items()}

    wall_lat, sim_lat, unmatched = [], [], 0
    for t_cmd, stamp, sim_at in ev['desired']:
        t_pair = pairs.get(round(stamp, 6))
        if t_pair is None:
            unmatched += 1
            continue
        wall_lat.append(t_cmd - t_pair)
        if sim_at is not None:
            sim_lat.append(sim_at - stamp)
    figures['latency_image_to_head_command_wall_ms'] = _stats_ms(wall_lat)
    figures['latency_stamp_to_head_command_sim_ms'] = _stats_ms(sim_lat)
    figures['head_commands_matched_to_images'] = (len(wall_lat) / len(ev['desired'])
                                                  if ev['desired'] else float('nan'))
    if ev['desired'] and not wall_lat:
        figures['note'] = ('desired poses do not carry the stamp of their images: latency not '
                           'measurable by matching')
    for key, left in taps.time_left.items():
        v = np.asarray(left, dtype=float) * 1e3
        figures[f'{key}_command_time_left_ms'] = (
            {'p1': float(np.percentile(v, 1)), 'median': float(np.median(v)),
             'min': float(v.min()), 'n': int(v.size)} if v.size else {'n': 0})

    cpu = {}
    for name in pids:
        if cpu0.get(name) is None or cpu1.get(name) is None:
            continue
        used = cpu1[name] - cpu0[name]
        cpu[name] = {'cores': used / wall, 'cpu_s_per_sim_s': used / sim if sim > 0 else None}
    figures['cpu'] = cpu
    figures['cpu_total_cores'] = sum(c['cores'] for c in cpu.values())
    figures['load_average_1min_after'] = os.getloadavg()[0]
    return figures


def main(argv=None):
    """Print a short table and the JSON line of the figures."""
    argv = sys.argv[1:] if argv is None else argv
    figures = run(float(argv[0]) if argv else 15.0)
    lat = figures['latency_image_to_head_command_wall_ms']
    print(f"latency images -> head command: median {lat['median']:.1f} ms, "
          f"p99 {lat['p99']:.1f} ms (wall, n = {lat['n']})")
    print(f"real-time factor {figures['real_time_factor']:.2f}")
    for key in ('head', 'wheel'):
        left = figures[f'{key}_command_time_left_ms']
        if left['n']:
            print(f"{key} command time left on arrival: p1 {left['p1']:.1f} ms, median "
                  f"{left['median']:.1f} ms, min {left['min']:.1f} ms (n = {left['n']})")
    for key, value in figures['rates_hz'].items():
        print(f'  {key:16s} {value:7.1f} Hz   ({figures["rates_per_sim_s"][key]:.1f} per sim s)')
    for name, c in figures['cpu'].items():
        print(f"  cpu {name:21s} {100 * c['cores']:5.1f} % of a core")
    print(json.dumps(figures))
    return 0


if __name__ == '__main__':
    sys.exit(main())
