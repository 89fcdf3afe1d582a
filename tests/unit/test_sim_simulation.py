"""The simulation loop's logic: schedules, pacing, scenario / command handling, reset."""

import math

import numpy as np
import pytest

from head_kinematics.description import HEAD_JOINTS, load_description
from sim_bridge.render import FloorLayer, projection_matrix_from_K, SKY_RGB
from sim_bridge.simulation import Pacer, RateMeter, Simulation, Ticker

DESC = load_description()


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


def test_head_commands_reach_the_joints(sim):
    sim.reset()
    clamped = sim.command_head({'left_eye_pan': 0.3, 'neck_tilt': 2.0})
    assert clamped == ['neck_tilt']
    for _ in range(int(2.0 / sim.dt)):
        sim.step()
    names, q, qd = sim.joint_state()
    pos = dict(zip(names, q))
    assert pos['left_eye_pan'] == pytest.approx(0.3, abs=DESC.joint('left_eye_pan').step / 2)
    assert pos['neck_tilt'] <= DESC.joint('neck_tilt').upper
    assert pos['neck_tilt'] > DESC.joint('neck_tilt').upper - DESC.joint('neck_tilt').step
    assert all(pos[n] == 0.0 for n in HEAD_JOINTS if n not in ('left_eye_pan', 'neck_tilt'))
    np.testing.assert_allclose(qd[:6], 0.0)
    with pytest.raises(ValueError, match='unknown'):
        sim.command_head({'jaw': 0.1})


def test_wheel_commands_far_from_the_wheel_are_refused(sim):
    sim.reset()
    with pytest.raises(ValueError, match='from the wheel angle'):
        sim.command_wheels({'left_wheel': 500.0}, max_jump=100.0)
    np.testing.assert_allclose(sim.world.wheel_targets(), 0.0)
    with pytest.raises(ValueError, match='unknown'):
        sim.command_wheels({'front_wheel': 1.0})
    sim.command_wheels({'right_wheel': 2.0}, max_jump=100.0)
    np.testing.assert_allclose(sim.world.wheel_targets(), [0.0, 2.0])
    sim.reset()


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
    sim.command_wheels({'left_wheel': 5.0, 'right_wheel': 5.0})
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
