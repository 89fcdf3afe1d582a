"""The pure parts of the flood harness (tests/support/flood.py): log kinds, the per-second
count, the log parser, and the raw re-stamping of serialized messages."""

import struct

from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import CameraInfo, Image, JointState
from support.flood import (_STAMP_OFFSET, log_excess, log_kind, max_in_window, parse_log,
                           Variant)
from trajectory_msgs.msg import JointTrajectory


def test_values_names_and_lists_make_one_kind():
    a = log_kind('base_driver', "goal dropped: frame_id 'map' is not 'base_link'")
    b = log_kind('base_driver', "goal dropped: frame_id 'odom' is not 'base_link'")
    assert a == b == 'base_driver: goal dropped: frame_id # is not #'
    assert (log_kind('x', 'stamp 100.25 s in the future') ==
            log_kind('x', 'stamp -3e-05 s in the future'))
    assert (log_kind('x', "unknown joint names ['a', 'b', 'c']") ==
            log_kind('x', "unknown joint names ['neck_yaw']"))
    assert log_kind('x', 'non-finite position of neck_pan (nan)') == \
        log_kind('x', 'non-finite position of neck_pan (inf)')


def test_different_subjects_and_loggers_are_different_kinds():
    assert log_kind('a', 'goal dropped: x') != log_kind('a', 'cmd_vel dropped: x')
    assert log_kind('stereo_perception.bad_image', 'dropped: y') != \
        log_kind('stereo_perception.encoding', 'dropped: y')
    assert log_kind('x', 'non-finite position of neck_pan (nan)') != \
        log_kind('x', 'non-finite position of neck_tilt (nan)')


def test_most_lines_in_a_second():
    assert max_in_window([]) == 0
    assert max_in_window([5.0]) == 1
    assert max_in_window([0.0, 1.0, 2.0, 3.0]) == 1
    assert max_in_window([0.0, 0.5, 1.2]) == 2
    assert max_in_window([0.0, 0.1, 0.2, 0.3]) == 4
    # A line a little short of a second after the last one counts as a second apart.
    assert max_in_window([0.0, 0.95, 1.9]) == 1
    assert max_in_window([0.0, 0.8]) == 2


def test_excess_allows_the_first_line_and_one_per_period():
    kinds = {'a': [0.0, 1.0, 2.0, 3.0], 'b': [0.0, 0.1, 0.2, 0.3, 0.4]}
    assert log_excess(kinds, span=3.5) == {'b': (5, 4)}
    assert log_excess(kinds, span=0.5) == {'a': (4, 1), 'b': (5, 1)}


def test_parse_log_reads_rcutils_lines_only():
    text = ('[INFO] [1700000000.123456789] [base_driver]: base_driver ready\n'
            'Traceback (most recent call last):\n'
            '[WARN] [1700000001.5] [stereo_perception.bad_image]: dropped: left image: x\n'
            '[ERROR] [1700000002.000000000] [sim_bridge]: head_controller: a: b\n')
    lines = parse_log(text)
    assert [(x.severity, x.logger) for x in lines] == [
        ('INFO', 'base_driver'), ('WARN', 'stereo_perception.bad_image'),
        ('ERROR', 'sim_bridge')]
    assert lines[0].wall == pytest.approx(1700000000.123456789)
    assert lines[1].message == 'dropped: left image: x'
    assert lines[2].kind == 'sim_bridge: head_controller: a: b'


@pytest.mark.parametrize('msg_type', [JointState, Image, CameraInfo, PointStamped, PoseStamped,
                                      TwistStamped, JointTrajectory])
def test_raw_restamp_sets_the_header_stamp(msg_type):
    msg = msg_type()
    msg.header.frame_id = 'base_link'
    data = bytearray(serialize_message(msg))
    struct.pack_into('<iI', data, _STAMP_OFFSET, 1234, 567_000_000)
    back = deserialize_message(bytes(data), msg_type)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (1234, 567_000_000)
    assert back.header.frame_id == 'base_link'


def test_variant_refuses_an_unknown_stamp_mode():
    with pytest.raises(ValueError, match='stamp mode'):
        Variant('x', JointState(), stamp='tomorrow')
