"""StereoPerception without ROS: pairing, joint interpolation, one-camera cases, drop reasons."""

import numpy as np
import pytest

from head_kinematics.description import HEAD_JOINTS
from head_kinematics.robot_model import HeadModel
from head_kinematics.transforms import invert_transform, transform_point
from stereo_perception import pipeline as pl
from stereo_perception.detectors import CheckerboardDetector, ColorBlobDetector
from stereo_perception.pipeline import annotate, StereoPairer, StereoPerception
from stereo_perception.scenes import draw_sphere

MODEL = HeadModel()
TARGET = np.array([1.6, 0.12, 1.3])  # base_link, m
SPHERE_RADIUS = 0.04


def joints(q):
    return dict(zip(HEAD_JOINTS, q))


def render(q, point=TARGET):
    """Synthetic stereo pair of a red sphere at ``point`` seen with head joints ``q``."""
    images = []
    for side, pose in zip(('left', 'right'), MODEL.camera_poses(q)):
        uv = MODEL.project(pose, point, side)
        dist = np.linalg.norm(point - pose[:3, 3])
        r = MODEL.K[side][0, 0] * SPHERE_RADIUS / dist
        images.append(draw_sphere(uv, r, seed=len(images)) if np.all(np.isfinite(uv))
                      else draw_sphere((0.0, 0.0), 0.0))
    return images


def perception(**kwargs):
    p = StereoPerception(ColorBlobDetector(), MODEL, **kwargs)
    for side in pl.SIDES:
        p.set_camera_info(side, MODEL.K[side].ravel(), [0.0] * 5, 400, 300)
    return p


def feed(p, stamp, images):
    """Both images of a pair; returns the stereo outcomes."""
    _, first = p.add_image('left', stamp, images[0])
    _, second = p.add_image('right', stamp, images[1])
    return first + second


Q0 = np.array([0.05, -0.02, 0.10, 0.03, -0.08, 0.02])
Q1 = Q0 + np.array([0.0, 0.0, 0.04, 0.0, 0.04, 0.0])  # eyes moved 2.3 deg in 10 ms


def test_uses_the_joint_angles_interpolated_at_the_images_stamp():
    p = perception()
    p.add_joint_state(10.00, joints(Q0))
    p.add_joint_state(10.01, joints(Q1))
    q_mid = 0.5 * (Q0 + Q1)
    (out,) = feed(p, 10.005, render(q_mid))
    assert out.ok and out.reason is None and out.frame == 'base_link'
    np.testing.assert_allclose(out.joints, q_mid, atol=1e-12)
    assert out.joint_gap == pytest.approx(0.01)
    assert np.linalg.norm(out.point - TARGET) < 0.002 * np.linalg.norm(TARGET)
    assert out.triangulation.max_error < 0.5
    for uv, pose, side in zip(out.reprojected, MODEL.camera_poses(q_mid), pl.SIDES):
        assert np.linalg.norm(uv - MODEL.project(pose, TARGET, side)) < 0.5


def test_one_camera_only_gives_that_detection_and_no_point():
    p = perception()
    p.add_joint_state(1.0, joints(Q0))
    left, right = render(Q0)
    right_empty = draw_sphere((0.0, 0.0), 0.0)
    img_l, _ = p.add_image('left', 1.0, left)
    img_r, outs = p.add_image('right', 1.0, right_empty)
    assert img_l.detection is not None and img_r.detection is None
    (out,) = outs
    assert not out.ok and out.reason == pl.LEFT_ONLY and out.point is None
    (out,) = feed(p, 1.0, (draw_sphere((0.0, 0.0), 0.0), right))
    assert out.reason == pl.RIGHT_ONLY
    (out,) = feed(p, 1.0, (right_empty, right_empty))
    assert out.reason == pl.NOT_SEEN


def test_pair_newer_than_the_joint_states_waits_for_the_next_one():
    p = perception()
    p.add_joint_state(2.00, joints(Q0))
    assert feed(p, 2.005, render(0.5 * (Q0 + Q1))) == []
    (out,) = p.add_joint_state(2.01, joints(Q1))
    assert out.ok and out.stamp == 2.005
    np.testing.assert_allclose(out.joints, 0.5 * (Q0 + Q1), atol=1e-12)


