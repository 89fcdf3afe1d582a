"""The single robot description carries the numbers of docs/robot.md, and the URDF follows it."""

import math
import os
from pathlib import Path
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest
import yaml

from head_kinematics.description import (ALL_JOINTS, HEAD_JOINTS, load_description, main,
                                         MOCK_HARDWARE, urdf_from_description, WHEEL_JOINTS)

REPO = Path(__file__).resolve().parents[2]
SPEC = REPO / 'docs' / 'robot.md'
DEG = math.pi / 180.0

# docs/robot.md, transcribed: (range deg, max speed deg/s, step deg).
SPEC_JOINTS = {
    'neck_pan': (30.0, 43.2, 0.072),
    'neck_tilt': (30.0, 43.2, 0.072),
    'left_eye_pan': (45.0, 200.0, 0.072),
    'left_eye_tilt': (45.0, 200.0, 0.072),
    'right_eye_pan': (45.0, 200.0, 0.072),
    'right_eye_tilt': (45.0, 200.0, 0.072),
}


@pytest.fixture(scope='module')
def desc():
    return load_description(REPO / 'config' / 'robot.yaml')


def test_joint_ranges_speeds_and_steps_match_robot_md(desc):
    for name, (range_deg, speed_deg, step_deg) in SPEC_JOINTS.items():
        j = desc.joint(name)
        assert j.lower == pytest.approx(-range_deg * DEG, abs=1e-12)
        assert j.upper == pytest.approx(range_deg * DEG, abs=1e-12)
        assert j.max_velocity == pytest.approx(speed_deg * DEG, abs=1e-12)
        assert j.step == pytest.approx(step_deg * DEG, abs=1e-15)


def test_acceleration_ramps_are_the_documented_choice(desc):
    for name in HEAD_JOINTS:
        expected = 200.0 if name.startswith('neck') else 2000.0
        assert desc.joint(name).max_acceleration == pytest.approx(expected * DEG, rel=1e-12)


def test_geometry_matches_robot_md(desc):
    assert desc.base.wheel_separation == pytest.approx(0.40)
    assert desc.base.wheel_diameter == pytest.approx(0.15)
    # 13.3 rad/s is 1.0 m/s at the rim of a 0.15 m wheel.
    assert desc.base.wheel_max_velocity * desc.base.wheel_radius == pytest.approx(1.0, abs=0.01)
    assert desc.base.max_linear_velocity == pytest.approx(1.0)
    assert desc.joint('neck_pan').xyz == pytest.approx((0.0, 0.0, 1.05))
    assert desc.joint('neck_tilt').xyz == pytest.approx((0.0, 0.0, 0.0))
    assert desc.joint('left_eye_pan').xyz == pytest.approx((0.0, 0.150, 0.200))
    assert desc.joint('right_eye_pan').xyz == pytest.approx((0.0, -0.150, 0.200))
    for side in ('left', 'right'):
        assert desc.joint(f'{side}_eye_tilt').xyz == pytest.approx((0.0, 0.0, 0.0))
        assert desc.cameras[side].xyz == pytest.approx((0.03, 0.0, 0.0))
    for name in HEAD_JOINTS:
        axis = (0.0, 0.0, 1.0) if name.endswith('pan') else (0.0, 1.0, 0.0)
        assert desc.joint(name).axis == pytest.approx(axis)


def test_cameras_match_robot_md(desc):
    for side in ('left', 'right'):
        c = desc.cameras[side]
        assert (c.width, c.height) == (400, 300)
        assert (c.fx, c.fy, c.cx, c.cy) == (350.0, 350.0, 199.5, 149.5)
        assert c.rate == 30.0
        assert c.frame == f'{side}_camera_optical_frame'


def test_docs_robot_md_gives_the_numbers_of_the_description(desc):
    text = SPEC.read_text(encoding='utf-8')
    for needle in ('D_r = 0.40 m', 'd_w = 0.15 m', '1.05 m above', '±d_x = ±0.150 m',
                   'd_y = 0.200 m', '0.03 m in front', 'f_x = f_y = 350 px', 'c_x = 199.5',
                   'c_y = 149.5', '400 x 300'):
        assert needle in text, needle
    rows = re.findall(r'^\| `(\w+)`(?:, `(\w+)`)? \| revolute.*?\| ±(\d+)° \| ([\d.]+)°/s \| '
                      r'([\d.]+)°', text, flags=re.M)
    seen = {}
    for first, second, rng, speed, step in rows:
        for name in filter(None, (first, second)):
            seen[name] = (float(rng), float(speed), float(step))
    for name, values in SPEC_JOINTS.items():
        assert seen[name] == values, name
        joint = desc.joint(name)
        assert (joint.upper / DEG, joint.max_velocity / DEG, joint.step / DEG) == \
            pytest.approx(values), name


