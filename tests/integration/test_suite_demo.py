"""The demo end to end, with a node killed in the middle: a clear report, a non-zero exit, and
still a summary, the plots and a recording that a standard MCAP reader opens and that holds
images, joint states, target points and commands."""

import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading

from mcap.reader import make_reader
import pytest
from support.rosgraph import new_domain_id, wait_for
import yaml

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope='module')
def crashed_demo(tmp_path_factory):
    out = tmp_path_factory.mktemp('demo') / 'run'
    cmd = [sys.executable, str(REPO / 'ros_ws' / 'tools' / 'demo.py'), '--scenario', 'static',
           '--duration', '30', '--out', str(out), '--domain-id', str(new_domain_id())]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED='1'))
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(
        line.rstrip('\n') for line in proc.stdout), daemon=True)
    reader.start()

    def progress():
        """Scenario seconds shown by the latest progress line."""
        for line in reversed(lines):
            match = re.match(r'\[demo\] static +([\d.]+) /', line)
            if match:
                return float(match.group(1))
        return 0.0
    try:
        wait_for(lambda: progress() >= 2.0 or proc.poll() is not None, 90.0,
                 'two seconds of the scenario')
        assert proc.poll() is None, '\n'.join(lines)
        pid = int(re.search(r'started stereo_perception \(pid (\d+)\)',
                            '\n'.join(lines)).group(1))
        os.kill(pid, signal.SIGKILL)
        code = proc.wait(120.0)
        reader.join(5.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return {'code': code, 'text': '\n'.join(lines), 'out': out, 'pid': pid}


def test_the_crash_is_reported_and_the_demo_fails(crashed_demo):
    text = crashed_demo['text']
    assert crashed_demo['code'] == 1, text
    pid = crashed_demo['pid']
    assert f'stereo_perception (pid {pid}) died: killed by signal SIGKILL (9)' in text
    assert 'stopping the others' in text
    assert '[demo] stereo_perception died: killed by signal SIGKILL (9)' in text
    description = yaml.safe_load((crashed_demo['out'] / 'scenario.yaml').read_text())
    assert description['complete'] is False
    assert 'stereo_perception crashed (-9)' in description['node_events']


def test_summary_and_plots_are_written_for_what_ran(crashed_demo):
    text, out = crashed_demo['text'], crashed_demo['out']
    assert 'pixel error (px, true target pixel vs desired' in text
    assert re.search(r'target/point 3D error \(mm\): median [\d.]+', text), text
    for name in ('image_coordinates.png', 'motors.png', 'angles.png', 'target.png',
                 'summary.txt', 'summary.json', 'README.txt', 'launch.log'):
        assert (out / name).stat().st_size > 0, name
    log = (out / 'launch.log').read_text()
    assert re.search(r'^\[sim_bridge\] +\[INFO\]', log, re.M)


def test_recording_opens_with_a_standard_reader(crashed_demo):
    bag = crashed_demo['out'] / 'recording'
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['storage_identifier'] == 'mcap'
    (mcap_name,) = meta['relative_file_paths']
    counts = {}
    with open(bag / mcap_name, 'rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        types = {ch.topic: summary.schemas[ch.schema_id].name
                 for ch in summary.channels.values()}
        for _, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    expected = {'/stereo/left/image_raw': 'sensor_msgs/msg/Image',
                '/stereo/right/image_raw': 'sensor_msgs/msg/Image',
                '/joint_states': 'sensor_msgs/msg/JointState',
                '/target/point': 'geometry_msgs/msg/PointStamped',
                '/head_controller/joint_trajectory': 'trajectory_msgs/msg/JointTrajectory',
                '/wheel_controller/joint_trajectory': 'trajectory_msgs/msg/JointTrajectory'}
    # The static scenario needs no base motion, and base goals are sent only while the base
    # must move: the base commands here are the wheel set-points.
    for topic, type_name in expected.items():
        assert types.get(topic) == type_name, topic
        assert counts.get(topic, 0) > 5, (topic, counts.get(topic))
    listed = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    assert listed == {t: counts.get(t, 0) for t in listed}
