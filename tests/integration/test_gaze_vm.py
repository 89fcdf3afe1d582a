"""gaze_controller with the virtual_mechanism strategy on the simulated robot.

The real sim_bridge, stereo_perception, base_driver and gaze_controller processes run once for
the module; the cases run in file order and switch behaviour through parameters
(``strategy``, ``virtual_mechanism.*``, the sim_bridge ``scenario``), ``sim_bridge/reset`` and
``sim/set_target_pose``. Pixel errors are measured on the ground truth of the rendered images
(``support.groundtruth``: sim/target_pose, sim/robot_pose and joint_states, published together
at every joint-state instant), never on the controller's estimate. Waits are in simulated time.

The strategy verges both eyes on the target, so the error of a sample is the larger of the two
cameras' distances (px) from the image centre. A stepper step (0.072 deg) moves the image by
0.44 px at f = 350 px.
"""

import math
import os

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from head_kinematics.description import HEAD_JOINTS, load_description
from head_kinematics.ros_utils import stamp_to_sec
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from support.gaze_rig import assert_no_rejections
from support.groundtruth import head_joints, model, target_in_base, yaw_of
from support.rosgraph import (node_parameters, NodeProcess, new_domain_id, Probe,
                              SENSOR_RECORD_QOS, wait_for, wait_for_time)

pytestmark = pytest.mark.integration

DESC = load_description()
CAM = DESC.cameras['left']
CENTRE = np.array([CAM.cx, CAM.cy])
WIDTH, HEIGHT = CAM.width, CAM.height
EYE_HEIGHT = 1.25
VM = node_parameters('gaze_controller')['virtual_mechanism']
# W of the physical joints: base yaw, then HEAD_JOINTS (the virtual lengths have no travel).
WEIGHTS = np.array(VM['weights'])[[0, 1, 2, 3, 4, 6, 7]]
TILT = HEAD_JOINTS.index('neck_tilt')
EYE_PANS = [HEAD_JOINTS.index('left_eye_pan'), HEAD_JOINTS.index('right_eye_pan')]
NECK_PAN = HEAD_JOINTS.index('neck_pan')
# A deliberately wrong kinematic model (rad, HEAD_JOINTS order), as in paper 001 section 3.1.2.
# Both eye tilts carry the same error, as on paper 001's head whose eyes share one tilt joint:
# tilt errors that differ between the eyes give the wrong model vertical disparity, its optical
# axes no longer meet, and no pose centres the target in both images.
OFFSETS = [math.radians(v) for v in (2.0, -1.5, 1.5, 1.0, -1.0, 1.0)]
# GAZE_VM_COMPARE=1 runs the orbit with the hierarchy strategy too and prints its resource
# figures next to these (23 s more of simulated time than the test budget has room for).
COMPARE = os.environ.get('GAZE_VM_COMPARE', '') not in ('', '0')


def stamp(msg):
    """Header stamp of a message, s."""
    return stamp_to_sec(msg.header.stamp)


def parameter(name, value):
    """An rcl_interfaces/Parameter of a bool, float, str or list of floats."""
    if isinstance(value, bool):
        pv = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    elif isinstance(value, float):
        pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    elif isinstance(value, str):
        pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    else:
        pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                            double_array_value=[float(v) for v in value])
    return Parameter(name=name, value=pv)


class Samples:
    """Ground truth at every joint state of a window: t (s), pixels (N, 2, 2), q, base yaw."""

    def __init__(self, t, uv, q, yaw):
        self.t, self.uv, self.q, self.yaw = t, uv, q, yaw

    def error(self):
        """Per sample, the larger distance (px) of the two cameras' target from the centre."""
        return np.linalg.norm(self.uv - CENTRE, axis=2).max(axis=1)

    def symmetric_error(self):
        """Per sample, the larger of |du_l + du_r| / 2 and |dv_l + dv_r| / 2 (px): the error
        of the hierarchy's symmetric eye pose, which keeps the target off-centre on purpose."""
        offsets = self.uv - CENTRE
        return np.abs(offsets.sum(axis=1) / 2.0).max(axis=1)

    def travel(self):
        """Summed absolute motion (rad) of base yaw and the six head joints."""
        joints = np.column_stack([self.yaw, self.q])
        return np.abs(np.diff(joints, axis=0)).sum(axis=0)


