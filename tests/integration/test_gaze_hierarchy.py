"""gaze_controller with the hierarchy strategy on the simulated robot: what the cameras see.

The real sim_bridge, stereo_perception, base_driver and gaze_controller processes run once for
the module; the cases run in file order and switch scenarios through the sim_bridge
``scenario`` parameter, ``sim_bridge/reset`` and ``sim/set_target_pose``. Every pixel error is
measured on the ground truth of the rendered images (``support.groundtruth``: sim/target_pose,
sim/robot_pose and joint_states), never on the controller's own estimate. Waits are in
simulated time.

A target outside both images is found by the controller's search (the eyes sweep while the
neck and the base hold): the approach starts from the home pose with the target 35 deg to the
left, outside both views (+-29.7 deg), and the step scenario's jumps may leave the view.

Errors follow the issue's definitions: for the ``symmetric`` eye policy |du_l + du_r| / 2 and
|dv_l + dv_r| / 2 (px), for ``verge`` |du| and |dv| in both images. Tolerances come from the
robot's resolution: a stepper step (0.072 deg) moves the image by 0.44 px.

Set ``GAZE_TEST_PLOTS=<folder>`` to write a PNG of u / v and the joints for each scenario.
"""

import math
import os
from pathlib import Path
import time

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
from support.groundtruth import head_joints, model, target_in_base, yaw_of
from support.rosgraph import CONFIG, NodeProcess, new_domain_id, Probe, SENSOR_RECORD_QOS, wait_for
import yaml

pytestmark = pytest.mark.integration

DESC = load_description()
CAM = DESC.cameras['left']
CX, CY = CAM.cx, CAM.cy
WIDTH, HEIGHT = CAM.width, CAM.height
EYE_HEIGHT = 1.25
STEP_PX = CAM.fx * DESC.joints['left_eye_pan'].step  # image motion of one step, ~0.44 px
with open(CONFIG / 'gaze_controller.yaml', encoding='utf-8') as _f:
    GAZE = yaml.safe_load(_f)['gaze_controller']['ros__parameters']
HIER = GAZE['hierarchy']
EYE_PAN_LIMIT = HIER['eye_pan_working_limit']
HEAD_PAN_MAX = HIER['head_pan_max']
NECK = [HEAD_JOINTS.index('neck_pan'), HEAD_JOINTS.index('neck_tilt')]
EYE_PANS = [HEAD_JOINTS.index('left_eye_pan'), HEAD_JOINTS.index('right_eye_pan')]
PLOTS = os.environ.get('GAZE_TEST_PLOTS')


def stamp(msg):
    """Header stamp of a message, s."""
    return stamp_to_sec(msg.header.stamp)


class Samples:
    """Ground truth at every joint state of a time window, as arrays."""

    def __init__(self, t, uv_left, uv_right, q, yaw, xy, target):
        self.t = t
        self.uv_left = uv_left
        self.uv_right = uv_right
        self.q = q
        self.yaw = yaw
        self.xy = xy
        self.target = target  # target in base_link (m)

    def __len__(self):
        return len(self.t)

    def errors(self, policy='symmetric'):
        """(error_u, error_v) per sample (px) as the issue defines them for ``policy``."""
        du_l, dv_l = self.uv_left[:, 0] - CX, self.uv_left[:, 1] - CY
        du_r, dv_r = self.uv_right[:, 0] - CX, self.uv_right[:, 1] - CY
        if policy == 'symmetric':
            return np.abs(du_l + du_r) / 2.0, np.abs(dv_l + dv_r) / 2.0
        return (np.maximum(np.abs(du_l), np.abs(du_r)),
                np.maximum(np.abs(dv_l), np.abs(dv_r)))

    def window(self, t0, t1=math.inf):
        """The samples with t0 <= t <= t1."""
        m = (self.t >= t0) & (self.t <= t1)
        return Samples(self.t[m], self.uv_left[m], self.uv_right[m], self.q[m], self.yaw[m],
                       self.xy[m], self.target[m])


