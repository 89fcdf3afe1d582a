"""SimWorld: rendered cameras agree with the kinematics; the wheels move the base by contact."""

import math

import numpy as np
import pytest

from head_kinematics.description import ALL_JOINTS, load_description
from head_kinematics.robot_model import HeadModel
from head_kinematics.transforms import invert_transform, rpy_from_matrix, transform_point
from sim_bridge.world import SimWorld, TARGET_RADIUS

DESC = load_description()
MODEL = HeadModel(DESC)


@pytest.fixture(scope='module')
def world():
    w = SimWorld(DESC)
    yield w
    w.close()


def red_blob(img):
    """Centroid (u, v) px and pixel count of the saturated red pixels, or (None, 0)."""
    r, g, b = (img[:, :, k].astype(int) for k in range(3))
    mask = (r > 90) & (g < 0.3 * r) & (b < 0.3 * r)
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return None, 0
    return np.array([xs.mean(), ys.mean()]), len(xs)


def random_view(rng, world):
    """Head joints and a target position that both cameras see well inside the image."""
    while True:
        q = rng.uniform(DESC.lower_limits, DESC.upper_limits)
        left, right = MODEL.camera_poses(q)
        centre = 0.5 * (left[:3, 3] + right[:3, 3])
        axis = left[:3, 2] + right[:3, 2]
        if np.linalg.norm(axis) < 1.0:
            continue
        axis /= np.linalg.norm(axis)
        p = centre + rng.uniform(0.6, 3.0) * axis + rng.uniform(-0.15, 0.15, 3)
        ok = p[2] > 0.2
        for cam, side in ((left, 'left'), (right, 'right')):
            depth = (invert_transform(cam) @ np.append(p, 1.0))[2]
            uv = MODEL.project(cam, p, side)
            margin = 350.0 * TARGET_RADIUS / max(depth, 1e-3) + 3.0
            ok &= bool(depth > 0.4 and margin < uv[0] < 399 - margin and
                       margin < uv[1] < 299 - margin)
        if ok:
            return q, p


def test_red_blob_centroid_within_one_pixel_of_the_projection(world):
    """>= 30 random eye / neck configurations and targets, both cameras."""
    rng = np.random.default_rng(2024)
    errors = []
    for _ in range(36):
        q, p_base = random_view(rng, world)
        world.set_head_joint_positions(q)
        base2world = world.base2world()
        world.set_target_position(transform_point(base2world, p_base))
        images = world.render_stereo()
        for img, cam, side in zip(images, MODEL.camera_poses(q), ('left', 'right')):
            K, w, h = world.camera_info(side)
            np.testing.assert_allclose(K, DESC.cameras[side].K)
            assert img.shape == (h, w, 3) == (300, 400, 3) and img.dtype == np.uint8
            truth = MODEL.project(cam, p_base, side)
            centroid, count = red_blob(img)
            assert centroid is not None, f'target not seen by the {side} camera at q={q}'
            # The blob has the area of a 0.04 m sphere at that depth: nothing hides it.
            depth = (invert_transform(cam) @ np.append(p_base, 1.0))[2]
            area = math.pi * (350.0 * TARGET_RADIUS / depth) ** 2
            assert count == pytest.approx(area, rel=0.35, abs=6)
            errors.append(np.linalg.norm(centroid - truth))
    errors = np.array(errors)
    assert len(errors) >= 60
    assert errors.max() < 1.0, f'max centroid error {errors.max():.3f} px'
    assert np.mean(errors) < 0.3


def test_camera_poses_match_the_kinematics(world):
    rng = np.random.default_rng(5)
    for _ in range(10):
        q = rng.uniform(DESC.lower_limits, DESC.upper_limits)
        world.set_head_joint_positions(q)
        base2world = world.base2world()
        for sim, model in zip(world.camera_poses_world(), MODEL.camera_poses(q)):
            np.testing.assert_allclose(invert_transform(base2world) @ sim, model, atol=1e-6)


def test_images_have_texture_and_no_red_without_the_target(world):
    world.set_head_joint_positions([0.0, 0.4, 0.0, 0.3, 0.0, 0.3])
    world.set_target_position((0.0, 0.0, -5.0))  # below the floor: hidden by it
    left, right = world.render_stereo()
    for img in (left, right):
        assert red_blob(img)[1] == 0
        assert img.std() > 20.0  # a checker floor, not a blank image
    world.set_target_position((1.5, 0.2, 1.25))


def test_checkerboard_target_is_seen():
    w = SimWorld(DESC, target_type='checkerboard')
    try:
        w.set_target_position((1.0, 0.0, 1.25))
        left, _ = w.render_stereo()
        import cv2
        gray = cv2.cvtColor(left, cv2.COLOR_RGB2GRAY)
        found, corners = cv2.findChessboardCorners(gray, (6, 4))
        assert found, 'no 6 x 4 inner-corner checkerboard in the left image'
        # The board's centre projects where the kinematics say.
        left_cam, _ = MODEL.camera_poses(np.zeros(6))
        truth = MODEL.project(left_cam, (1.0, 0.0, 1.25), 'left')
        np.testing.assert_allclose(corners.reshape(-1, 2).mean(axis=0), truth, atol=1.0)
        assert red_blob(left)[1] == 0
    finally:
        w.close()