class Rig:
    """The four processes, a probe, and helpers in simulated time."""

    def __init__(self):
        d = self.domain = new_domain_id()
        self.procs = {
            'sim_bridge': NodeProcess('sim_bridge', 'sim_bridge', d,
                                      params={'scenario': 'static', 'stats_period': 1.0}),
            'stereo_perception': NodeProcess('stereo_perception', 'stereo_perception', d),
            'base_driver': NodeProcess('base_driver', 'base_driver', d),
            'gaze_controller': NodeProcess('gaze_controller', 'gaze_controller', d,
                                           params={'strategy': 'virtual_mechanism'}),
        }
        p = self.probe = Probe(d, name='gaze_vm_probe')
        self.joints = p.recorder(JointState, 'joint_states', qos=SENSOR_RECORD_QOS)
        self.targets = p.recorder(PoseStamped, 'sim/target_pose', qos=SENSOR_RECORD_QOS)
        self.robots = p.recorder(PoseStamped, 'sim/robot_pose', qos=SENSOR_RECORD_QOS)
        self.status = p.recorder(DiagnosticArray, 'gaze/status')
        self.stats = p.recorder(DiagnosticArray, 'sim/stats')
        # The head commands' poses, stamped with their images' stamp (the commands themselves
        # carry a zero stamp: start at arrival).
        self.commands = p.recorder(JointState, 'gaze/desired_pose')
        self.points = p.recorder(PointStamped, 'target/point')
        self.set_target_pub = p.publisher(PoseStamped, 'sim/set_target_pose')
        self.reset_client = p.client(Trigger, 'sim_bridge/reset')
        self.approach_client = p.client(Trigger, 'gaze_controller/approach')
        self.param_clients = {n: p.client(SetParameters, f'{n}/set_parameters')
                              for n in ('sim_bridge', 'gaze_controller')}
        self.joints.wait(1, timeout=60.0)
        self.status.wait(1, timeout=60.0)
        p.wait_for_subscribers(self.set_target_pub)

    def close(self):
        codes = [proc.stop() for proc in self.procs.values()]
        self.probe.close()
        return codes

    def now(self):
        """Newest simulated time (s): the stamp of the newest joint state."""
        return stamp(self.joints.last())

    def wait_sim(self, duration):
        """Block until ``duration`` s of simulated time have passed; returns the sim time."""
        t_end = self.now() + duration
        wait_for_time(self.now, t_end, f'{duration:.1f} s of simulated time')
        dead = [n for n, p in self.procs.items() if not p.alive()]
        assert not dead, f'processes died: {dead}'
        return self.now()

    def try_params(self, node, **values):
        """Set parameters of a node in one request (``a__b`` names ``a.b``); the results."""
        req = SetParameters.Request(parameters=[
            parameter(k.replace('__', '.'), v) for k, v in values.items()])
        return self.probe.call(self.param_clients[node], req).results

    def set_params(self, node, **values):
        """Set parameters of a node in one request; they must be accepted."""
        results = self.try_params(node, **values)
        assert all(r.successful for r in results), [r.reason for r in results]

    def restart_perception(self, **params):
        """Restart stereo_perception with extra parameters (start-time only ones)."""
        self.procs['stereo_perception'].stop()
        self.procs['stereo_perception'] = NodeProcess(
            'stereo_perception', 'stereo_perception', self.domain, params=params)

    def reset(self, scenario):
        """Scenario ``scenario``, robot at the origin, head home; returns the sim time."""
        self.set_params('sim_bridge', scenario=scenario)
        assert self.probe.call(self.reset_client, Trigger.Request()).success
        return self.wait_sim(0.2)

    def put_target_ahead(self, forward=1.5, left=0.2):
        """The target at eye height, ``forward`` and ``left`` (m) of the robot's pose now."""
        robot = self.robots.last().pose
        heading = yaw_of(robot)
        c, s = math.cos(heading), math.sin(heading)
        msg = PoseStamped()
        msg.header.frame_id = 'world'
        msg.pose.position.x = robot.position.x + c * forward - s * left
        msg.pose.position.y = robot.position.y + s * forward + c * left
        msg.pose.position.z = EYE_HEIGHT
        msg.pose.orientation.w = 1.0
        self.set_target_pub.publish(msg)
        wait_for(lambda: abs(self.targets.last().pose.position.x - msg.pose.position.x) < 1e-6,
                 10.0, 'the target at its new pose')

    def samples(self, t0, t1=math.inf):
        """Ground truth at every joint state with t0 <= stamp <= t1."""
        js = [m for m in self.joints.snapshot() if t0 <= stamp(m) <= t1]
        if js:
            for rec in (self.targets, self.robots):
                rec.wait_stamp(stamp(js[-1]))
        targets = {round(stamp(m), 4): m for m in self.targets.snapshot()}
        robots = {round(stamp(m), 4): m for m in self.robots.snapshot()}
        rows = []
        for m in js:
            key = round(stamp(m), 4)
            if key not in targets or key not in robots:
                continue
            q = head_joints(m)
            uv = model().project_both(q, target_in_base(targets[key], robots[key]))
            rows.append((stamp(m), np.array(uv), q, yaw_of(robots[key].pose)))
        assert rows, 'no ground-truth samples in the window'
        t, uv, q, yaw = zip(*rows)
        return Samples(np.array(t), np.array(uv), np.array(q), np.unwrap(np.array(yaw)))

    def status_values(self, t0):
        """gaze/status key-value dicts stamped since sim time t0."""
        return [{kv.key: kv.value for kv in m.status[0].values}
                for m in self.status.snapshot() if stamp(m) >= t0]


