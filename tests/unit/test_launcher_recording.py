"""The demo's rosbag2 MCAP recording, written from synthetic messages and read back with the
standard ``mcap`` reader."""

from pathlib import Path
import sys

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped
from mcap.reader import make_reader
import numpy as np
import pytest
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Image, JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
import yaml

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / 'ros_ws'))

from tools.bag import bag_topics, BagWriter, mcap_file, read_bag  # noqa: E402
from tools.msgdefs import (DELIMITER, message_class, message_definition,  # noqa: E402
                           type_hash, type_name_of)

TYPES = ['sensor_msgs/msg/Image', 'sensor_msgs/msg/JointState', 'geometry_msgs/msg/PointStamped',
         'geometry_msgs/msg/PoseStamped', 'trajectory_msgs/msg/JointTrajectory',
         'diagnostic_msgs/msg/DiagnosticArray', 'nav_msgs/msg/Odometry',
         'sensor_msgs/msg/CameraInfo', 'rosgraph_msgs/msg/Clock', 'geometry_msgs/msg/Twist']


def stamp(t):
    return Time(sec=int(t), nanosec=int(round((t % 1) * 1e9)))


def synthetic_messages(n=30):
    """(topic, message, log time ns) of a short fake run: 30 Hz images, joints, targets."""
    rng = np.random.default_rng(7)
    out = []
    for i in range(n):
        t = 100.0 + i / 30.0
        ns = int(t * 1e9)
        img = Image(height=300, width=400, encoding='rgb8', step=1200)
        img.header.stamp = stamp(t)
        img.header.frame_id = 'left_camera_optical_frame'
        img.data = rng.integers(0, 255, 300 * 1200, dtype=np.uint8).tobytes()
        out.append(('/stereo/left/image_raw', img, ns))
        js = JointState(name=['neck_pan', 'left_wheel'], position=[0.01 * i, -0.5 * i],
                        velocity=[0.3, -15.0])
        js.header.stamp = stamp(t)
        out.append(('/joint_states', js, ns + 1000))
        pt = PointStamped()
        pt.header.stamp = stamp(t)
        pt.header.frame_id = 'base_link'
        pt.point.x, pt.point.y, pt.point.z = 1.5, 0.2 + 0.001 * i, 1.25
        out.append(('/target/point', pt, ns + 2000))
        cmd = JointTrajectory(joint_names=['left_eye_pan', 'right_eye_pan'])
        cmd.header.stamp = stamp(t)
        cmd.points = [JointTrajectoryPoint(positions=[0.1, 0.12])]
        out.append(('/head_controller/joint_trajectory', cmd, ns + 3000))
    status = DiagnosticArray(status=[DiagnosticStatus(
        name='gaze_controller', message='track',
        values=[KeyValue(key='level', value='eyes')])])
    out.append(('/gaze/status', status, int(101e9)))
    return out


@pytest.fixture(scope='module')
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp('bags') / 'demo_bag'
    messages = synthetic_messages()
    with BagWriter(path) as bag:
        for topic, msg, ns in messages:
            qos = [qos_profile_sensor_data] if 'image' in topic else None
            bag.write_message(topic, msg, ns, publish_time_ns=ns - 500, qos_profiles=qos)
    return path, messages


def test_recording_is_a_rosbag2_directory(recording):
    path, messages = recording
    assert sorted(p.name for p in path.iterdir()) == ['demo_bag_0.mcap', 'metadata.yaml']
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['demo_bag_0.mcap']
    assert info['message_count'] == len(messages)
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    assert counts == {'/stereo/left/image_raw': 30, '/joint_states': 30, '/target/point': 30,
                      '/head_controller/joint_trajectory': 30, '/gaze/status': 1}
    first = min(ns for _, _, ns in messages)
    last = max(ns for _, _, ns in messages)
    assert info['starting_time']['nanoseconds_since_epoch'] == first
    assert info['duration']['nanoseconds'] == last - first
    image_topic = next(t['topic_metadata'] for t in info['topics_with_message_count']
                       if t['topic_metadata']['name'] == '/stereo/left/image_raw')
    assert image_topic['type'] == 'sensor_msgs/msg/Image'
    assert image_topic['serialization_format'] == 'cdr'
    assert image_topic['type_description_hash'].startswith('RIHS01_')
    assert image_topic['offered_qos_profiles'][0]['reliability'] == 'best_effort'