def test_pair_far_newer_than_the_joint_states_is_dropped_as_stale():
    p = perception(max_joint_lag=0.1)
    p.add_joint_state(3.0, joints(Q0))
    (out,) = feed(p, 3.5, render(Q0))
    assert out.reason == pl.JOINT_STATE_STALE and '0.500 s newer' in out.message


def test_waiting_pair_expires_when_no_joint_state_comes():
    p = perception(max_joint_lag=0.1)
    p.add_joint_state(3.0, joints(Q0))
    assert feed(p, 3.05, render(Q0)) == []
    outs = feed(p, 3.2, render(Q0))
    assert [o.reason for o in outs] == [pl.JOINT_STATE_STALE, pl.JOINT_STATE_STALE]
    assert outs[0].stamp == 3.05 and 'within 0.100 s' in outs[0].message


def test_pairs_waiting_on_a_clock_that_stands_still_are_capped():
    # A frozen clock: every pair carries one stamp, never far enough from the others to expire.
    p = perception(max_joint_lag=0.1)
    p.add_joint_state(3.0, joints(Q0))
    images = render(Q0)
    outs = [o for _ in range(3 * pl.MAX_WAITING) for o in feed(p, 3.05, images)]
    assert len(p._waiting) == pl.MAX_WAITING
    assert len(outs) == 2 * pl.MAX_WAITING
    assert all(o.reason == pl.WAITING_FULL and 'oldest' in o.message for o in outs)


def test_clock_reset_does_not_leave_a_pair_waiting_forever():
    # A simulator reset restarts time near zero while a pair of the old time still waits.
    p = perception(max_joint_lag=0.1)
    p.add_joint_state(50.0, joints(Q0))
    assert feed(p, 50.05, render(Q0)) == []
    p.add_joint_state(0.5, joints(Q0))
    outs = feed(p, 0.5, render(Q0))
    assert [o.reason for o in outs] == [pl.JOINT_STATE_STALE, None]
    assert outs[0].stamp == 50.05 and outs[1].ok


def test_images_older_than_the_joint_buffer_are_dropped():
    p = perception(joint_buffer_duration=1.0)
    for k in range(300):
        p.add_joint_state(5.0 + 0.01 * k, joints(Q0))
    (out,) = feed(p, 6.0, render(Q0))
    assert out.reason == pl.IMAGE_TOO_OLD and 'older' in out.message


def test_images_between_joint_states_too_far_apart_are_dropped():
    # Joint states were lost for 0.4 s: a straight line across says nothing about a sweep.
    p = perception(max_joint_gap=0.1)
    p.add_joint_state(7.0, joints(Q0))
    p.add_joint_state(7.4, joints(Q1))
    (out,) = feed(p, 7.2, render(Q0))
    assert out.reason == pl.JOINT_STATE_GAP and 'gap 0.400 s' in out.message
    # The same when the pair first waited for the joint state after it.
    assert feed(p, 7.45, render(Q0)) == []
    (out,) = p.add_joint_state(7.7, joints(Q1))
    assert out.reason == pl.JOINT_STATE_GAP and out.stamp == 7.45


def test_no_joint_state_yet():
    (out,) = feed(perception(), 1.0, render(Q0))
    assert out.reason == pl.NO_JOINT_STATE


def test_image_problems_name_the_reason():
    p = StereoPerception(ColorBlobDetector(), MODEL)
    reason, message = p.image_problem('left', 400, 300, 'rgb8')
    assert reason == pl.NO_CAMERA_INFO and 'left camera_info' in message
    with pytest.raises(ValueError, match='camera_info'):
        p.add_image('left', 1.0, render(Q0)[0])
    p.set_camera_info('left', MODEL.K['left'].ravel(), [], 400, 300)
    assert p.image_problem('left', 400, 300, 'rgb8') == (None, '')
    reason, message = p.image_problem('left', 640, 480, 'rgb8')
    assert reason == pl.SIZE_MISMATCH and '640 x 480' in message and '400 x 300' in message
    assert p.image_problem('left', 400, 300, 'mono8')[0] == pl.ENCODING
    assert p.image_problem('left', 400, 300, 'bgr8') == (None, '')
    board = StereoPerception(CheckerboardDetector(), MODEL)
    board.set_camera_info('left', MODEL.K['left'].ravel(), [], 400, 300)
    assert board.image_problem('left', 400, 300, 'mono8') == (None, '')
    with pytest.raises(ValueError, match='focal'):
        p.set_camera_info('right', [0.0] * 9, [], 400, 300)


