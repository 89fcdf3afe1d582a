"""Benchmark of stereo_perception: time per stereo pair, latency through the real topics.

Two parts:

* in-process, on simulator-rendered 400 x 300 pairs (SimWorld, random head poses, target
  0.6-3.0 m away in both views): the time for detection of both images + joint interpolation +
  triangulation per pair (``StereoPerception.add_image`` twice), split into detection and
  triangulation, for the colour-blob detector (targets: median <= 5 ms, p99 <= 10 ms) and for
  the checkerboard detector (board present / absent);
* the installed ``stereo_perception`` executable on wall time: a probe publishes joint states
  (100 Hz) and stereo pairs + camera_info (30 Hz) stamped with the wall clock and measures,
  for each ``target/point``, the wall time of its arrival minus the images' stamp. Run once
  with the default sensor-data subscriptions and once with ``reliable_images``; the fraction
  of pairs that produced a point is reported too (best effort may lose an image of a pair).

Run: ``. ros_ws/env.sh && python bench/bench_perception.py [seconds]``. The last line printed is
a JSON object of the figures; :func:`run` returns the same dict.
"""

from collections import Counter
import json
import os
from pathlib import Path
import sys
import threading
import time

import numpy as np

REPO = Path(__file__).resolve().parents[1]
for path in (REPO / 'tests', REPO / 'src' / 'sim_bridge', REPO / 'src' / 'head_kinematics',
             REPO / 'src' / 'stereo_perception'):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

MEDIAN_TARGET_MS = 5.0
P99_TARGET_MS = 10.0


def _stats(ms):
    ms = np.asarray(ms, dtype=float)
    if ms.size == 0:
        return {'median': float('nan'), 'p99': float('nan'), 'max': float('nan'), 'n': 0}
    return {'median': float(np.median(ms)), 'p99': float(np.percentile(ms, 99)),
            'max': float(ms.max()), 'n': int(ms.size)}


def render_pairs(target_type, n, seed, range_max=3.0, margin=20.0):
    """``n`` rendered ``(q, left, right)`` scenes with the target visible in both images."""
    from head_kinematics.robot_model import HeadModel
    from head_kinematics.transforms import transform_point
    from sim_bridge.world import SimWorld
    from stereo_perception.scenes import random_scene
    model = HeadModel()
    world = SimWorld(target_type=target_type)
    rng = np.random.default_rng(seed)
    out = []
    try:
        for _ in range(n):
            sc = random_scene(model, rng, range_max=range_max, margin=margin)
            world.set_head_joint_positions(sc.q)
            world.set_target_position(transform_point(world.base2world(), sc.point))
            out.append((sc.q, *world.render_stereo()))
    finally:
        world.close()
    return out


def time_pipeline(detector, pairs, repeat=3):
    """Per-pair ms of the whole pipeline, of detection alone (both images) and of the camera
    poses + triangulation alone."""
    from head_kinematics.description import HEAD_JOINTS
    from head_kinematics.robot_model import HeadModel
    from stereo_perception.pipeline import SIDES, StereoPerception
    from stereo_perception.triangulation import triangulate
    model = HeadModel()
    perception = StereoPerception(detector, model)
    for side in SIDES:
        perception.set_camera_info(side, model.K[side].ravel(), [0.0] * 5, 400, 300)
    cams = [perception.intrinsics[s] for s in SIDES]
    total, detect, tri, found = [], [], [], 0
    stamp = 1.0
    for _ in range(repeat):
        for q, left, right in pairs:
            stamp += 0.1
            perception.add_joint_state(stamp - 0.005, dict(zip(HEAD_JOINTS, q)))
            perception.add_joint_state(stamp + 0.005, dict(zip(HEAD_JOINTS, q)))
            t0 = time.perf_counter()
            perception.add_image('left', stamp, left)
            _, outs = perception.add_image('right', stamp, right)
            total.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            dl, dr = detector.detect(left), detector.detect(right)
            detect.append(time.perf_counter() - t0)
            if outs and outs[0].ok:
                found += 1
                t0 = time.perf_counter()
                poses = model.camera_poses(perception.buffer.lookup(stamp).positions)
                triangulate(dl.uv, dr.uv, cams[0], cams[1], *poses)
                tri.append(time.perf_counter() - t0)
    return {'total_ms': _stats(np.array(total) * 1e3), 'detect_ms': _stats(np.array(detect) * 1e3),
            'triangulate_ms': _stats(np.array(tri) * 1e3), 'found_fraction': found / len(total)}


