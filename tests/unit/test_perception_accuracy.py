"""Accuracy on simulator-rendered images: 3D and pixel errors, synchronisation, OpenCV.

The images come from the simulator's own renderer (sim_bridge's SimWorld, PyBullet
TinyRenderer) with the head at random poses; the ground truth is the target position the
world was given and its projection through the nominal kinematics.
"""

import cv2
import numpy as np
import pytest

from head_kinematics.description import HEAD_JOINTS
from head_kinematics.robot_model import HeadModel
from head_kinematics.transforms import invert_transform, transform_point
from sim_bridge.world import SimWorld
from stereo_perception.detectors import CheckerboardDetector, ColorBlobDetector
from stereo_perception.pipeline import SIDES, StereoPerception
from stereo_perception.scenes import random_scene
from stereo_perception.triangulation import triangulate

MODEL = HeadModel()
N_SCENES = 60


def make_perception(detector):
    p = StereoPerception(detector, MODEL)
    for side in SIDES:
        p.set_camera_info(side, MODEL.K[side].ravel(), [0.0] * 5, 400, 300)
    return p


def render_scene(world, q, point_base):
    """Both images with the head at ``q`` and the target at ``point_base`` (base_link)."""
    world.set_head_joint_positions(q)
    world.set_target_position(transform_point(world.base2world(), point_base))
    return world.render_stereo()


def run_scene(perception, stamp, q, images):
    perception.add_joint_state(stamp, dict(zip(HEAD_JOINTS, q)))
    perception.add_image('left', stamp, images[0])
    _, outs = perception.add_image('right', stamp, images[1])
    assert len(outs) == 1
    return outs[0]


def opencv_point(q, uv_left, uv_right):
    """cv2.triangulatePoints with the same camera poses and pixels."""
    P = [MODEL.K[s] @ invert_transform(pose)[:3] for s, pose in zip(SIDES,
                                                                     MODEL.camera_poses(q))]
    X = cv2.triangulatePoints(P[0], P[1], np.reshape(uv_left, (2, 1)),
                              np.reshape(uv_right, (2, 1)))
    return (X[:3] / X[3]).ravel()


@pytest.fixture(scope='module')
def sphere_results():
    world = SimWorld(target_type='sphere')
    perception = make_perception(ColorBlobDetector())
    rng = np.random.default_rng(2024)
    rows = []
    try:
        for i in range(N_SCENES):
            sc = random_scene(MODEL, rng, range_min=0.6, range_max=3.0)
            out = run_scene(perception, 1.0 + 0.1 * i, sc.q, render_scene(world, sc.q, sc.point))
            rows.append((sc, out))
    finally:
        world.close()
    return rows


def test_sphere_3d_and_pixel_accuracy_on_rendered_images(sphere_results):
    rel, pix = [], []
    for sc, out in sphere_results:
        assert out.ok, out.message
        rel.append(np.linalg.norm(out.point - sc.point) / sc.range)
        pix += [np.linalg.norm(d.uv - uv) for d, uv in zip(out.detections, sc.uv)]
    rel, pix = np.array(rel) * 100.0, np.array(pix)
    ranges = [sc.range for sc, _ in sphere_results]
    print(f'\n{len(rel)} scenes, range {min(ranges):.2f}-{max(ranges):.2f} m: 3D error median '
          f'{np.median(rel):.3f} %, max {rel.max():.3f} % of range; pixel error median '
          f'{np.median(pix):.3f} px, max {pix.max():.3f} px')
    assert np.median(rel) <= 0.5
    assert rel.max() <= 1.5
    assert np.median(pix) <= 0.5


def test_refined_point_is_as_accurate_as_opencv_triangulation(sphere_results):
    ours, linear, cv = [], [], []
    for sc, out in sphere_results:
        uv_l, uv_r = (d.uv for d in out.detections)
        ours.append(np.linalg.norm(out.point - sc.point) / sc.range)
        linear.append(np.linalg.norm(out.triangulation.point_linear - sc.point) / sc.range)
        cv.append(np.linalg.norm(opencv_point(sc.q, uv_l, uv_r) - sc.point) / sc.range)
    table = {'refined (ours)': ours, 'linear, paper 002': linear,
             'cv2.triangulatePoints': cv}
    print('\nrelative 3D error on the same detections (% of range):')
    print(f'{"method":<24}{"median":>9}{"mean":>9}{"p90":>9}{"max":>9}')
    for name, e in table.items():
        e = np.array(e) * 100.0
        print(f'{name:<24}{np.median(e):9.4f}{np.mean(e):9.4f}{np.percentile(e, 90):9.4f}'
              f'{e.max():9.4f}')
    # Equal within 1 % of the error itself (the solvers differ at the 1e-3 level), or better.
    assert np.mean(ours) <= 1.01 * np.mean(cv)
    assert np.median(ours) <= 1.01 * np.median(cv)
    assert np.max(ours) <= 1.01 * np.max(cv)