class Rig:
    """The four processes, a probe and helpers to drive scenarios in simulated time."""

    def __init__(self):
        self.domain = new_domain_id()
        d = self.domain
        self.procs = [
            NodeProcess('sim_bridge', 'sim_bridge', d, params={'scenario': 'static'}),
            NodeProcess('stereo_perception', 'stereo_perception', d),
            NodeProcess('base_driver', 'base_driver', d),
            NodeProcess('gaze_controller', 'gaze_controller', d),
        ]
        p = self.probe = Probe(d, name='gaze_hierarchy_probe')
        self.joints = p.recorder(JointState, 'joint_states', qos=SENSOR_RECORD_QOS)
        self.targets = p.recorder(PoseStamped, 'sim/target_pose', qos=SENSOR_RECORD_QOS)
        self.robots = p.recorder(PoseStamped, 'sim/robot_pose', qos=SENSOR_RECORD_QOS)
        self.points = p.recorder(PointStamped, 'target/point')
        self.goals = p.recorder(PoseStamped, 'base_driver/goal')
        self.status = p.recorder(DiagnosticArray, 'gaze/status')
        self.desired = p.recorder(JointState, 'gaze/desired_pose')
        self.set_target_pub = p.publisher(PoseStamped, 'sim/set_target_pose')
        self.reset_client = p.client(Trigger, 'sim_bridge/reset')
        self.approach_client = p.client(Trigger, 'gaze_controller/approach')
        self.stop_client = p.client(Trigger, 'gaze_controller/stop')
        self.param_clients = {n: p.client(SetParameters, f'{n}/set_parameters')
                              for n in ('sim_bridge', 'gaze_controller')}
        self.joints.wait(1, timeout=60.0)
        self.points.wait(1, timeout=60.0)
        p.wait_for_subscribers(self.set_target_pub)

    def close(self):
        codes = [proc.stop() for proc in self.procs]
        self.probe.close()
        return codes

    # -- time --------------------------------------------------------------------------------

    def now(self):
        """Newest simulated time (s): the stamp of the newest joint state."""
        return stamp(self.joints.last())

    def wait_sim(self, duration):
        """Block until ``duration`` s of simulated time have passed."""
        t_end = self.now() + duration
        wait_for(lambda: self.now() >= t_end, 5.0 + 4.0 * duration,
                 f'{duration:.1f} s of simulated time')
        self.assert_alive()
        return self.now()

    def assert_alive(self):
        dead = [p.name for p in self.procs if not p.alive()]
        assert not dead, f'processes died: {dead}'

    # -- commands ----------------------------------------------------------------------------

    def set_param(self, node, name, value):
        """Set one parameter of a node through its set_parameters service."""
        if isinstance(value, str):
            pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
        elif isinstance(value, float):
            pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
        else:
            raise TypeError(value)
        req = SetParameters.Request(parameters=[Parameter(name=name, value=pv)])
        return self.probe.call(self.param_clients[node], req).results[0]

    def reset(self, scenario):
        """Scenario ``scenario``, robot at the origin, head home; returns the reset's sim time."""
        assert self.set_param('sim_bridge', 'scenario', scenario).successful
        t_reset = self.now()
        assert self.probe.call(self.reset_client, Trigger.Request()).success
        self.wait_sim(0.1)
        return t_reset

    def put_target(self, azimuth, distance=1.5, elevation=0.0, relative_to=None):
        """Put the target at an azimuth / elevation (rad) and distance (m) from the eye-height
        point above the robot (its current pose when ``relative_to`` is a robot pose)."""
        x0, y0, heading = 0.0, 0.0, 0.0
        if relative_to is not None:
            x0, y0 = relative_to.pose.position.x, relative_to.pose.position.y
            heading = yaw_of(relative_to.pose)
        ce = math.cos(elevation)
        msg = PoseStamped()
        msg.header.frame_id = 'world'
        msg.pose.position.x = x0 + distance * ce * math.cos(heading + azimuth)
        msg.pose.position.y = y0 + distance * ce * math.sin(heading + azimuth)
        msg.pose.position.z = EYE_HEIGHT + distance * math.sin(elevation)
        msg.pose.orientation.w = 1.0
        t_before = self.now()
        self.set_target_pub.publish(msg)
        xyz = np.array([msg.pose.position.x, msg.pose.position.y, msg.pose.position.z])

        def jump_instant():
            """Stamp of the first ground-truth target pose at the new place, or None."""
            for m in self.targets.snapshot()[-400:]:
                p = m.pose.position
                if stamp(m) >= t_before and np.linalg.norm([p.x, p.y, p.z] - xyz) < 1e-6:
                    return stamp(m)
            return None
        wait_for(lambda: jump_instant() is not None, 10.0, 'the target at its new pose')
        return jump_instant()

    # -- ground truth ------------------------------------------------------------------------

    def samples(self, t0, t1=math.inf):
        """Ground truth at every joint state with t0 <= stamp <= t1."""
        js = [m for m in self.joints.snapshot() if t0 <= stamp(m) <= t1]
        if js:
            for rec in (self.targets, self.robots):
                rec.wait_stamp(stamp(js[-1]))
        targets = {round(stamp(m), 4): m for m in self.targets.snapshot()}
        robots = {round(stamp(m), 4): m for m in self.robots.snapshot()}
        rows = []
        mdl = model()
        for m in js:
            key = round(stamp(m), 4)
            tp, rp = targets.get(key), robots.get(key)
            if tp is None or rp is None:
                continue
            q = head_joints(m)
            p_base = target_in_base(tp, rp)
            uv_l, uv_r = mdl.project_both(q, p_base)
            rows.append((stamp(m), uv_l, uv_r, q, yaw_of(rp.pose),
                         (rp.pose.position.x, rp.pose.position.y), p_base))
        assert rows, 'no ground-truth samples in the window'
        cols = list(zip(*rows))
        return Samples(np.array(cols[0]), np.array(cols[1]), np.array(cols[2]),
                       np.array(cols[3]), np.unwrap(np.array(cols[4])), np.array(cols[5]),
                       np.array(cols[6]))

    def wait_status(self, predicate, t0, duration, what):
        """Wait up to ``duration`` s of simulated time until ``predicate`` holds for the
        gaze/status dicts published since sim time ``t0`` (oldest first)."""
        t_end = self.now() + duration
        while not predicate(self.status_values(t0)):
            assert self.now() < t_end, f'{what} within {duration:.1f} s of simulated time'
            self.wait_sim(0.1)
        return self.now()

    def found_after_search(self, t0, duration):
        """Wait until, since ``t0``, the eyes searched and the target was then tracked
        again; returns the sim time of the first status seeing it."""
        def found(values):
            i = next((k for k, v in enumerate(values) if v.get('searching') == '1'), None)
            return i is not None and any(v['target_lost'] == '0' for v in values[i:])
        self.wait_status(found, t0, duration, 'the target found by the search')
        msgs = [m for m in self.status.snapshot() if stamp(m) >= t0]
        values = [{kv.key: kv.value for kv in m.status[0].values} for m in msgs]
        i = next(k for k, v in enumerate(values) if v.get('searching') == '1')
        return next(stamp(m) for m, v in zip(msgs[i:], values[i:]) if v['target_lost'] == '0')

    def status_values(self, t0):
        """gaze/status key-value dicts published since sim time t0."""
        return [{kv.key: kv.value for kv in m.status[0].values}
                for m in self.status.snapshot() if stamp(m) >= t0]

    def plot(self, name, s, policy='symmetric'):
        """Write u, v errors, joints and base yaw to $GAZE_TEST_PLOTS/<name>.png."""
        if not PLOTS:
            return
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        eu, ev = s.errors(policy)
        t = s.t - s.t[0]
        fig, ax = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
        ax[0].plot(t, s.uv_left[:, 0] - CX, label='du left')
        ax[0].plot(t, s.uv_right[:, 0] - CX, label='du right')
        ax[0].plot(t, eu, 'k', label=f'{policy} error u')
        ax[1].plot(t, s.uv_left[:, 1] - CY, label='dv left')
        ax[1].plot(t, s.uv_right[:, 1] - CY, label='dv right')
        ax[1].plot(t, ev, 'k', label=f'{policy} error v')
        for i, n in enumerate(HEAD_JOINTS):
            ax[2].plot(t, np.degrees(s.q[:, i]), label=n)
        ax[2].plot(t, np.degrees(s.yaw - s.yaw[0]), 'k', label='base yaw')
        # Far outside an image the projection grows without bound: keep the axes readable
        # and shade the spans with the target outside either image.
        ax[0].set_ylim(-1.5 * WIDTH, 1.5 * WIDTH)
        ax[1].set_ylim(-1.5 * HEIGHT, 1.5 * HEIGHT)
        out = ~inside_both(s)
        for a in ax[:2]:
            a.fill_between(t, 0, 1, where=out, color='0.85', transform=a.get_xaxis_transform(),
                           label='outside an image')
        for a, unit in zip(ax, ('px', 'px', 'deg')):
            a.grid()
            a.legend(loc='upper right', fontsize=7)
            a.set_ylabel(unit)
        ax[2].set_xlabel('simulated time (s)')
        Path(PLOTS).mkdir(parents=True, exist_ok=True)
        fig.savefig(Path(PLOTS) / f'{name}.png', dpi=70)
        plt.close(fig)


