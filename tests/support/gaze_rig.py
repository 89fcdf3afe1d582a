"""The gaze rig of the topic-level tests: the real sim_bridge, stereo_perception, base_driver and
gaze_controller processes, a probe, and the ground truth of what the cameras see.

Every pixel error is measured on the ground truth of the rendered images (``support.groundtruth``:
sim/target_pose, sim/robot_pose and joint_states), never on the controller's own estimate.
Waits are in simulated time. Errors: for the ``symmetric`` eye policy |du_l + du_r| / 2 and
|dv_l + dv_r| / 2 (px), for ``verge`` |du| and |dv| in both images. A stepper step
(0.072 deg) moves the image by 0.44 px.

The rig runs in a namespace, with simulator parameters (e.g. split joint states) and the robot's
joint names (``joint_names``) when asked; ``launch`` gives a node further :class:`NodeProcess`
arguments (``prefix``, ``env``: to start it on another host). Set ``GAZE_TEST_PLOTS=<folder>``
to write a PNG of u / v and the joints per scenario.
"""

import math
import os
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from head_kinematics.description import ALL_JOINTS, HEAD_JOINTS, load_description
from head_kinematics.ros_utils import stamp_to_sec
import numpy as np
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from .groundtruth import head_joints, model, target_in_base, yaw_of
from .rosgraph import (node_parameters, NodeProcess, new_domain_id, Probe, SENSOR_RECORD_QOS,
                       wait_for, wait_for_time)

DESC = load_description()
CAM = DESC.cameras['left']
CX, CY = CAM.cx, CAM.cy
WIDTH, HEIGHT = CAM.width, CAM.height
EYE_HEIGHT = 1.25
STEP_PX = CAM.fx * DESC.joints['left_eye_pan'].step  # image motion of one step, ~0.44 px
GAZE = node_parameters('gaze_controller')
NECK = [HEAD_JOINTS.index('neck_pan'), HEAD_JOINTS.index('neck_tilt')]
EYE_PANS = [HEAD_JOINTS.index('left_eye_pan'), HEAD_JOINTS.index('right_eye_pan')]
PLOTS = os.environ.get('GAZE_TEST_PLOTS')


def stamp(msg):
    """Header stamp (s)."""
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

    def __init__(self, namespace='', sim_params=None, params=None, joint_names=None,
                 name='gaze_rig_probe', launch=None):
        self.domain = new_domain_id()
        d = self.domain
        #: The robot's joint names (``joint_names`` of every node), in ALL_JOINTS order.
        self.joint_names = list(ALL_JOINTS if joint_names is None else joint_names)
        common = dict(params or {})
        if joint_names is not None:
            common['joint_names'] = self.joint_names
        sim = {'scenario': 'static', 'stats_period': 1.0, **common, **(sim_params or {})}
        launch = launch or {}
        self.procs = [
            NodeProcess(node, node, d, params=sim if node == 'sim_bridge' else common,
                        namespace=namespace, **launch.get(node, {}))
            for node in ('sim_bridge', 'stereo_perception', 'base_driver', 'gaze_controller')]
        p = self.probe = Probe(d, name=name, namespace=namespace)
        self.stats = p.recorder(DiagnosticArray, 'sim/stats')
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
        try:
            self.joints.wait(1, timeout=60.0)
            self.points.wait(1, timeout=60.0)
            p.wait_for_subscribers(self.set_target_pub)
        except BaseException:
            # Nothing may outlive a rig that did not start: a probe left spinning at the
            # interpreter's exit aborts it ('terminate called without an active exception').
            self.close()
            raise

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
        wait_for_time(self.now, t_end, f'{duration:.1f} s of simulated time')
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
        """Scenario ``scenario``, robot at the origin, head home; returns the reset's sim time.

        The gaze controller idles meanwhile, as the demo's does: the new scenario's target may
        show at an image's edge before the reset, and head commands still on their way when
        the head is re-homed would turn it back there.
        """
        mode = self.status_values(self.now() - 1.0)
        mode = mode[-1]['mode'] if mode else 'track'
        assert self.set_param('gaze_controller', 'mode', 'idle').successful
        assert self.set_param('sim_bridge', 'scenario', scenario).successful
        self.wait_sim(0.1)      # the last commands have arrived
        t_reset = self.now()
        assert self.probe.call(self.reset_client, Trigger.Request()).success
        self.wait_sim(0.1)
        assert self.set_param('gaze_controller', 'mode', mode).successful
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
        head = self.joint_names[:6]
        js = [m for m in self.joints.snapshot() if t0 <= stamp(m) <= t1 and
              set(head) <= set(m.name)]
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
            q = head_joints(m, head)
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

    def assert_no_rejections(self):
        """The simulated joint_trajectory_controllers rejected no command so far."""
        assert_no_rejections(self.stats, self.now())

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


def rejections(stats, after):
    """``{controller: commands rejected}`` in the first sim/stats of the ``stats`` recorder
    published once ``after`` s of simulated time had passed (the counts since the start)."""
    def newer():
        msgs = [m for m in stats.snapshot() if stamp(m) > after]
        return msgs[0] if msgs else None
    wait_for(lambda: newer() is not None, 30.0, 'sim/stats')
    values = {kv.key: kv.value for kv in newer().status[0].values}
    return {c: int(values[f'{c}.rejected']) for c in ('head_controller', 'wheel_controller')}


def assert_no_rejections(stats, after):
    """Neither simulated joint_trajectory_controller rejected a command up to ``after`` (s)."""
    counts = rejections(stats, after)
    assert counts == {'head_controller': 0, 'wheel_controller': 0}, counts
