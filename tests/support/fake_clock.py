"""A ``/clock`` publisher a test controls: simulated time that runs at the wall's pace from a
start value, and jumps when the test says so (a simulator reset, a bag replayed from its start
or from later on). No simulator needed."""

import threading
import time

from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg

__all__ = ['FakeClock']


class FakeClock:
    """Publishes ``/clock`` from ``probe``'s node every ``period`` s (wall): ``start`` s plus
    the wall time since, plus every :meth:`jump` so far. The probe's node is switched to
    simulated time, so what it stamps and its timers follow this clock too."""

    def __init__(self, probe, start=1000.0, period=0.005):
        self._lock = threading.Lock()
        self._offset = float(start) - time.monotonic()
        self.pub = probe.node.create_publisher(ClockMsg, '/clock', QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE))
        probe.node.set_parameters([Parameter('use_sim_time', value=True)])
        probe.node.create_timer(period, self._publish,
                                clock=Clock(clock_type=ClockType.STEADY_TIME))

    def now(self):
        """The simulated time (s) being published."""
        with self._lock:
            return time.monotonic() + self._offset

    def jump(self, delta):
        """From the next ``/clock`` on, time is ``delta`` s further (negative: back)."""
        with self._lock:
            self._offset += float(delta)

    def _publish(self):
        t = self.now()
        msg = ClockMsg()
        msg.clock.sec = int(t)
        msg.clock.nanosec = int(round((t - int(t)) * 1e9)) % 1_000_000_000
        self.pub.publish(msg)
