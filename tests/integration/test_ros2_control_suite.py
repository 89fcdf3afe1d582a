"""The suite on a robot that publishes and names things as a real ros2_control robot may.

The whole suite runs under a namespace (``/robot1``; the simulator's clock stays ``/clock``),
its joint states come from two joint_state_broadcasters (head at 100 Hz, wheels at 50 Hz),
with NaN stepper velocities, NaN efforts and an extra joint the suite does not know, and every
joint has the robot's own name (``robot1_`` + ours, given to each node by ``joint_names``).
Tracking and approach must work as on the reference set-up, and the simulated
joint_trajectory_controllers must reject none of the commands.
"""

import math
import time

import numpy as np
import pytest
from head_kinematics.description import ALL_JOINTS
from std_srvs.srv import Trigger
from support.gaze_rig import assert_still, Rig, stamp

pytestmark = pytest.mark.integration

NAMESPACE = '/robot1'
NAMES = [f'robot1_{n}' for n in ALL_JOINTS]
SIM = {'joint_state_layout': 'split', 'joint_state_rate': 100.0,
       'wheel_joint_state_rate': 50.0, 'extra_joints': ['robot1_caster_swivel']}


@pytest.fixture(scope='module')
def rig():
    r = Rig(namespace=NAMESPACE, sim_params=SIM, joint_names=NAMES,
            name='ros2_control_probe')
    try:
        yield r
    finally:
        codes = r.close()
    assert codes == [0, 0, 0, 0], f'exit codes {codes}'


def test_the_joint_states_are_those_of_two_broadcasters(rig):
    rig.wait_sim(1.0)
    msgs = [m for m in rig.joints.snapshot() if stamp(m) >= rig.now() - 1.0]
    heads = [m for m in msgs if 'robot1_neck_pan' in m.name]
    wheels = [m for m in msgs if 'robot1_left_wheel' in m.name]
    assert heads and wheels and not any(set(h.name) & set(w.name) for h in heads[:1]
                                        for w in wheels[:1])
    # 100 Hz and 50 Hz (+- what the probe may lose best effort).
    assert 80 <= len(heads) <= 101 and 40 <= len(wheels) <= 51, (len(heads), len(wheels))
    assert all(math.isnan(v) for m in heads for v in m.velocity)
    assert 'robot1_caster_swivel' in wheels[-1].name
    # The nodes listened: they report the joint they do not know, and only it (within 5 s of
    # simulated time: gaze/status may come later than the joint states).
    t_end = rig.now() + 5.0
    while True:
        values = rig.status_values(rig.now() - 1.0)
        if any('robot1_caster_swivel' in v.get('unknown_joints', '') for v in values):
            break
        assert rig.now() < t_end, values[-1:]
        rig.wait_sim(0.2)


def test_static_fixation_within_a_pixel(rig):
    t0 = rig.reset('static')
    t1 = rig.wait_sim(3.0)
    s = rig.samples(t0, t1)
    assert_still(s, 'static')
    eu, ev = s.window(t1 - 1.0).errors('symmetric')
    print(f'namespace + split joint states: static error u {eu.max():.2f} px, '
          f'v {ev.max():.2f} px')
    assert eu.max() <= 1.0 and ev.max() <= 1.0, (eu.max(), ev.max())
    rig.assert_no_rejections()


def test_approach_faces_drives_and_stops_short(rig):
    t0 = rig.reset('approach')
    rig.found_after_search(rig.now(), 15.0)
    rig.wait_sim(2.0)
    t_cmd = rig.now()
    response = rig.probe.call(rig.approach_client, Trigger.Request())
    assert response.success, response.message
    start_xy = rig.samples(t_cmd - 0.2, t_cmd).xy[-1]
    deadline = time.monotonic() + 90.0
    while True:
        t_end = rig.wait_sim(0.5)
        recent = rig.samples(t_end - 1.0, t_end)
        moved = np.linalg.norm(recent.xy[-1] - start_xy) > 0.5
        if moved and np.ptp(recent.xy, axis=0).max() < 2e-3 and np.ptp(recent.yaw) < 1e-3:
            break
        assert time.monotonic() < deadline, 'the robot did not arrive and stop'
    s = rig.samples(t_cmd, t_end)
    dist = np.linalg.norm(s.xy - s.xy[0], axis=1)
    i_drive = int(np.argmax(dist > 0.01))
    bearing = math.atan2(s.target[i_drive, 1], s.target[i_drive, 0])
    speed = np.linalg.norm(np.gradient(s.xy, s.t, axis=0), axis=1)
    print(f'namespace + split joint states: approach drove off at '
          f'{math.degrees(bearing):.2f} deg, peak {speed.max():.3f} m/s, stopped '
          f'{s.target[-1, 0]:.3f} m short ({t_end - t0:.1f} s after the reset)')
    assert abs(bearing) <= math.radians(2.0)
    assert speed.max() <= 1.0 * 1.02
    # The reference set-up stops within 3 cm of 0.6 m (test_gaze_hierarchy); with the wheels'
    # joint states at 50 Hz the odometry, and so the stop, is coarser: 0.55 to 0.62 m seen on
    # a loaded machine.
    assert abs(s.target[-1, 0] - 0.60) <= 0.06
    rig.assert_no_rejections()
    assert rig.probe.call(rig.stop_client, Trigger.Request()).success


def test_the_clock_is_the_simulators_outside_the_namespace(rig):
    clock_topics = [name for name, _ in rig.probe.node.get_topic_names_and_types()
                    if name.endswith('clock')]
    assert clock_topics == ['/clock'], clock_topics
    topics = {name for name, _ in rig.probe.node.get_topic_names_and_types()}
    assert '/robot1/joint_states' in topics and '/joint_states' not in topics
