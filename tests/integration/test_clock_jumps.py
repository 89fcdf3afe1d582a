"""Every node on simulated time through a ``/clock`` that jumps back and forward (a simulator
reset, a bag replayed from its start or from later on): the node says so once, its watchdogs
fire on the new timeline, and it goes on working there.

The ``/clock`` comes from the test (``support.fake_clock``), so the jumps are the test's to
make; times below are simulated seconds unless they say otherwise.
"""

from geometry_msgs.msg import TwistStamped
from head_kinematics.ros_utils import sec_to_stamp, stamp_to_sec
import pytest
from support.fake_clock import FakeClock
from support.fake_wheels import Wheels
from support.rosgraph import NodeProcess, new_domain_id, Probe, wait_for

pytestmark = pytest.mark.integration


def setpoint_changes(wheels, since):
    """Receive-ordered (stamp s, left rad) of the wheel commands stamped after ``since`` whose
    first set-point differs from the previous command's."""
    out, previous = [], None
    for msg in wheels.commands.snapshot():
        first = tuple(msg.points[0].positions)
        stamp = stamp_to_sec(msg.header.stamp)
        if first != previous and stamp > since:
            out.append((stamp, first[0]))
        previous = first
    return out


class CmdVel:
    """A cmd_vel stream stamped on the fake clock, sent from the probe's thread."""

    def __init__(self, probe, clock):
        self.clock = clock
        self.pub = probe.publisher(TwistStamped, 'cmd_vel')
        self.speed = None
        probe.node.create_timer(0.05, self._send)

    def _send(self):
        if self.speed is None:
            return
        msg = TwistStamped()
        msg.header.frame_id = 'base_link'
        msg.header.stamp = sec_to_stamp(self.clock.now())
        msg.twist.linear.x = self.speed
        self.pub.publish(msg)


def test_base_driver_on_a_clock_that_jumps_back_and_forward():
    domain = new_domain_id()
    driver = NodeProcess('base_driver', 'base_driver', domain, params={'use_sim_time': True})
    probe = Probe(domain, name='clock_jump_base_probe')
    try:
        clock = FakeClock(probe, start=1000.0)
        wheels = Wheels(probe, start=(0.0, 0.0))
        cmd = CmdVel(probe, clock)
        probe.wait_for_subscribers(cmd.pub, timeout=30.0)
        wheels.commands.wait(5, timeout=30.0)
        timeout = 0.5       # base_driver's cmd_vel_timeout (config/base_driver.yaml)

        # Rolling on cmd_vel, then the clock jumps back by less than the cmd_vel timeout
        # (which alone would hide it) just as the stream stops: the last cmd_vel now lies in
        # the future, and without the jump handled it would keep the base rolling.
        cmd.speed = 0.3
        wait_for(lambda: wheels.setpoints()[0] > 2.0, 20.0, 'the base rolling')
        cmd.speed = None
        t_jump = clock.now() - 0.9
        clock.jump(-0.9)
        wait_for(lambda: 'clock jumped back' in driver.output(), 10.0, 'the jump logged')
        # At rest on the new timeline within the timeout and a braking's time.
        wait_for(lambda: clock.now() > t_jump + 3.0, 20.0, '3 s after the jump')
        moving = [t for t, _ in setpoint_changes(wheels, t_jump)]
        assert moving and max(moving) < t_jump + timeout + 1.0, (
            f'the wheels were still commanded to move {max(moving) - t_jump:.2f} s after the '
            f'clock jumped back (cmd_vel_timeout {timeout} s)')

        # Handled as a jump: not read as stale readings (their age negative) nor as wheels that
        # stopped following the commands.
        log = driver.output()
        assert log.count('clock jumped back') == 1, log
        assert 'stale' not in log and 'not following' not in log, log

        # Commands stamped on the new timeline drive it again.
        rest = wheels.setpoints()[0]
        cmd.speed = 0.3
        wait_for(lambda: wheels.setpoints()[0] > rest + 1.0, 20.0, 'rolling again')

        # Forward by 5 s while the stream goes on: the watchdogs see the old readings and
        # cmd_vel as old, then fresh ones on the new timeline: the base goes on.
        clock.jump(5.0)
        wait_for(lambda: 'clock jumped forward' in driver.output(), 10.0,
                 'the forward jump logged')
        here = wheels.setpoints()[0]
        wait_for(lambda: wheels.setpoints()[0] > here + 1.0, 20.0, 'rolling after the jump')
        # Silence: at rest within the timeout on the new timeline.
        cmd.speed = None
        t_stop = clock.now()
        wait_for(lambda: clock.now() > t_stop + 3.0, 20.0, '3 s of silence')
        moving = [t for t, _ in setpoint_changes(wheels, t_stop)]
        assert not moving or max(moving) < t_stop + timeout + 1.0
        assert driver.output().count('clock jumped') == 2, driver.output()
        assert driver.alive()
    finally:
        probe.close()
        driver.stop()