@pytest.fixture(scope='module')
def rig():
    r = Rig()
    try:
        yield r
    finally:
        codes = r.close()
    assert codes == [0, 0, 0, 0], f'exit codes {codes}'


def print_resources(name, s, sweep, error):
    """Print joint travel (deg) per joint and weighted by W (the resource the weights price)."""
    travel = np.degrees(s.travel())
    names = ('base_yaw',) + HEAD_JOINTS
    cells = ', '.join(f'{n} {v:.1f}' for n, v in zip(names, travel))
    print(f'\n[{name}] orbit of {sweep:.0f} deg: travel (deg) {cells}; '
          f'W-weighted travel {WEIGHTS @ travel:.1f} (W = {WEIGHTS.tolist()}); '
          f'error p95 {np.percentile(error, 95):.2f} px, max {error.max():.2f} px')


# -- cases -----------------------------------------------------------------------------------

def test_static_both_eyes_centred_and_the_eyes_do_the_work(rig):
    t1 = rig.wait_sim(3.0)
    s = rig.samples(t1 - 1.0, t1)
    error = s.error()
    # Settled: within about two steps in both images.
    assert error.max() <= 1.0, error.max()
    travel = s.travel()
    whole = rig.samples(0.0, t1)
    q = whole.q[-1]
    # The target sits 13 deg from the right eye's axis at home and 2 deg from the left's: the
    # right eye turns most, the neck a little, the base (inside its dead zone) hardly.
    assert abs(q[EYE_PANS[1]]) > 5.0 * abs(q[NECK_PAN]) > 0.0
    assert abs(whole.yaw[-1] - whole.yaw[0]) < abs(q[NECK_PAN])
    assert travel[0] < math.radians(0.1), 'the base still turns after settling'
    status = rig.status_values(t1 - 1.0)
    assert status and all(v['strategy'] == 'virtual_mechanism' for v in status)
    assert all(float(v['vm_damping']) == 0.0 for v in status)
    assert_no_rejections(rig.stats, rig.now())


