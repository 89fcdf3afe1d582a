"""The simulation loop's logic: schedules, pacing, scenario / command handling, reset."""

import math

import numpy as np
import pytest

from head_kinematics.description import ALL_JOINTS, HEAD_JOINTS, load_description, WHEEL_JOINTS
from sim_bridge.jtc import TrajectoryMsg, TrajectoryPoint
from sim_bridge.render import FloorLayer, projection_matrix_from_K, SKY_RGB
from sim_bridge.simulation import Pacer, RateMeter, Simulation, Ticker

DESC = load_description()
DESC_NAMES = ALL_JOINTS


@pytest.fixture(scope='module')
def sim():
    s = Simulation(DESC, scenario='orbit')
    yield s
    s.close()


def test_ticker_rates_on_physics_steps():
    dt = 1.0 / 240.0
    for rate, expect in ((30.0, 8), (120.0, 2)):
        ticker = Ticker(1.0 / rate, start=dt)
        hits = [k for k in range(1, 2401) if ticker.due(k * dt)]
        assert set(np.diff(hits)) == {expect}
    ticker = Ticker(0.01, start=dt)
    hits = [k for k in range(1, 2401) if ticker.due(k * dt)]
    assert set(np.diff(hits)) <= {2, 3} and len(hits) == pytest.approx(1000, abs=1)


def test_images_coincide_with_joint_states_and_stamps_advance(sim):
    camera, joints = [], []
    t_prev = sim.time
    for _ in range(120):
        due = sim.step()
        assert sim.time > t_prev
        t_prev = sim.time
        if due.camera:
            camera.append(sim.time)
        if due.joint_state:
            joints.append(sim.time)
    assert len(camera) == 15 and len(joints) == 60
    assert set(np.round(camera, 9)) <= set(np.round(joints, 9))
    assert np.allclose(np.diff(camera), 1 / 30) and min(camera) > 0.0


def trajectory(names, positions, tfs=0.5, velocities=(), stamp=0.0):
    return TrajectoryMsg(joint_names=tuple(names), stamp=stamp, points=(TrajectoryPoint(
        time_from_start=tfs, positions=tuple(positions), velocities=tuple(velocities),
        accelerations=(), effort=()),))


def test_head_trajectories_reach_the_joints_through_the_controller(sim):
    sim.reset()
    target = dict.fromkeys(HEAD_JOINTS, 0.0)
    target.update(left_eye_pan=0.3, neck_tilt=2.0)
    reason, clamped = sim.command_head(trajectory(target, target.values()))
    assert reason is None and clamped == ['neck_tilt']
    for _ in range(int(2.0 / sim.dt)):
        sim.step()
    names, q, qd, effort = sim.joint_state()
    pos = dict(zip(names, q))
    assert pos['left_eye_pan'] == pytest.approx(0.3, abs=DESC.joint('left_eye_pan').step / 2)
    assert pos['neck_tilt'] <= DESC.joint('neck_tilt').upper
    assert pos['neck_tilt'] > DESC.joint('neck_tilt').upper - DESC.joint('neck_tilt').step
    assert all(pos[n] == 0.0 for n in HEAD_JOINTS if n not in ('left_eye_pan', 'neck_tilt'))
    # Steppers report no velocity, no joint reports effort (as a joint_state_broadcaster).
    assert np.all(np.isnan(qd[:6])) and np.all(np.isnan(effort))
    reason, _ = sim.command_head(trajectory(['jaw'] + list(HEAD_JOINTS[1:]), [0.1] * 6))
    assert reason is not None and 'jaw' in reason


def test_head_follows_the_interpolated_trajectory_not_a_jump(sim):
    sim.reset()
    target = [0.0, 0.0, 0.2, 0.0, 0.0, 0.0]
    assert sim.command_head(trajectory(HEAD_JOINTS, target, tfs=1.0))[0] is None
    for _ in range(int(0.5 / sim.dt)):
        sim.step()
    # Half-way through a linear 1 s trajectory the eye is half-way (the stepper could have
    # been there in 0.2 s), within its following lag.
    assert sim.joint_state()[1][2] == pytest.approx(0.1, abs=0.01)


def test_wheel_trajectories_far_from_the_wheel_or_ending_in_motion_are_refused(sim):
    sim.reset()
    reason = sim.command_wheels(trajectory(WHEEL_JOINTS, [500.0, 0.0]), max_jump=100.0)
    assert 'from the wheel angle' in reason
    reason = sim.command_wheels(trajectory(WHEEL_JOINTS, [1.0, 1.0], velocities=[1.0, 1.0]))
    assert 'not zero' in reason
    assert sim.command_wheels(trajectory(WHEEL_JOINTS, [0.0, 2.0], tfs=1.0)) is None
    for _ in range(int(1.5 / sim.dt)):
        sim.step()
    np.testing.assert_allclose(sim.wheel_positions(), [0.0, 2.0], atol=0.02)
    sim.reset()


def test_split_joint_states_come_from_two_broadcasters_at_their_rates():
    s = Simulation(DESC, joint_state_layout='split', joint_state_rate=100.0,
                   wheel_joint_state_rate=50.0, extra_joints=('caster_swivel',),
                   joint_names=[f'robot_{n}' for n in DESC_NAMES])
    try:
        counts = {'head': 0, 'wheels': 0}
        for _ in range(240):
            for group in s.step().joint_states:
                counts[group] += 1
        assert counts == {'head': 100, 'wheels': 50}
        names, q, qd, _ = s.joint_state('wheels')
        assert names == ('robot_left_wheel', 'robot_right_wheel', 'caster_swivel')
        assert s.joint_state('head')[0][0] == 'robot_neck_pan'
    finally:
        s.close()