@pytest.fixture(scope='module')
def rig():
    r = Rig()
    try:
        yield r
    finally:
        codes = r.close()
    assert codes == [0, 0, 0, 0], f'exit codes {codes}'


def settle_time(s, t_jump, tol_px, policy='symmetric'):
    """Time (s) after ``t_jump`` from which both errors stay within ``tol_px`` (inf if never)."""
    eu, ev = s.errors(policy)
    bad = np.nonzero((eu > tol_px) | (ev > tol_px))[0]
    if len(bad) == 0:
        return 0.0
    if bad[-1] == len(s) - 1:
        return math.inf
    return s.t[bad[-1] + 1] - t_jump


def inside_both(s, margin=0.0):
    """Per sample: the target's true pixel lies inside both images (``margin`` px in)."""
    ok = np.ones(len(s), dtype=bool)
    for uv in (s.uv_left, s.uv_right):
        ok &= (uv[:, 0] >= margin) & (uv[:, 0] <= WIDTH - 1 - margin)
        ok &= (uv[:, 1] >= margin) & (uv[:, 1] <= HEIGHT - 1 - margin)
    return ok


def is_zero(goal):
    """A base_driver/goal asking for no motion (stop)."""
    return goal.pose.position.x == 0.0 and abs(goal.pose.orientation.z) < 1e-9