def test_switching_strategy_does_not_jump_the_commands(rig):
    rig.set_params('gaze_controller', strategy='hierarchy')
    rig.wait_sim(1.5)
    t_switch = rig.now()
    rig.set_params('gaze_controller', strategy='virtual_mechanism')
    t1 = rig.wait_sim(2.0)
    commands = [m for m in rig.commands.snapshot() if stamp(m) >= t_switch]
    assert len(commands) > 30
    positions = np.array([m.position[:6] for m in commands])
    # The new strategy starts from the measured pose and turns the eyes from the hierarchy's
    # symmetric pose to a vergence on the target (~6 deg) at its own pace: no command jumps.
    steps = np.degrees(np.abs(np.diff(positions, axis=0)))
    assert steps.max() <= 2.0, steps.max()
    assert rig.samples(t1 - 0.5, t1).error().max() <= 1.0


def test_nod_in_the_null_space_keeps_the_target_centred(rig):
    # Paper 001 section 3.3. The eyes step at the 30 Hz command rate while the neck moves on:
    # at 0.2 Hz the image sweeps by at most 0.7 px between two commands.
    amplitude, frequency = 0.1, 0.2
    omega = 2.0 * math.pi * frequency
    results = {}
    for projected in (True, False):
        rig.set_params('gaze_controller', virtual_mechanism__null_space='nod',
                       virtual_mechanism__nod_amplitude=amplitude,
                       virtual_mechanism__nod_frequency=frequency,
                       virtual_mechanism__project_null_space=projected)
        t0 = rig.wait_sim(1.0)
        t1 = rig.wait_sim(1.0 / frequency)
        s = rig.samples(t0, t1)
        tilt = s.q[:, TILT]
        A = np.column_stack([np.sin(omega * s.t), np.cos(omega * s.t), np.ones_like(s.t)])
        coef, *_ = np.linalg.lstsq(A, tilt, rcond=None)
        fitted = math.hypot(coef[0], coef[1])
        residual = np.sqrt(np.mean((A @ coef - tilt) ** 2))
        error = s.error()
        results[projected] = (fitted, residual, np.percentile(error, 95), error.max())
    rig.set_params('gaze_controller', virtual_mechanism__null_space='posture',
                   virtual_mechanism__project_null_space=True)
    (amp_n, res_n, p95_n, max_n), (amp_free, _, p95_free, max_free) = (results[True],
                                                                       results[False])
    print(f'\n[nod] A = {amplitude} rad at {frequency} Hz. With the null-space projection: '
          f'tilt amplitude {amp_n:.4f} rad (fit residual {res_n:.4f} rad), error p95 '
          f'{p95_n:.2f} px (max {max_n:.2f}). Without: amplitude {amp_free:.4f} rad, error p95 '
          f'{p95_free:.2f} px (max {max_free:.2f}), {p95_free / p95_n:.1f} times larger')
    assert abs(amp_n - amplitude) <= 0.1 * amplitude, amp_n
    assert res_n <= 0.1 * amplitude, res_n
    # The head's commands go through a joint_trajectory_controller that interpolates from the
    # measured joints at each command's arrival (as on a real head): 2.2 px p95 where an ideal
    # stepper that jumped on each command gave under 2.
    assert p95_n <= 2.5, p95_n
    # Without the projection the nod shows in the images 11 px p95 (as with the ideal
    # stepper): 4.7 to 6.5 times the projected error.
    assert p95_free >= 4.0 * p95_n, (p95_free, p95_n)
    # Back to the posture task: wait until the neck has returned level (within 0.2 deg) and the
    # fixation has settled, so the next case starts from rest.
    deadline = rig.now() + 10.0
    while True:
        t = rig.wait_sim(0.25)
        settled = rig.samples(t - 0.25, t)
        if (np.abs(settled.q[:, TILT]).max() <= math.radians(0.2) and
                settled.error().max() <= 1.0):
            break
        assert t < deadline, 'the neck did not return level after the nod'