def test_standard_reader_sees_ros2_schemas_and_channels(recording):
    path, _ = recording
    with open(mcap_file(path), 'rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    schemas = {s.name: s for s in summary.schemas.values()}
    assert set(schemas) == {'sensor_msgs/msg/Image', 'sensor_msgs/msg/JointState',
                            'geometry_msgs/msg/PointStamped',
                            'trajectory_msgs/msg/JointTrajectory',
                            'diagnostic_msgs/msg/DiagnosticArray'}
    assert all(s.encoding == 'ros2msg' for s in schemas.values())
    for ch in summary.channels.values():
        assert ch.message_encoding == 'cdr'
        assert yaml.safe_load(ch.metadata['offered_qos_profiles'])[0]['history'] == 'keep_last'
        assert ch.metadata['topic_type_hash'] == type_hash(summary.schemas[ch.schema_id].name)
    assert 'serialized_metadata' in metadata['rosbag2']
    assert yaml.safe_load(metadata['rosbag2']['serialized_metadata'])['message_count'] == 121


def test_messages_read_back_unchanged(recording):
    path, messages = recording
    back = list(read_bag(path))
    assert len(back) == len(messages)
    want = sorted(messages, key=lambda m: m[2])
    for (topic, msg, ns), (btopic, bmsg, bns) in zip(want, back):
        assert (btopic, bns) == (topic, ns)
        assert bmsg == msg
    only = list(read_bag(path, topics=['target/point']))
    assert len(only) == 30 and all(t == '/target/point' for t, _, _ in only)
    assert only[5][1].point.y == pytest.approx(0.205)


def test_publish_time_and_raw_bytes(recording):
    path, _ = recording
    with open(mcap_file(path), 'rb') as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=['/joint_states']):
            assert message.publish_time == message.log_time - 500
            js = deserialize_message(message.data, JointState)
            assert js.name == ['neck_pan', 'left_wheel']
            break


def test_bag_topics_summary(recording):
    path, _ = recording
    topics = bag_topics(path)
    assert topics['/stereo/left/image_raw'] == ('sensor_msgs/msg/Image', 30)
    assert topics['/gaze/status'] == ('diagnostic_msgs/msg/DiagnosticArray', 1)


def test_writer_refuses_a_used_directory(recording):
    path, _ = recording
    with pytest.raises(FileExistsError):
        BagWriter(path)


# -- message definitions ---------------------------------------------------------------------

def _sections(text):
    """``{type: [field names]}`` of a complete ros2msg definition (None: the top type)."""
    sections = {None: []}
    current = None
    lines = iter(text.split('\n'))
    for line in lines:
        if line == DELIMITER:
            current = next(lines).split('MSG: ', 1)[1]
            sections[current] = []
            continue
        body = line.split('#', 1)[0].strip()
        if body and '=' not in body:  # a field, not a constant
            sections[current].append(body.split()[1])
    return sections


@pytest.mark.parametrize('type_name', TYPES)
def test_definition_lists_every_nested_type_with_its_fields(type_name):
    text = message_definition(type_name)
    sections = _sections(text)
    assert sections.pop(None) == list(message_class(type_name).get_fields_and_field_types())
    # every nested type appears once, with exactly the fields of the installed class
    for nested, fields in sections.items():
        package, name = nested.split('/')
        assert fields == list(message_class(f'{package}/msg/{name}').get_fields_and_field_types())
    assert text.count('MSG: ') == len(sections)


def test_definition_of_image_matches_rosbag2_layout():
    text = message_definition('sensor_msgs/msg/Image')
    assert text.startswith('# This message contains an uncompressed image')
    header = text.index(f'\n{DELIMITER}\nMSG: std_msgs/Header\n')
    time = text.index(f'\n{DELIMITER}\nMSG: builtin_interfaces/Time\n')
    assert header < time  # depth first: Header, then the Time it holds


def test_type_names():
    assert type_name_of(PoseStamped()) == 'geometry_msgs/msg/PoseStamped'
    assert type_name_of(JointState) == 'sensor_msgs/msg/JointState'
    with pytest.raises(ValueError):
        message_class('not_a_type')