def assert_still(s, what):
    """The neck joints and the base did not move over the samples."""
    neck = s.q[:, NECK]
    assert np.ptp(neck, axis=0).max() == 0.0, f'{what}: the neck moved'
    assert np.ptp(s.yaw) < math.radians(0.05), f'{what}: the base turned'
    assert np.ptp(s.xy, axis=0).max() < 1e-3, f'{what}: the base drove'


# -- scenarios ---------------------------------------------------------------------------------

def test_static_eyes_only_within_a_step(rig):
    t0 = rig.reset('static')
    t1 = rig.wait_sim(3.0)
    s = rig.samples(t0, t1)
    rig.plot('static', s)
    assert_still(s, 'static')
    assert np.ptp(s.q[:, EYE_PANS], axis=0).max() > math.radians(3.0), 'the eyes never moved'
    eu, ev = s.window(t1 - 1.0).errors('symmetric')
    # One step moves the image by ~0.44 px: settled means within about two steps.
    assert eu.max() <= 1.0 and ev.max() <= 1.0, (eu.max(), ev.max())
    status = rig.status_values(t1 - 1.0)
    assert status and all(v['mode'] == 'track' and v['level'] == 'eyes' for v in status)


def test_verge_policy_centres_both_images(rig):
    assert rig.set_param('gaze_controller', 'eye_policy', 'verge').successful
    try:
        t1 = rig.wait_sim(2.0)
        s = rig.samples(t1 - 0.7, t1)
        eu, ev = s.errors('verge')
        assert eu.max() <= 1.0 and ev.max() <= 1.0, (eu.max(), ev.max())
    finally:
        assert rig.set_param('gaze_controller', 'eye_policy', 'symmetric').successful
    rig.wait_sim(1.0)


def test_steps_inside_the_eye_range_settle_fast_with_the_eyes_only(rig):
    t_start = rig.now()
    rig.put_target(math.radians(10.0))
    rig.wait_sim(1.5)
    jumps = []
    for azimuth, elevation in ((-10.0, 0.0), (0.0, 8.0), (12.0, -4.0)):
        jumps.append(rig.put_target(math.radians(azimuth), elevation=math.radians(elevation)))
        rig.wait_sim(1.5)
    s = rig.samples(t_start, rig.now())
    rig.plot('steps', s)
    assert_still(s, 'steps')
    for i, t_jump in enumerate(jumps):
        end = jumps[i + 1] - 1e-3 if i + 1 < len(jumps) else s.t[-1]
        w = s.window(t_jump, end)
        assert settle_time(w, t_jump, 2.0) <= 0.4, f'jump {i}: settles in ' \
            f'{settle_time(w, t_jump, 2.0):.3f} s'