def test_target_cut_by_the_border_is_not_triangulated_unless_asked():
    q = Q0
    left_pose, _ = MODEL.camera_poses(q)
    # A point that projects 2 px from the left camera's right edge, seen by the right camera.
    ray = left_pose[:3, :3] @ np.linalg.solve(MODEL.K['left'], [398.0, 150.0, 1.0])
    point = left_pose[:3, 3] + 1.5 * ray / np.linalg.norm(ray)
    for allow, reason in ((False, pl.AT_BORDER), (True, None)):
        p = perception(use_border_detections=allow, max_reprojection_error=50.0)
        p.add_joint_state(1.0, joints(q))
        (out,) = feed(p, 1.0, render(q, point))
        assert out.reason == reason


def test_output_frame_expresses_the_point_in_that_link():
    p = perception(output_frame='left_camera_optical_frame')
    p.add_joint_state(1.0, joints(Q0))
    (out,) = feed(p, 1.0, render(Q0))
    left_pose, _ = MODEL.camera_poses(Q0)
    expected = transform_point(invert_transform(left_pose), TARGET)
    assert out.frame == 'left_camera_optical_frame'
    np.testing.assert_allclose(out.point, expected, atol=0.005)
    with pytest.raises(ValueError, match='output_frame'):
        StereoPerception(ColorBlobDetector(), MODEL, output_frame='odom')


def test_a_wrong_model_moves_the_point():
    # joint_offsets: the deliberately wrong kinematics of paper 001's robustness experiment.
    wrong = HeadModel(joint_offsets=[0.0, 0.0, 0.02, 0.0, 0.0, 0.0])
    p = StereoPerception(ColorBlobDetector(), wrong)
    for side in pl.SIDES:
        p.set_camera_info(side, MODEL.K[side].ravel(), [], 400, 300)
    p.add_joint_state(1.0, joints(Q0))
    (out,) = feed(p, 1.0, render(Q0))
    assert out.ok and np.linalg.norm(out.point - TARGET) > 0.05


def test_pairer_pairs_within_tolerance_and_discards_the_unpairable():
    pairer = StereoPairer(tolerance=0.002, depth=3)
    assert pairer.add('left', 1.000, 'L1') == (None, [])
    pair, dropped = pairer.add('right', 1.001, 'R1')
    assert pair == (1.000, 'L1', 'R1') and dropped == []
    pairer.add('left', 2.0, 'L2')
    pairer.add('left', 2.1, 'L3')
    pair, dropped = pairer.add('right', 2.1, 'R3')
    assert pair == (2.1, 'L3', 'R3') and dropped == [('left', 2.0, 'L2')]
    assert pairer.add('right', 3.0, 'R4')[0] is None
    assert pairer.add('left', 3.01, 'L5')[0] is None  # 10 ms apart: not a pair
    for k in range(3):
        _, dropped = pairer.add('left', 4.0 + k, f'X{k}')
    assert dropped == [('left', 3.01, 'L5')]
    with pytest.raises(ValueError):
        StereoPairer(tolerance=-1.0)


def test_annotate_marks_detection_and_reprojection():
    p = perception(keep_images=True)
    p.add_joint_state(1.0, joints(Q0))
    (out,) = feed(p, 1.0, render(Q0))
    img = annotate(out.images[0], out.detections[0], out.reprojected[0], 'z=1.6m')
    assert img.shape == out.images[0].shape
    changed = np.any(img != out.images[0], axis=2)
    u, v = int(out.detections[0].u), int(out.detections[0].v)
    assert changed[v - 12:v + 13, u - 12:u + 13].sum() > 20
    assert changed[280:, :100].any()  # the text
