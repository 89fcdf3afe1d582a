"""Record every topic of a running suite into a rosbag2 MCAP recording, from Python.

:class:`GraphClient` is an rclpy node in a private Context (its own executor thread): it
follows the sim clock, waits for matched endpoints, calls services. Given the suite's namespace
it lives in it, so the suite's relative names (``joint_states``, ``sim_bridge/reset``) resolve
as the suite's nodes resolve them; the clock is ``/clock`` in any namespace. :class:`TopicRecorder`
uses it to subscribe to every topic it discovers with *raw* subscriptions (the CDR bytes as
published, exactly what ``ros2 bag record`` stores) and writes them to a
:class:`tools.bag.BagWriter`. Images can be thinned to a lower rate (``image_period``, by their
header stamps); everything else is kept.
"""

import functools
import struct
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from launcher.names import normalize_namespace, resolve_name  # ros_ws is on sys.path

from .msgdefs import message_class

__all__ = ['GraphClient', 'TopicRecorder', 'header_stamp_ns']

IMAGE_TYPE = 'sensor_msgs/msg/Image'


def header_stamp_ns(data):
    """The header stamp (ns) of a CDR-serialized stamped message (its first field)."""
    sec, nanosec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
    return sec * 1_000_000_000 + nanosec


class GraphClient:
    """A node in its own Context and domain, spinning in a background thread.

    Parameters
    ----------
    domain_id : int, optional
        ROS_DOMAIN_ID (default: the environment's).
    name : str
        The node's name.
    namespace : str
        The suite's namespace (``'/robot1'``; ``''`` for the root): the node lives in it, so
        relative names given to :meth:`publishers`, :meth:`call`, :meth:`set_parameters` ...
        are the suite's. ``ValueError`` if it is not a valid namespace.
    """

    def __init__(self, domain_id=None, name='suite_tools', namespace=''):
        self.namespace = normalize_namespace(namespace)
        self.context = rclpy.Context()
        kwargs = {} if domain_id is None else {'domain_id': int(domain_id)}
        rclpy.init(context=self.context, **kwargs)
        self.node = Node(name, namespace=self.namespace or None, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_time = None            # latest clock (s), None until one arrived
        self.clock_count = 0
        self._clock_wall = None
        self._clients = {}
        self.error = None               # what stopped the executor thread, if anything did
        self.node.create_subscription(Clock, '/clock', self._on_clock, QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self._thread = threading.Thread(target=self._spin, daemon=True, name='graph_client')
        self._thread.start()

    def _spin(self):
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception as exc:
                if not self.context.ok():  # the context went down under the executor
                    return
                self.error = exc
                raise

    def check(self):
        """Raise ``RuntimeError`` if the executor thread has died (nothing is heard any more)."""
        if self.error is not None:
            raise RuntimeError(f'{self.node.get_name()}: the executor stopped on '
                               f'{type(self.error).__name__}: {self.error}') from self.error

    def _on_clock(self, msg):
        self.sim_time = msg.clock.sec + 1e-9 * msg.clock.nanosec
        self.clock_count += 1
        self._clock_wall = time.monotonic()

    def resolve(self, name):
        """The absolute name of ``name`` in the suite's namespace (``/clock`` stays)."""
        return resolve_name(name, self.namespace)

    def clock_age(self):
        """Wall seconds since the last clock message (inf if none)."""
        return float('inf') if self._clock_wall is None else time.monotonic() - self._clock_wall

    def close(self):
        """Destroy the node and shut the private context down."""
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=2.0)

    # -- the graph -------------------------------------------------------------------------------

    def publishers(self, topic):
        """Publishers on ``topic`` (relative names: in the suite's namespace)."""
        return self.node.count_publishers(topic)

    def subscribers(self, topic):
        """Subscriptions on ``topic`` (this node's own included)."""
        return self.node.count_subscribers(topic)

    def service_ready(self, name, srv_type):
        """True if the service ``name`` has a server."""
        client = self._clients.get(name)
        if client is None:
            client = self._clients[name] = self.node.create_client(srv_type, name)
        return client.service_is_ready()

    def call(self, name, srv_type, request=None, timeout=10.0):
        """Call a service and return its response (``TimeoutError`` otherwise)."""
        self.service_ready(name, srv_type)
        client = self._clients[name]
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f'service {name} not available after {timeout:.0f} s')
        future = client.call_async(request if request is not None else srv_type.Request())
        deadline = time.monotonic() + timeout
        while not future.done():
            self.check()
            if time.monotonic() > deadline:
                raise TimeoutError(f'no response from {name} after {timeout:.0f} s')
            time.sleep(0.01)
        return future.result()

    def set_parameters(self, node_name, params, timeout=10.0):
        """Set parameters of a node of the suite (``{name: value}``); returns the results."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        request = SetParameters.Request(parameters=[
            Parameter(k, value=v).to_parameter_msg() for k, v in params.items()])
        return self.call(f'{node_name}/set_parameters', SetParameters, request,
                         timeout).results


class TopicRecorder:
    """Record every topic the graph shows into ``bag`` (a :class:`tools.bag.BagWriter`).

    Call :meth:`discover` now and then (new topics appear as nodes start); :meth:`stop` ends
    the subscriptions (the bag stays open for the caller to close).
    """

    def __init__(self, client, bag, image_period=0.0, exclude=()):
        self.client = client
        self.bag = bag
        self.image_period = float(image_period)
        self.exclude = set(exclude)
        self._subs = {}
        self._last_image = {}
        self.counts = {}
        self.dropped_images = 0
        self._recording = True

    def discover(self):
        """Subscribe to topics not recorded yet; returns the names added."""
        if not self._recording:
            return []
        added = []
        node = self.client.node
        for name, types in node.get_topic_names_and_types():
            if name in self._subs or name in self.exclude or not types:
                continue
            type_name = types[0]
            try:
                cls = message_class(type_name)
            except (ImportError, ValueError):
                continue  # a type this environment cannot import cannot be recorded
            infos = [i for i in node.get_publishers_info_by_topic(name)
                     if i.node_name != node.get_name()]
            if not infos:
                continue
            reliable = any(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                           for i in infos)
            latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                          for i in infos)
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=30 if type_name == IMAGE_TYPE else 200,
                reliability=(ReliabilityPolicy.RELIABLE if reliable
                             else ReliabilityPolicy.BEST_EFFORT),
                durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                            else DurabilityPolicy.VOLATILE))
            # The executor thread may deliver the first message before create_subscription
            # returns: the topic's count and bag entry must exist first.
            self.bag.add_topic(name, type_name, [i.qos_profile for i in infos])
            self.counts[name] = 0
            callback = functools.partial(self._on_message, name, type_name == IMAGE_TYPE)
            self._subs[name] = node.create_subscription(cls, name, callback, qos, raw=True)
            added.append(name)
        return added

    def _on_message(self, topic, is_image, data):
        if not self._recording:
            return
        now = time.time_ns()
        if is_image:
            stamp = header_stamp_ns(data)
            last = self._last_image.get(topic)
            if last is not None and 0 <= stamp - last < self.image_period * 1e9 - 1e6:
                self.dropped_images += 1
                return
            self._last_image[topic] = stamp
        self.bag.write(topic, data, now)
        self.counts[topic] += 1

    def stop(self):
        """Stop recording. The subscriptions stay until the client closes: destroying them
        under its spinning executor thread would race it."""
        self._recording = False

    @property
    def topics(self):
        """Names of the topics being recorded."""
        return sorted(self.counts)