def test_urdf_is_generated_from_the_description(desc):
    committed = (REPO / 'config' / 'robot.urdf').read_text(encoding='utf-8')
    assert committed == urdf_from_description(desc), (
        'config/robot.urdf is stale: regenerate it with python -m head_kinematics.description')
    root = ET.fromstring(committed)
    joints = {j.get('name'): j for j in root.findall('joint')}
    for name in HEAD_JOINTS:
        limit = joints[name].find('limit')
        assert float(limit.get('lower')) == desc.joint(name).lower
        assert float(limit.get('velocity')) == desc.joint(name).max_velocity
    for name in WHEEL_JOINTS:
        assert joints[name].get('type') == 'continuous'
    links = {link.get('name') for link in root.iter('link')}
    assert {'base_link', 'neck_pan_link', 'neck_tilt_link', 'left_camera_optical_frame',
            'right_camera_optical_frame'} <= links


def test_invalid_description_is_refused(tmp_path):
    text = (REPO / 'config' / 'robot.yaml').read_text()
    bad = tmp_path / 'robot.yaml'
    bad.write_text(text.replace('step: 0.0012566370614359172', 'step: -1.0', 1))
    with pytest.raises(ValueError, match='neck_pan.step'):
        load_description(bad)


# -- ros2_control ------------------------------------------------------------------------------

def interfaces(joint, kind):
    """``{interface: {param: text}}`` of a ``<ros2_control>`` joint's command or state side."""
    return {i.get('name'): {p.get('name'): p.text for p in i.findall('param')}
            for i in joint.findall(f'{kind}_interface')}


def ros2_control(root):
    (block,) = root.findall('ros2_control')
    return block


def test_ros2_control_block_lists_every_joint_with_its_interfaces(desc):
    root = ET.fromstring((REPO / 'config' / 'robot.urdf').read_text(encoding='utf-8'))
    block = ros2_control(root)
    assert block.get('type') == 'system' and block.get('name')
    assert block.find('hardware/plugin').text == 'mock_components/GenericSystem'
    params = {p.get('name'): p.text for p in block.findall('hardware/param')}
    assert params == {'calculate_dynamics': 'true'}   # the wheels' velocity states
    joints = {j.get('name'): j for j in block.findall('joint')}
    assert list(joints) == list(ALL_JOINTS)
    urdf_joints = {j.get('name'): j for j in root.findall('joint')}
    for name in HEAD_JOINTS:
        command = interfaces(joints[name], 'command')
        assert list(command) == ['position']
        assert float(command['position']['min']) == desc.joint(name).lower
        assert float(command['position']['max']) == desc.joint(name).upper
        assert float(command['position']['min']) == float(
            urdf_joints[name].find('limit').get('lower'))
        # steppers report position only
        assert interfaces(joints[name], 'state') == {'position': {'initial_value': '0.0'}}
    for name in WHEEL_JOINTS:
        assert interfaces(joints[name], 'command') == {'position': {}}   # continuous: no limits
        assert interfaces(joints[name], 'state') == {
            'position': {'initial_value': '0.0'}, 'velocity': {'initial_value': '0.0'}}


def test_hardware_plugin_is_selectable(desc, tmp_path):
    block = ros2_control(ET.fromstring(urdf_from_description(
        desc, 'acme_head/StepperSystem', {'port': '/dev/ttyUSB0'})))
    assert block.find('hardware/plugin').text == 'acme_head/StepperSystem'
    # the mock's calculate_dynamics is not passed to another plugin
    assert {p.get('name'): p.text for p in block.findall('hardware/param')} == {
        'port': '/dev/ttyUSB0'}
    assert len(block.findall('joint')) == 8
    assert not ET.fromstring(urdf_from_description(desc, None)).findall('ros2_control')
    # and from the command line
    out = tmp_path / 'robot.urdf'
    main([str(out), str(REPO / 'config' / 'robot.yaml'), '--hardware-plugin',
          'acme_head/StepperSystem', '--hardware-param', 'port=/dev/ttyACM0'])
    block = ros2_control(ET.fromstring(out.read_text(encoding='utf-8')))
    assert block.find('hardware/plugin').text == 'acme_head/StepperSystem'
    assert block.find('hardware/param').text == '/dev/ttyACM0'
    main([str(out), str(REPO / 'config' / 'robot.yaml')])
    assert out.read_text(encoding='utf-8') == urdf_from_description(desc)
    assert MOCK_HARDWARE in out.read_text(encoding='utf-8')