@pytest.mark.parametrize('name,value', [
    ('virtual_mechanism__weights', [1.0] * 8),
    ('virtual_mechanism__weights', [10.0, 0.5, 0.5, 0.05, 0.0, 1e-5, 0.05, 0.05, 1e-5]),
    ('virtual_mechanism__null_space', 'dance'),
    ('virtual_mechanism__joint_offsets', [0.0] * 5),
    ('virtual_mechanism__gain', -1.0),
])
def test_bad_parameter_is_refused_and_tracking_goes_on(rig, name, value):
    results = rig.try_params('gaze_controller', **{name: value})
    assert not results[0].successful
    assert name.split('__')[1] in results[0].reason, results[0].reason
    t1 = rig.wait_sim(0.5)
    status = rig.status_values(t1 - 0.3)
    assert status and all(v['strategy'] == 'virtual_mechanism' and 'vm_damping' in v
                          for v in status)
    # Nothing was rebuilt: the fixation goes on undisturbed.
    assert rig.samples(t1 - 0.5, t1).error().max() <= 2.0


@pytest.mark.slow
def test_orbit_keeps_the_target_in_both_images_and_turns_the_base_less(rig):
    sweep = 200.0
    t0 = rig.reset('orbit')
    # Lead-in (2 s) plus the sweep at 10 deg/s and one second more.
    t1 = rig.wait_sim(23.0)
    s = rig.samples(t0 + 0.5, t1)
    print_resources('virtual_mechanism', s, sweep, s.error())
    for side in (0, 1):
        u, v = s.uv[:, side, 0], s.uv[:, side, 1]
        assert np.all((u >= 0) & (u <= WIDTH - 1) & (v >= 0) & (v <= HEIGHT - 1)), \
            'the target left an image'
    p95 = np.percentile(s.error(), 95)
    assert p95 <= 6.0, p95
    assert_no_rejections(rig.stats, rig.now())
    # The head takes a share of the turn: the base turns less than the target went round.
    turn = math.degrees(s.yaw[-1] - s.yaw[0])
    print(f'[virtual_mechanism] base turned {turn:.1f} deg of the {sweep:.0f} deg sweep')
    assert 90.0 < turn < sweep - 10.0, turn
    if COMPARE:
        rig.set_params('gaze_controller', strategy='hierarchy')
        try:
            t0 = rig.reset('orbit')
            t1 = rig.wait_sim(23.0)
            h = rig.samples(t0 + 0.5, t1)
            print_resources('hierarchy (symmetric eye pose)', h, sweep, h.symmetric_error())
        finally:
            rig.set_params('gaze_controller', strategy='virtual_mechanism')


def test_approach_faces_the_target_drives_and_stops_short(rig):
    # docs/robot.md's approach scenario: 2.2 m away, 35 deg left, outside both fields of view.
    t0 = rig.reset('approach')
    wait_for(lambda: sum(v.get('target_lost') == '0' for v in rig.status_values(t0)) > 30,
             60.0, 'the target found and tracked')
    t_cmd = rig.wait_sim(1.0)
    start = rig.robots.last().pose.position
    response = rig.probe.call(rig.approach_client, Trigger.Request())
    assert response.success, response.message

    def arrived():
        window = [m for m in rig.robots.snapshot()[-240:] if stamp(m) >= rig.now() - 1.0]
        xy = np.array([(m.pose.position.x, m.pose.position.y) for m in window])
        phases = [v.get('approach_phase') for v in rig.status_values(rig.now() - 0.2)]
        return (len(xy) > 60 and np.hypot(xy[-1, 0] - start.x, xy[-1, 1] - start.y) > 0.5
                and np.ptp(xy, axis=0).max() < 2e-3 and 'arrived' in phases)
    wait_for(arrived, 90.0, 'the robot to arrive and stop')
    t_end = rig.now()
    s = rig.samples(t_cmd, t_end)
    poses = {round(stamp(m), 4): m for m in rig.robots.snapshot()}
    targets = {round(stamp(m), 4): m for m in rig.targets.snapshot()}
    keys = [k for k in sorted(poses) if t_cmd <= k <= t_end and k in targets]
    xy = np.array([(poses[k].pose.position.x, poses[k].pose.position.y) for k in keys])
    ahead = np.array([target_in_base(targets[k], poses[k]) for k in keys])
    t = np.array(keys)
    dist = np.hypot(xy[:, 0] - xy[0, 0], xy[:, 1] - xy[0, 1])
    i_drive = int(np.argmax(dist > 0.01))
    bearing = math.atan2(ahead[i_drive, 1], ahead[i_drive, 0])
    speed = np.hypot(*np.gradient(xy, t, axis=0).T)
    driving = np.interp(s.t, t, speed) > 0.05
    error = s.error()
    print(f'\n[virtual_mechanism] approach: drove off at {math.degrees(bearing):.2f} deg, peak '
          f'{speed.max():.3f} m/s, stopped {ahead[-1, 0]:.3f} m short; while driving error max '
          f'{error[driving].max():.1f} px, p95 {np.percentile(error[driving], 95):.1f} px')
    assert abs(bearing) <= math.radians(2.0), f'drove off at {math.degrees(bearing):.2f} deg'
    assert speed.max() <= 1.0 * 1.02, speed.max()
    assert abs(ahead[-1, 0] - 0.60) <= 0.03, ahead[-1, 0]
    # docs/robot.md: the target within +-50 px (u) and +-20 px (v) of where it should be; the
    # mechanism centres it in both images.
    offsets = np.abs(s.uv[driving] - CENTRE)
    assert offsets[..., 0].max() <= 50.0 and offsets[..., 1].max() <= 20.0, offsets.max((0, 1))
    assert rig.status_values(t_cmd)[-1]['mode'] == 'approach'
    assert_no_rejections(rig.stats, rig.now())
    rig.set_params('gaze_controller', mode='track')