def test_scenarios_overrides_and_reset(sim):
    sim.set_scenario('orbit')
    for _ in range(int(3.0 / sim.dt)):
        sim.step()
    p, _ = sim.world.target_pose()
    np.testing.assert_allclose(p, sim.scenario(sim.scenario_time), atol=1e-9)
    assert math.degrees(math.atan2(p[1], p[0])) == pytest.approx(10.0, abs=0.1)
    sim.set_target_override((2.0, -1.0, 0.5))
    for _ in range(50):
        sim.step()
    np.testing.assert_allclose(sim.world.target_pose()[0], (2.0, -1.0, 0.5))
    sim.set_scenario('approach')  # a scenario change forgets the override
    sim.step()
    np.testing.assert_allclose(sim.world.target_pose()[0], sim.scenario(0.0))
    # Reset: robot home, scenario time 0, simulated time keeps going.
    assert sim.command_wheels(trajectory(WHEEL_JOINTS, [5.0, 5.0], tfs=1.0)) is None
    for _ in range(240):
        sim.step()
    assert sim.world.robot_pose()[0][0] > 0.1
    t = sim.time
    sim.reset()
    assert sim.time == t and sim.scenario_time == 0.0
    np.testing.assert_allclose(sim.world.robot_pose()[0], 0.0, atol=2e-3)
    np.testing.assert_allclose(sim.joint_state()[1], 0.0, atol=1e-3)
    sim.step()
    assert sim.time > t


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now

    def sleep(self, seconds):
        self.now += seconds


def test_pacer_holds_the_real_time_factor_and_never_bursts():
    clock = FakeClock()
    pacer = Pacer(0.5, max_lag=0.1, clock=clock, sleep=clock.sleep)
    pacer.reset(0.0)
    for k in range(1, 101):
        clock.now += 0.001  # work per step
        pacer.wait(k * 0.01)
    assert clock.now - 100.0 == pytest.approx(2.0)  # 1 s of sim time at RTF 0.5
    # A long stall: the pacer re-anchors instead of running fast afterwards.
    clock.now += 5.0
    assert pacer.wait(1.01) == 0.0
    start = clock.now
    for k in range(2, 12):
        pacer.wait(1.0 + k * 0.01)
    assert clock.now - start == pytest.approx(0.2, abs=1e-9)


def test_rate_meter():
    clock = FakeClock()
    meter = RateMeter(window=2.0, clock=clock)
    for k in range(100):
        clock.now += 0.02
        meter.tick(k * 0.01)
        if k % 2 == 0:
            meter.event('render', 0.004)
    assert meter.real_time_factor() == pytest.approx(0.5)
    assert meter.rate('render') == pytest.approx(25.0, rel=0.03)
    assert meter.mean_duration('render') == pytest.approx(0.004)


def test_projection_matrix_maps_the_principal_point():
    K = DESC.cameras['left'].K
    P = np.array(projection_matrix_from_K(K, 400, 300, 0.02, 30.0)).reshape(4, 4).T
    # A point on the optical axis (OpenGL: -z) lands at the centre of NDC.
    clip = P @ np.array([0.0, 0.0, -2.0, 1.0])
    assert clip[3] == pytest.approx(2.0)
    ndc = clip[:3] / clip[3]
    assert -1.0 < ndc[2] < 1.0
    with pytest.raises(ValueError, match='near'):
        projection_matrix_from_K(K, 400, 300, 1.0, 0.5)


def test_floor_layer_depth_and_horizon():
    K = DESC.cameras['left'].K
    layer = FloorLayer(K, 400, 300, extent=25.0)
    # Camera 1.25 m above the floor, looking along world +x (optical z = x, x = -y, y = -z).
    cam = np.eye(4)
    cam[:3, :3] = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    cam[:3, 3] = (0.0, 0.0, 1.25)
    rgb, depth = layer.render(cam)
    # The horizon is the row through the principal point; the floor ends 25 m away, which
    # row 149.5 + 1.25 * 350 / 25 = 167 sees: sky above, floor below.
    assert np.all(np.isinf(depth[:167])) and np.all(np.isfinite(depth[168:]))
    # Row v sees the floor at depth 1.25 fy / (v - cy).
    for v in (170, 200, 299):
        np.testing.assert_allclose(depth[v], 1.25 * 350.0 / (v - 149.5), rtol=1e-5)
    assert np.all(rgb[:167] == SKY_RGB) and rgb[200:].std() > 10.0
    red = (rgb[:, :, 0].astype(int) > 90) & (rgb[:, :, 1] < 0.3 * rgb[:, :, 0])
    assert not red.any()


def test_inconsistent_settings_are_refused_up_front():
    with pytest.raises(ValueError, match='physics_rate'):
        Simulation(DESC, physics_rate=100.0, joint_state_rate=120.0)
    # Step parameters are checked at start-up even when another scenario runs first.
    with pytest.raises(ValueError, match='jump_max'):
        Simulation(DESC, scenario='static',
                   scenario_params={'step': {'jump_min': 0.5, 'jump_max': 0.2}})