def bench_in_process(n=60, seed=5):
    """Processing time per stereo pair for both detectors."""
    from stereo_perception.detectors import CheckerboardDetector, ColorBlobDetector
    spheres = render_pairs('sphere', n, seed)
    boards = render_pairs('checkerboard', max(10, n // 3), seed, range_max=1.6, margin=60.0)
    color = time_pipeline(ColorBlobDetector(), spheres)
    board = time_pipeline(CheckerboardDetector(), boards)
    # The checkerboard search is slowest when there is no board to find.
    no_board = time_pipeline(CheckerboardDetector(), spheres[:max(10, n // 3)], repeat=1)
    return {'color_blob': color, 'checkerboard': board, 'checkerboard_absent': no_board}


def bench_latency(seconds=4.0, reliable=False, rate=30.0):
    """Latency (ms, wall) from the images' stamp to target/point arrival, through topics."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import CameraInfo, Image, JointState
    from support.rosgraph import NodeProcess, new_domain_id, Probe, wait_for

    from head_kinematics.description import ALL_JOINTS
    from head_kinematics.robot_model import HeadModel
    from head_kinematics.ros_utils import image_from_array, sec_to_stamp, stamp_to_sec

    model = HeadModel()
    # A still head looking at a still target: every pair gives a point unless something is
    # lost on the way.
    q, left, right = render_pairs('sphere', 1, seed=9)[0]
    domain = new_domain_id()
    node = NodeProcess('stereo_perception', 'stereo_perception', domain,
                       params={'use_sim_time': False, 'reliable_images': reliable},
                       name='stereo_perception')
    probe = Probe(domain, name='bench_perception_probe')
    latencies, outcomes, lock = {}, Counter(), threading.Lock()

    def on_point(msg):
        now = time.time()
        with lock:
            latencies[stamp_to_sec(msg.header.stamp)] = now - stamp_to_sec(msg.header.stamp)

    def on_status(msg):
        with lock:
            for st in msg.status:
                outcomes.update(kv.value for kv in st.values if kv.key == 'outcome')

    reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    sub = probe.node.create_subscription(PointStamped, 'target/point', on_point, reliable)
    status_sub = probe.node.create_subscription(DiagnosticArray, 'stereo_perception/status',
                                                on_status, reliable)
    pub_joint = probe.publisher(JointState, 'joint_states')
    pub_img = {s: probe.publisher(Image, f'stereo/{s}/image_raw') for s in ('left', 'right')}
    pub_info = {s: probe.publisher(CameraInfo, f'stereo/{s}/camera_info')
                for s in ('left', 'right')}
    sent = []
    try:
        for pub in [pub_joint, *pub_img.values(), *pub_info.values()]:
            probe.wait_for_subscribers(pub)
        for s in (sub, status_sub):
            wait_for(lambda s=s: s.get_publisher_count() >= 1, 20.0, f'{s.topic_name} publisher')

        def joint_msg(stamp, q):
            msg = JointState(name=list(ALL_JOINTS))
            msg.header.stamp = sec_to_stamp(stamp)
            msg.position = [float(v) for v in q] + [0.0, 0.0]
            msg.velocity = [0.0] * 8
            return msg

        start = time.time()
        next_pair, k = start, -1
        while time.time() - start < seconds:
            now = time.time()
            pair_due = now >= next_pair
            if pair_due:
                k += 1
                next_pair += 1.0 / rate
            # Joint states at about 100 Hz; a pair goes out with the joint state of its instant
            # already sent, as a robot's drivers do.
            pub_joint.publish(joint_msg(now, q))
            if pair_due:
                for side, img in (('left', left), ('right', right)):
                    info = CameraInfo(width=400, height=300, distortion_model='plumb_bob')
                    info.header.stamp = sec_to_stamp(now)
                    info.k = [float(v) for v in model.K[side].ravel()]
                    info.d = [0.0] * 5
                    pub_info[side].publish(info)
                    pub_img[side].publish(image_from_array(img, sec_to_stamp(now),
                                                           model.camera[side].frame))
                sent.append(now)
            time.sleep(0.01)
        time.sleep(0.5)
    finally:
        probe.close()
        node.stop()
    with lock:
        lat = np.array([v for t, v in latencies.items() if t >= sent[0]]) * 1e3
    # The first pairs wait for the node's warm-up (caches, first camera_info): skip 5.
    warm = lat[5:] if lat.size > 10 else lat
    return {'latency_ms': _stats(warm), 'pairs_sent': len(sent),
            'points_received': int(lat.size),
            'delivered_fraction': float(lat.size / max(len(sent), 1)),
            'outcomes': dict(outcomes)}


def run(seconds=4.0):
    """All figures as a dict."""
    # The machine is shared: the load says how much of a figure is this code.
    figures = {'load_average_before': list(os.getloadavg()), 'in_process': bench_in_process()}
    figures['latency_sensor_qos'] = bench_latency(seconds, reliable=False)
    figures['latency_reliable'] = bench_latency(seconds, reliable=True)
    figures['load_average_after'] = list(os.getloadavg())
    c = figures['in_process']['color_blob']['total_ms']
    figures['meets_targets'] = bool(c['median'] <= MEDIAN_TARGET_MS and
                                    c['p99'] <= P99_TARGET_MS)
    return figures


def main(argv=None):
    """Print the figures as a table, then one JSON line of them."""
    argv = sys.argv[1:] if argv is None else argv
    figures = run(float(argv[0]) if argv else 4.0)
    ip = figures['in_process']
    print(f'load average (1, 5, 15 min) before {figures["load_average_before"]}, after '
          f'{figures["load_average_after"]} on {os.cpu_count()} cores')
    print(f'{"per stereo pair (400 x 300)":<40}{"median ms":>10}{"p99 ms":>10}{"max ms":>10}'
          f'{"n":>6}')
    for name, key in (('colour blob: detect + triangulate', 'color_blob'),
                      ('checkerboard: detect + triangulate', 'checkerboard'),
                      ('checkerboard, no board in view', 'checkerboard_absent')):
        s = ip[key]['total_ms']
        print(f'{name:<40}{s["median"]:10.2f}{s["p99"]:10.2f}{s["max"]:10.2f}{s["n"]:6d}')
        for label, part in (('  detection (both images)', 'detect_ms'),
                            ('  poses + triangulation', 'triangulate_ms')):
            d = ip[key][part]
            if d['n']:
                print(f'{label:<40}{d["median"]:10.2f}{d["p99"]:10.2f}{d["max"]:10.2f}'
                      f'{d["n"]:6d}')
    print(f'colour blob targets: median <= {MEDIAN_TARGET_MS} ms, p99 <= {P99_TARGET_MS} ms: '
          f'{"met" if figures["meets_targets"] else "NOT met"}')
    print(f'\n{"images stamp -> target/point (wall)":<40}{"median ms":>10}{"p99 ms":>10}'
          f'{"max ms":>10}{"pairs":>8}{"points":>8}')
    for name, key in (('sensor-data QoS (default)', 'latency_sensor_qos'),
                      ('reliable_images', 'latency_reliable')):
        s = figures[key]['latency_ms']
        print(f'{name:<40}{s["median"]:10.2f}{s["p99"]:10.2f}{s["max"]:10.2f}'
              f'{figures[key]["pairs_sent"]:8d}{figures[key]["points_received"]:8d}')
        print(f'  outcomes reported: {figures[key]["outcomes"]}')
    print(json.dumps(figures))
    return figures


if __name__ == '__main__':
    main()