def test_pybullet_loads_the_urdf_with_its_ros2_control_block(tmp_path):
    """PyBullet ignores the <ros2_control> tag: it sees the URDF's joints and nothing else."""
    code = f"""
import pybullet
c = pybullet.connect(pybullet.DIRECT)
body = pybullet.loadURDF({str(REPO / 'config' / 'robot.urdf')!r}, physicsClientId=c)
for i in range(pybullet.getNumJoints(body, physicsClientId=c)):
    info = pybullet.getJointInfo(body, i, physicsClientId=c)
    print('JOINT', info[1].decode(), info[2])
"""
    pytest.importorskip('pybullet')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    seen = dict(line.split()[1:] for line in out.stdout.splitlines()
                if line.startswith('JOINT '))
    root = ET.fromstring((REPO / 'config' / 'robot.urdf').read_text(encoding='utf-8'))
    assert set(seen) == {j.get('name') for j in root.findall('joint')}
    assert {n for n, kind in seen.items() if kind == '0'} == set(ALL_JOINTS)  # JOINT_REVOLUTE


def test_controllers_yaml_matches_the_urdf_and_our_topics():
    config = yaml.safe_load((REPO / 'config' / 'controllers.yaml').read_text(encoding='utf-8'))
    manager = config['/**/controller_manager']['ros__parameters']
    assert manager['update_rate'] == 100
    assert manager['joint_state_broadcaster']['type'] == \
        'joint_state_broadcaster/JointStateBroadcaster'
    root = ET.fromstring((REPO / 'config' / 'robot.urdf').read_text(encoding='utf-8'))
    block = {j.get('name'): j for j in ros2_control(root).findall('joint')}
    urdf_joints = {j.get('name') for j in root.findall('joint')}
    sources = {n: (REPO / 'src' / n / n / f'{n}_node.py').read_text(encoding='utf-8')
               for n in ('gaze_controller', 'base_driver')}
    expected = {'head_controller': (HEAD_JOINTS, ['position'], 'gaze_controller'),
                'wheel_controller': (WHEEL_JOINTS, ['position', 'velocity'], 'base_driver')}
    for name, (joints, states, sender) in expected.items():
        assert manager[name]['type'] == 'joint_trajectory_controller/JointTrajectoryController'
        params = config[f'/**/{name}']['ros__parameters']
        assert params['joints'] == list(joints)
        assert set(params['joints']) <= urdf_joints
        assert params['command_interfaces'] == ['position']
        assert params['state_interfaces'] == states
        for joint in params['joints']:   # the hardware offers what the controller claims
            assert set(params['command_interfaces']) <= set(interfaces(block[joint], 'command'))
            assert set(params['state_interfaces']) <= set(interfaces(block[joint], 'state'))
        # a JTC listens on ~/joint_trajectory: our sender's topic, with no remap
        assert f"'{name}/joint_trajectory'" in sources[sender]
    # all defaults but the required settings (every other choice is a documented default)
    assert set(manager) == {'update_rate', 'joint_state_broadcaster', 'head_controller',
                            'wheel_controller'}
    for name in expected:
        assert set(config[f'/**/{name}']['ros__parameters']) == {
            'joints', 'command_interfaces', 'state_interfaces'}
    assert set(config) == {'/**/controller_manager', '/**/head_controller',
                           '/**/wheel_controller'}


def test_the_documented_robot_description_argument_carries_the_urdf(tmp_path):
    """``-p robot_description:="'$(cat config/robot.urdf)'"`` (README) gives a node the whole
    URDF as one string: rcl reads -p values as YAML, and unquoted the URDF is no YAML scalar."""
    pytest.importorskip('rclpy')
    from support.rosgraph import new_domain_id
    text = (REPO / 'config' / 'robot.urdf').read_text(encoding='utf-8')
    assert "'" not in text   # it goes inside a single-quoted YAML string
    script = ('import sys, rclpy\nfrom rclpy.node import Node\nrclpy.init(args=sys.argv)\n'
              "print(Node('rsp').declare_parameter('robot_description', '').value)\n"
              'rclpy.shutdown()\n')
    out = subprocess.run(
        [sys.executable, '-c', script, '--ros-args', '-p', f"robot_description:='{text}'"],
        capture_output=True, text=True, timeout=60,
        env={**os.environ, 'ROS_DOMAIN_ID': str(new_domain_id())})
    assert out.returncode == 0, out.stderr
    got, want = ET.fromstring(out.stdout), ET.fromstring(text)
    names = [[j.get('name') for j in root.iter('joint')] for root in (got, want)]
    assert names[0] == names[1]
    assert ET.tostring(ros2_control(got)).split() == ET.tostring(ros2_control(want)).split()
