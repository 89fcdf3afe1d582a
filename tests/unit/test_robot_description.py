"""The single robot description carries the numbers of robot.md, and the URDF follows it."""

import math
from pathlib import Path
import re
import xml.etree.ElementTree as ET

import pytest

from head_kinematics.description import (HEAD_JOINTS, load_description,
                                         urdf_from_description, WHEEL_JOINTS)

REPO = Path(__file__).resolve().parents[2]
SPEC = REPO.parent / 'shared' / 'spec' / 'robot.md'
DEG = math.pi / 180.0

# robot.md, transcribed: (range deg, max speed deg/s, step deg).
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


@pytest.mark.skipif(not SPEC.is_file(), reason='robot.md not beside the checkout')
def test_transcription_matches_the_spec_text():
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


def test_urdf_is_generated_from_the_description(desc):
    committed = (REPO / 'config' / 'robot.urdf').read_text(encoding='utf-8')
    assert committed == urdf_from_description(desc), (
        'config/robot.urdf is stale: regenerate it with python -m head_kinematics.description')
    root = ET.fromstring(committed)
    joints = {j.get('name'): j for j in root.iter('joint')}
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