def test_checkerboard_target_accuracy_on_rendered_images():
    world = SimWorld(target_type='checkerboard')
    perception = make_perception(CheckerboardDetector(cols=6, rows=4))
    rng = np.random.default_rng(77)
    rel, pix, missed = [], [], 0
    try:
        for i in range(15):
            # The 0.03 m squares stay findable out to about 1.7 m on 400 x 300 images.
            sc = random_scene(MODEL, rng, range_min=0.6, range_max=1.6, margin=60.0)
            out = run_scene(perception, 1.0 + 0.1 * i, sc.q, render_scene(world, sc.q, sc.point))
            if not out.ok:
                missed += 1
                continue
            rel.append(np.linalg.norm(out.point - sc.point) / sc.range * 100.0)
            pix += [np.linalg.norm(d.uv - uv) for d, uv in zip(out.detections, sc.uv)]
    finally:
        world.close()
    print(f'\ncheckerboard: {len(rel)} of 15 found, 3D error median {np.median(rel):.3f} %, '
          f'max {max(rel):.3f} %; pixel error median {np.median(pix):.3f} px')
    assert missed <= 1
    assert np.median(rel) <= 0.5 and max(rel) <= 1.5
    assert np.median(pix) <= 0.5


def stepper(q, step):
    """Positions a stepper reports: whole numbers of steps."""
    return np.round(q / step) * step


def test_interpolated_joint_angles_beat_the_latest_joint_state_while_the_eyes_sweep():
    # The eyes sweep at 150 deg/s; joint states are sampled at 100 Hz (whole steps, as the
    # steppers report them); each stereo pair is rendered at an instant between two samples.
    # A pipeline that takes the latest joint state gets the sample just before the images or,
    # when one more arrived before the images were processed, the one just after (half the
    # cases each). The interpolating pipeline asks the joint buffer for the images' instant.
    world = SimWorld(target_type='sphere')
    rng = np.random.default_rng(11)
    rate = np.radians(150.0)
    period = 0.01
    velocity = np.array([0.0, 0.0, rate, 0.0, rate, 0.0])
    step = MODEL.step
    interp_err, latest_err = [], []
    try:
        for i in range(30):
            sc = random_scene(MODEL, rng, range_min=0.6, range_max=3.0, margin=40.0)
            t0 = 100.0 + i  # a sample instant
            phase = rng.uniform(0.05, 0.95) * period
            t = t0 + phase
            q_at = lambda s: stepper(sc.q + velocity * (s - t), step)  # noqa: E731
            q_image = q_at(t)
            perception = make_perception(ColorBlobDetector())
            for k in range(-3, 3):
                perception.add_joint_state(t0 + k * period, dict(zip(HEAD_JOINTS,
                                                                     q_at(t0 + k * period))))
            images = render_scene(world, q_image, sc.point)
            perception.add_image('left', t, images[0])
            _, (out,) = perception.add_image('right', t, images[1])
            assert out.ok, out.message
            interp_err.append(np.linalg.norm(out.point - sc.point) / sc.range)
            q_latest = q_at(t0 + (period if i % 2 else 0.0))
            poses = MODEL.camera_poses(q_latest)
            cams = [perception.intrinsics[s] for s in SIDES]
            naive = triangulate(out.detections[0].uv, out.detections[1].uv, cams[0], cams[1],
                                poses[0], poses[1], max_reprojection_error=1e9, min_depth=0.0)
            latest_err.append(np.linalg.norm(naive.point - sc.point) / sc.range)
    finally:
        world.close()
    interp_err, latest_err = np.array(interp_err) * 100, np.array(latest_err) * 100
    ratio = np.median(latest_err) / np.median(interp_err)
    print(f'\neyes at 150 deg/s, joint states at 100 Hz: 3D error median interpolated '
          f'{np.median(interp_err):.3f} %, latest joint state {np.median(latest_err):.3f} % '
          f'of range (x{ratio:.1f})')
    assert ratio >= 5.0
