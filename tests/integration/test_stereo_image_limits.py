"""stereo_perception refuses an image too large to decode from its header, and keeps working.

The node runs with ``max_image_pixels`` at the suite's own 400 x 300 (so that a moderately
larger image, cheap to build here, is over the limit) on wall time, fed by a probe. A camera
whose camera_info announces the larger size and then sends such images (with their data, or a
header alone claiming 10000 x 10000 px) gets them back as ``image_too_large`` naming the size
and the limit, however its camera_info agrees; a good pair sent after them is triangulated as
before.
"""

import array

import numpy as np
import pytest
from sensor_msgs.msg import Image
from support.rosgraph import NodeProcess, new_domain_id, Probe, wait_for
from support.stereo_inputs import (HEIGHT, joint_state, MODEL, outcomes, SIDES, stamped,
                                   stereo_images, StereoProbe, TARGET, WIDTH)

from head_kinematics.ros_utils import image_from_array, sec_to_stamp

pytestmark = pytest.mark.integration

TIMEOUT = 10.0
LIMIT = WIDTH * HEIGHT


@pytest.fixture(scope='module')
def rig():
    domain = new_domain_id()
    node = NodeProcess('stereo_perception', 'stereo_perception', domain,
                       params={'use_sim_time': False, 'reliable_images': True,
                               'warning_period': 0.0, 'max_image_pixels': LIMIT})
    probe = Probe(domain, name='image_limits_probe')
    try:
        io = StereoProbe(probe, sim_time=False)
        yield probe, node, io
    finally:
        probe.close()
        code = node.stop()
        out = node.output()
        assert code == 0, out
        assert 'Traceback' not in out, out


def now(probe):
    return probe.node.get_clock().now().nanoseconds * 1e-9


def oversized(stamp, width, height):
    """Both cameras' rgb8 images of ``width`` x ``height`` px with all their data."""
    img = np.full((height, width, 3), 110, np.uint8)
    return {s: image_from_array(img, sec_to_stamp(stamp), MODEL.camera[s].frame)
            for s in SIDES}


def header_only(stamp, width, height):
    """Both cameras' rgb8 images whose header claims ``width`` x ``height`` px with 12 bytes
    of data behind it: the size of a huge image without its allocation."""
    msgs = {}
    for s in SIDES:
        msg = Image(width=width, height=height, encoding='rgb8', step=3 * width)
        msg.header.stamp = sec_to_stamp(stamp)
        msg.header.frame_id = MODEL.camera[s].frame
        msg.data = array.array('B', bytes(12))
        msgs[s] = msg
    return msgs


def refused(io, t, images):
    """Publish ``images`` at ``t``; the two statuses, once both came."""
    io.publish_images(images)
    wait_for(lambda: len(outcomes(io.status, t)) >= 2, TIMEOUT, f'status at {t}')
    return [st for msg in stamped(io.status, t) for st in msg.status]


def triangulates(io, probe):
    """A good pair (camera_info, joint states around it, images) gives target/point."""
    for _ in range(5):
        t = now(probe)
        io.camera_infos()
        for dt in (-0.03, -0.01, 0.01, 0.03):
            io.joints.publish(joint_state(t + dt))
        io.publish_images(stereo_images(t))
        try:
            wait_for(lambda t=t: stamped(io.point, t), 3.0, f'target/point at {t}')
        except TimeoutError:
            continue     # the camera_info came after the images: the next pair has it
        (msg,) = stamped(io.point, t)
        got = np.array([msg.point.x, msg.point.y, msg.point.z])
        assert np.linalg.norm(got - TARGET) < 0.01, got
        return t
    raise AssertionError(f'no target/point: statuses {outcomes(io.status, t)}')


@pytest.mark.parametrize('size, build', [
    ((480, 360), oversized),           # 1.44 times the limit, its 518 kB of data sent
    ((10000, 10000), header_only),     # 833 times the limit, as the header claims
], ids=['480x360 with data', '10000x10000 header'])
def test_an_image_over_max_image_pixels_is_refused_by_size_and_the_node_goes_on(rig, size,
                                                                                build):
    probe, node, io = rig
    triangulates(io, probe)          # the camera_info is in: a refusal is not about it
    width, height = size
    # The camera says it is that large: without the limit the images would be decoded.
    io.camera_infos(width=width, height=height)
    t = now(probe)
    for status in refused(io, t, build(t, width, height)):
        values = {kv.key: kv.value for kv in status.values}
        assert values['outcome'] == 'image_too_large', (values, status.message)
        assert f'{width} x {height} px' in status.message
        assert f'max_image_pixels {LIMIT} px' in status.message
    assert io.outputs(t) == []
    wait_for(lambda: f'{width} x {height} px' in node.output(), TIMEOUT, 'the warning')
    assert 'stereo_perception.image_too_large' in node.output()
    triangulates(io, probe)
    assert node.alive()


def test_an_image_at_the_limit_is_used(rig):
    probe, _, io = rig
    t = triangulates(io, probe)      # 400 x 300 = max_image_pixels exactly
    assert outcomes(io.status, t) == ['ok']