def test_jump_beyond_the_eye_range_turns_the_head(rig):
    t_jump = rig.put_target(math.radians(40.0))
    t1 = rig.wait_sim(3.0)
    s = rig.samples(t_jump - 0.2, t1)
    rig.plot('beyond', s)
    neck_pan = s.q[:, NECK[0]]
    assert neck_pan[-1] - neck_pan[0] > math.radians(5.0), 'the head did not turn left'
    end = s.window(t1 - 0.5)
    assert np.abs(end.q[:, EYE_PANS]).max() <= EYE_PAN_LIMIT + math.radians(0.1)
    eu, ev = end.errors('symmetric')
    assert eu.max() <= 2.0 and ev.max() <= 2.0, (eu.max(), ev.max())
    assert np.ptp(s.yaw) < math.radians(0.05), 'the base turned though the head sufficed'


def test_target_loss_holds_head_and_base_the_eyes_search_and_tracking_resumes(rig):
    rig.put_target(math.radians(10.0))
    rig.wait_sim(1.0)
    t_gone = rig.put_target(math.pi, distance=3.0)  # behind the robot: neither camera sees it
    timeout = GAZE['target_timeout']
    t_lost = rig.wait_sim(timeout + 0.5)
    hold = rig.samples(t_lost - 0.3, rig.wait_sim(1.0))
    # The neck holds and the base stays (no runaway); the eyes alone sweep, conjugately.
    assert np.ptp(hold.q[:, NECK], axis=0).max() == 0.0, 'the neck moved while lost'
    assert_still(hold, 'lost')
    pans = hold.q[:, EYE_PANS]
    assert np.ptp(pans[:, 0]) > math.radians(10.0), 'the eyes did not search'
    step = DESC.joints['left_eye_pan'].step
    assert np.abs(pans[:, 0] - pans[:, 1]).max() <= 2.0 * step + 1e-9, 'eyes not conjugate'
    # No goal asks the base to move after the target went (one zero goal at most).
    after = [g for g in rig.goals.snapshot() if stamp(g) >= t_gone]
    assert all(is_zero(g) for g in after) and len(after) <= 1, len(after)
    status = rig.status_values(t_lost)
    assert status and status[-1]['target_lost'] == '1' and status[-1]['searching'] == '1'
    t_back = rig.put_target(math.radians(-5.0))
    t_found = rig.wait_status(lambda v: any(x['target_lost'] == '0' for x in v), t_back, 10.0,
                              'the target seen again')
    print(f'loss: target found again {t_found - t_back:.2f} s after it reappeared')
    t1 = rig.wait_sim(1.5)
    eu, ev = rig.samples(t1 - 0.3, t1).errors('symmetric')
    assert eu.max() <= 2.0 and ev.max() <= 2.0, (eu.max(), ev.max())


@pytest.mark.slow
def test_orbit(rig):
    t0 = rig.reset('orbit')
    # Lead-in (2 s) plus the 200 deg sweep at 10 deg/s, and time to come to rest.
    t1 = rig.wait_sim(23.0)
    s = rig.samples(t0 + 0.2, t1)
    rig.plot('orbit', s)
    for uv in (s.uv_left, s.uv_right):
        assert np.all((uv[:, 0] >= 0) & (uv[:, 0] <= WIDTH - 1)), 'target left an image (u)'
        assert np.all((uv[:, 1] >= 0) & (uv[:, 1] <= HEIGHT - 1)), 'target left an image (v)'
    eu, ev = s.errors('symmetric')
    assert np.percentile(eu, 95) <= 6.0, np.percentile(eu, 95)
    assert np.percentile(ev, 95) <= 4.0, np.percentile(ev, 95)
    # The base turns only while the head sits at its pan limit (+-1 deg).
    dt = np.gradient(s.t)
    rate = np.gradient(s.yaw) / dt
    turning = np.abs(rate) > math.radians(1.0)
    at_limit = np.abs(np.abs(s.q[:, NECK[0]]) - HEAD_PAN_MAX) <= math.radians(1.0)
    assert np.all(at_limit[turning]), 'the base turned while the head was not at its limit'
    turn = s.yaw[-1] - s.yaw[0]
    assert math.radians(125.0) <= turn <= math.radians(170.0), math.degrees(turn)
    drawdown = np.maximum.accumulate(s.yaw) - s.yaw
    assert drawdown.max() <= math.radians(5.0), math.degrees(drawdown.max())