def yaw_deg(world):
    return math.degrees(rpy_from_matrix(world.base2world()[:3, :3])[2])


def test_turn_in_place_and_straight_run_follow_the_wheel_kinematics(world):
    world.reset()
    base = DESC.base
    yaw = math.radians(90.0)
    turn = base.wheel_separation / base.wheel_diameter * yaw
    world.set_wheel_targets(-turn, turn)
    world.step(int(3.0 / world.dt))
    assert yaw_deg(world) == pytest.approx(90.0, abs=1.0)
    assert np.linalg.norm(world.robot_pose()[0][:2]) < 0.01
    start = world.robot_pose()[0]
    run = 2.0 * 1.0 / base.wheel_diameter
    world.set_wheel_targets(-turn + run, turn + run)
    world.step(int(3.0 / world.dt))
    end = world.robot_pose()[0]
    assert np.linalg.norm(end[:2] - start[:2]) == pytest.approx(1.0, abs=0.01)
    # It drove along its heading (+y of world after the left turn).
    assert end[1] - start[1] == pytest.approx(1.0, abs=0.01)
    assert abs(end[2]) < 0.005
    velocities = world.joint_velocities()
    assert velocities.shape == (len(ALL_JOINTS),) and np.all(np.abs(velocities) < 0.05)
    world.reset()
    np.testing.assert_allclose(world.robot_pose()[0], 0.0, atol=2e-3)
    assert yaw_deg(world) == pytest.approx(0.0, abs=0.01)


def test_the_base_moves_only_through_wheel_ground_contact(world):
    world.reset()
    world.set_floor_friction(0.0)
    try:
        world.set_wheel_targets(10.0, 10.0)
        world.step(int(2.0 / world.dt))
        wheels = world.joint_positions()[6:]
        np.testing.assert_allclose(wheels, 10.0, atol=0.01)  # the wheels turned...
        assert np.linalg.norm(world.robot_pose()[0][:2]) < 0.01  # ...but slipped in place
    finally:
        world.set_floor_friction(1.0)
        world.reset()


def test_wheel_servo_respects_the_speed_limit(world):
    world.reset()
    world.set_wheel_targets(30.0, 30.0)
    speeds = []
    for _ in range(int(2.5 / world.dt / 4)):
        world.step(4)
        speeds.append(world.joint_velocities()[6:])
    speeds = np.array(speeds)
    assert np.abs(speeds).max() <= DESC.base.wheel_max_velocity * 1.01
    assert np.abs(speeds).max() >= DESC.base.wheel_max_velocity * 0.95
    world.reset()



def test_the_base_accelerates_and_brakes_at_the_servo_ramp_without_skidding(world):
    # robot.yaml puts the wheel ramp below the tyres' traction limit. The worst case: the head
    # tilted fully down (centre of mass forward), braking forward and backward.
    base = DESC.base
    r = base.wheel_radius
    world.reset()
    world.set_head_joint_positions([0.0, DESC.joint('neck_tilt').upper,
                                    0.0, DESC.joint('left_eye_tilt').upper,
                                    0.0, DESC.joint('right_eye_tilt').upper])
    try:
        for turns in (20.0, -20.0):      # 1.5 m ahead, then back
            x0 = world.robot_pose()[0][0]
            world.set_wheel_targets(*(world.joint_positions()[6:] + turns))
            t, x, rim = [], [], []
            for _ in range(int(2.2 / world.dt)):
                world.step()
                t.append(world.time)
                x.append(world.robot_pose()[0][0])
                rim.append(world.joint_velocities()[6:].mean() * r)
            t, x, rim = np.array(t), np.array(x), np.array(rim)
            v = np.gradient(x, t)
            # The wheels roll, they do not skid: the base moves at the rims' speed and ends
            # where the wheel turns put it.
            assert np.abs(v - rim).max() < 0.02
            assert x[-1] - x0 == pytest.approx(turns * r, abs=0.005)
            # From top speed to rest at the servo's ramp.
            top = np.abs(v).max()
            assert top == pytest.approx(base.wheel_max_velocity * r, rel=0.01)
            after = t > t[np.flatnonzero(np.abs(v) > 0.98 * top).max()]
            braking = after & (np.abs(v) < 0.9 * top) & (np.abs(v) > 0.2 * top)
            deceleration = abs(np.polyfit(t[braking], v[braking], 1)[0])
            assert deceleration == pytest.approx(base.wheel_max_acceleration * r, rel=0.03)
    finally:
        world.reset()

def test_bad_arguments_raise(world):
    with pytest.raises(ValueError, match='q6'):
        world.set_head_joint_positions([0.0] * 5)
    with pytest.raises(ValueError, match='q6'):
        world.set_head_joint_positions([math.nan] * 6)
    with pytest.raises(ValueError, match='finite'):
        world.set_wheel_targets(math.inf, 0.0)
    with pytest.raises(ValueError, match='target position'):
        world.set_target_position((1.0, 2.0))
    with pytest.raises(ValueError, match='target_type'):
        SimWorld(DESC, target_type='cube')