def test_approach_without_the_base_joint_is_refused_with_the_reason(rig):
    rig.set_params('gaze_controller', virtual_mechanism__include_base=False)
    try:
        results = rig.try_params('gaze_controller', mode='approach')
        assert not results[0].successful and 'include_base' in results[0].reason, results
        response = rig.probe.call(rig.approach_client, Trigger.Request())
        assert not response.success and 'include_base' in response.message, response.message
        t1 = rig.wait_sim(0.3)
        status = rig.status_values(t1 - 0.2)
        assert status and all(v['mode'] == 'track' for v in status)
    finally:
        rig.set_params('gaze_controller', virtual_mechanism__include_base=True)


def test_same_wrong_model_in_perception_and_control_still_fixates(rig):
    rig.put_target_ahead(1.5, 0.2)
    rig.wait_sim(2.0)
    # A wrong model's rays need not meet: let the perception triangulate them anyway.
    rig.restart_perception(joint_offsets=OFFSETS, max_reprojection_error=50.0)
    rig.set_params('gaze_controller', virtual_mechanism__joint_offsets=OFFSETS)
    t_restart = rig.now()
    # Tracked by the new perception: its target points (stamped after the restart; the old
    # process has exited), then the controller's status on them. (The status alone may still
    # say tracked on the old process' last points for target_timeout: the new one, still
    # starting, would then miss the target's move below.)
    wait_for(lambda: (m := rig.points.last()) is not None and stamp(m) > t_restart, 60.0,
             'target points from the restarted stereo_perception')
    t_points = stamp(rig.points.last())
    wait_for(lambda: any(v.get('target_lost') == '0' and 'vm_damping' in v
                         for v in rig.status_values(t_points)), 30.0, 'the target tracked')
    # A new place (12 deg away, still in view): the wrong model must bring the eyes there.
    rig.put_target_ahead(1.5, -0.1)
    t1 = rig.wait_sim(3.5)
    same = rig.samples(t1 - 1.0, t1).error().max()
    rig.set_params('gaze_controller', virtual_mechanism__joint_offsets=[0.0] * 6)
    t1 = rig.wait_sim(3.5)
    perception_only = rig.samples(t1 - 1.0, t1).error()
    print(f'\n[model error] offsets {np.round(np.degrees(OFFSETS), 2).tolist()} deg: the same '
          f'model in perception and control, max error {same:.2f} px; in the perception only, '
          f'error {perception_only.min():.2f} to {perception_only.max():.2f} px')
    assert same < 3.0, same
    assert perception_only.min() > max(3.0 * same, 5.0), (perception_only.min(), same)