def test_step_scenario_reacquires_the_target_after_every_jump(rig):
    """Default jumps of 15-40 deg every 3 s: some leave both images; the search finds them."""
    t0 = rig.reset('step')
    t1 = rig.wait_sim(12.5)
    s = rig.samples(t0 + 0.2, t1)
    rig.plot('step', s)
    jumps = s.t[1:][np.linalg.norm(np.diff(s.target, axis=0), axis=1) > 0.05]
    assert len(jumps) >= 3, jumps
    inside = inside_both(s)
    print(f'step: target inside both images in {inside.mean():.1%} of {len(s)} samples')
    ends = list(jumps[1:]) + [s.t[-1]]
    for t_jump, t_next in zip(jumps, ends):
        w = (s.t >= t_jump) & (s.t < t_next)
        out = np.nonzero(w & ~inside)[0]
        back = 0.0 if len(out) == 0 else s.t[out[-1]] - t_jump
        print(f'  jump at {t_jump - t0:5.2f} s: inside {inside[w].mean():.0%}, '
              f'in both for good after {back:.2f} s')
        # Re-acquired: in both images, and held there, well before the next jump.
        tail = w & (s.t >= t_next - 0.3)
        assert inside[tail].all(), f'jump at {t_jump - t0:.2f} s not re-acquired'
        status = [v for m, v in zip(rig.status.snapshot(), rig.status_values(0.0))
                  if t_next - 0.3 <= stamp(m) < t_next]
        assert status and all(v['target_lost'] == '0' for v in status)


def test_approach_from_the_home_pose(rig):
    # 35 deg to the left lies outside both fields of view from the home pose: the search finds
    # it (the neck and the base hold meanwhile), then the robot tracks it and approaches.
    t0 = rig.reset('approach')
    start_xy = np.zeros(2)
    t_found = rig.found_after_search(rig.now(), 15.0)  # statuses after the reset only
    print(f'approach: target found {t_found - t0:.2f} s after the reset')
    search = rig.samples(t0 + 0.2, t_found)
    assert np.ptp(search.yaw) < math.radians(0.05) and np.ptp(search.xy, axis=0).max() < 1e-3
    rig.wait_sim(2.0)
    t_cmd = rig.now()
    response = rig.probe.call(rig.approach_client, Trigger.Request())
    assert response.success, response.message

    deadline = time.monotonic() + 60.0
    while True:
        t_end = rig.wait_sim(0.5)
        recent = rig.samples(t_end - 1.0, t_end)
        moved = np.linalg.norm(recent.xy[-1] - start_xy) > 0.5
        if moved and np.ptp(recent.xy, axis=0).max() < 2e-3 and np.ptp(recent.yaw) < 1e-3:
            break
        assert time.monotonic() < deadline, 'the robot did not arrive and stop'
    s = rig.samples(t_cmd, t_end)
    rig.plot('approach', rig.samples(t0 + 0.2, t_end))
    dist = np.linalg.norm(s.xy - s.xy[0], axis=1)
    i_drive = int(np.argmax(dist > 0.01))
    bearing = math.atan2(s.target[i_drive, 1], s.target[i_drive, 0])
    assert abs(bearing) <= math.radians(2.0), f'drove off at {math.degrees(bearing):.2f} deg'
    speed = np.linalg.norm(np.gradient(s.xy, s.t, axis=0), axis=1)
    assert speed.max() <= 1.0 * 1.02, speed.max()
    assert abs(s.target[-1, 0] - 0.60) <= 0.03, s.target[-1, 0]
    driving = speed > 0.05
    eu, ev = s.errors('symmetric')
    print(f'approach: drove off at {math.degrees(bearing):.2f} deg, peak {speed.max():.3f} m/s, '
          f'stopped {s.target[-1, 0]:.3f} m short, while driving error u '
          f'{eu[driving].max():.1f} px, v {ev[driving].max():.1f} px')
    assert eu[driving].max() <= 25.0 and ev[driving].max() <= 10.0, (eu[driving].max(),
                                                                     ev[driving].max())
    assert rig.status_values(t_cmd)[-1]['mode'] == 'approach'
    assert rig.probe.call(rig.stop_client, Trigger.Request()).success
    time.sleep(0.2)
