"""One run of the gaze rig's static and orbit scenarios, in a process of its own; prints the
figures as one JSON line on stdout. Or a count of the images that reach a host.

A process of its own because Fast DDS reads its XML profile once per process: a probe that is
to talk over the two-host transports (``config/fastdds_two_hosts.xml``) cannot share the test
process with probes of other tests. ``python -m support.tracking_run SPEC`` (with ``tests/`` on
the Python path) takes SPEC as JSON:

* ``launch``: per node, :class:`support.rosgraph.NodeProcess` arguments (``prefix``, ``env``),
  given to :class:`support.gaze_rig.Rig`;
* ``orbit_duration``: simulated seconds of the orbit scenario measured (from its reset).

The errors are those of ``test_gaze_hierarchy`` (ground truth, ``symmetric`` policy): static
is the largest error over the last second of 3 s from the reset, orbit the 95th percentile.
The ROS domain is the first of ``$TEST_DOMAIN_BASE`` (the caller passes one of its own).

``{"mode": "count_images", "domain": D, "seconds": S}`` subscribes to ``stereo/left/image_raw``
(best effort, as the sensor-data profile) for S s of simulated time (``/clock``) and prints the
window (s) and the header stamps (s) of the images received.
"""

import json
import signal
import sys

from head_kinematics.ros_utils import stamp_to_sec
import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image

from .gaze_rig import inside_both, rejections, Rig, stamp
from .rosgraph import node_parameters, Probe, wait_for, wait_for_time

CAMERA_RATE = node_parameters('sim_bridge')['camera_rate']  # Hz
IMAGE_TOPIC = 'stereo/left/image_raw'
#: Image counters: a second of images (the callbacks only note the stamp), best effort as the
#: sensor-data profile that stereo_perception subscribes with.
BEST_EFFORT_IMAGE_QOS = QoSProfile(depth=30, reliability=ReliabilityPolicy.BEST_EFFORT)


class StampCounter:
    """Header stamps (s) of the images one subscription received; keeps no image."""

    def __init__(self, node, qos):
        self.stamps = []
        self.subscription = node.create_subscription(
            Image, IMAGE_TOPIC, lambda msg: self.stamps.append(stamp(msg)), qos)


def count_images(spec):
    """The second process: a best-effort image subscription over ``seconds`` of simulated time
    (from ``/clock``); the window and the stamps received in it."""
    probe = Probe(spec['domain'], name='image_counter')
    try:
        clock = probe.recorder(Clock, '/clock', keep=10)
        images = StampCounter(probe.node, BEST_EFFORT_IMAGE_QOS)
        wait_for(lambda: images.subscription.get_publisher_count() >= 1, 30.0,
                 f'a publisher of {IMAGE_TOPIC}')
        clock.wait(1, timeout=30.0)

        def now():
            return stamp_to_sec(clock.last().clock)
        t0 = now() + 0.5  # the subscription matched well before
        t1 = t0 + spec['seconds']
        wait_for_time(now, t1 + 0.2, f'{spec["seconds"]} s of images')
        return {'t0': t0, 't1': t1, 'stamps': list(images.stamps)}
    finally:
        probe.close()


def received_share(stamps, t0, t1):
    """Share of the images stamped in [t0, t1] (s) that arrived (camera at CAMERA_RATE)."""
    expected = int(round((t1 - t0) * CAMERA_RATE))
    got = len({round(t, 4) for t in stamps if t0 <= t < t1})
    return got / expected


def measure(rig, spec):
    figures = {'domain': rig.domain}
    t0 = rig.reset('static')
    t1 = rig.wait_sim(3.0)
    eu, ev = rig.samples(t0, t1).window(t1 - 1.0).errors('symmetric')
    status = rig.status_values(t1 - 1.0)
    figures['static'] = {
        'max_u': float(eu.max()), 'max_v': float(ev.max()),
        'tracking_with_eyes': bool(status) and all(
            v['mode'] == 'track' and v['level'] == 'eyes' for v in status)}

    t0 = rig.reset('orbit')
    t1 = rig.wait_sim(spec['orbit_duration'])
    s = rig.samples(t0 + 0.2, t1)
    eu, ev = s.errors('symmetric')
    figures['orbit'] = {
        'p95_u': float(np.percentile(eu, 95)), 'p95_v': float(np.percentile(ev, 95)),
        'max_u': float(eu.max()), 'max_v': float(ev.max()), 'samples': len(s),
        'inside_both': float(inside_both(s).mean()),
        'base_turn_deg': float(np.degrees(s.yaw[-1] - s.yaw[0])),
        # Stereo pairs triangulated (target/point), as a share of the pairs the cameras took.
        'pairs_share': received_share([stamp(m) for m in rig.points.snapshot()], t0 + 0.2, t1),
        'rejections': rejections(rig.stats, rig.now())}
    return figures


def main(argv):
    spec = json.loads(argv[1])
    # SIGTERM from the test (a timeout) ends the run through the finally clauses below.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(3))
    if spec.get('mode') == 'count_images':
        print(json.dumps(count_images(spec)), flush=True)
        return 0
    rig = Rig(name='tracking_run_probe', launch=spec.get('launch'))
    try:
        figures = measure(rig, spec)
    finally:
        codes = rig.close()
    figures['exit_codes'] = codes
    print(json.dumps(figures), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
