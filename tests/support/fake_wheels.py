"""Ideal wheels for tests of base_driver without the simulator: joint_states at 100 Hz whose
wheels follow the commanded trajectories exactly, as a joint_trajectory_controller samples
them. The test can stop them, or push them along a script, which the simulator never does."""

import threading

from head_kinematics.description import ALL_JOINTS, load_description
from head_kinematics.ros_utils import stamp_to_sec
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from .rosgraph import wait_for
from .trajectory_reference import TrajectoryReference

__all__ = ['Wheels', 'wait_idle']

#: rad/s: the fastest the wheels turn (config/robot.yaml).
WHEEL_MAX_VELOCITY = load_description().base.wheel_max_velocity


class Wheels:
    """joint_states at 100 Hz whose wheels follow the commanded trajectories exactly (each
    from the wheels' state at its arrival, as a joint_trajectory_controller samples it), or,
    while ``script`` is set, are at ``script(stamp)`` (pushed by something else). ``sent``
    lists every reading published, as (stamp s, left rad, right rad)."""

    def __init__(self, probe, start=(1.0, -2.0)):
        self.node = probe.node
        self.positions = list(start)
        self.velocities = [0.0, 0.0]
        self.reference = TrajectoryReference(self._now(), start, self.velocities)
        self._last_follow = self._now()
        self.feeding = True
        self.script = None
        self.sent = []
        self._lock = threading.Lock()
        self.pub = probe.publisher(JointState, 'joint_states')
        self.commands = probe.recorder(JointTrajectory, 'wheel_controller/joint_trajectory')
        self.node.create_subscription(JointTrajectory, 'wheel_controller/joint_trajectory',
                                      self._on_command, 10)
        self.node.create_timer(0.01, self._publish)

    def _now(self):
        return self.node.get_clock().now().nanoseconds * 1e-9

    def _on_command(self, msg):
        now = self._now()
        with self._lock:
            self._follow(now)
            self.reference = TrajectoryReference(
                now, self.positions, self.velocities,
                [(stamp_to_sec(pt.time_from_start), pt.positions, pt.velocities)
                 for pt in msg.points], stamp=stamp_to_sec(msg.header.stamp))

    def _follow(self, now):
        # Exactly as sampled, but never faster than the wheels turn: when this process was held
        # up, its newest trajectory can be far from the one it was playing (the plan ran on),
        # and real wheels get there at their speed instead of jumping.
        positions, velocities = self.reference.sample(now)
        dt = max(now - self._last_follow, 0.0)
        self._last_follow = now
        reach = WHEEL_MAX_VELOCITY * dt
        self.positions = [p0 + min(max(p - p0, -reach), reach)
                          for p0, p in zip(self.positions, positions)]
        self.velocities = list(velocities)

    def _publish(self):
        if not self.feeding:
            return
        msg = JointState()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.name = list(ALL_JOINTS)
        with self._lock:
            if self.script is not None:
                self.positions = list(self.script(stamp_to_sec(msg.header.stamp)))
                self.velocities = [0.0, 0.0]
                self.reference = TrajectoryReference(0.0, self.positions, self.velocities)
            else:
                self._follow(stamp_to_sec(msg.header.stamp))
            msg.position = [0.0] * 6 + [float(v) for v in self.positions]
            msg.velocity = [0.0] * 6 + [float(v) for v in self.velocities]
        self.pub.publish(msg)
        self.sent.append((stamp_to_sec(msg.header.stamp), *msg.position[6:]))

    def setpoints(self):
        return tuple(self.commands.last().points[0].positions)


def wait_idle(wheels, quiet=0.3, timeout=20.0):
    """Wait until the set-points have not changed for ``quiet`` s (wall); return them."""
    def idle():
        msgs = wheels.commands.snapshot()[-100:]
        recent = [m for m, t in zip(msgs, wheels.commands.times[-100:])
                  if t >= wheels.commands.times[-1] - quiet]
        return len(recent) >= 5 and all(
            m.points[0].positions == recent[-1].points[0].positions for m in recent)
    wait_for(idle, timeout, 'the wheel set-points to settle')
    return wheels.setpoints()
