"""The demo's graph tools: :class:`tools.recorder.TopicRecorder` counts a message that arrives
while its subscription is being created, and :class:`tools.recorder.GraphClient` says why it
went deaf instead of timing out."""

from pathlib import Path
import sys
import time
from types import SimpleNamespace

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from std_srvs.srv import Trigger
from support.rosgraph import new_domain_id, wait_for

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / 'ros_ws'))

from tools.recorder import GraphClient, TopicRecorder  # noqa: E402


class EagerNode:
    """A node whose executor delivers a message on a new subscription before
    ``create_subscription`` returns, as a spinning executor thread may."""

    def __init__(self, topics):
        self.topics = topics
        self.created = []

    def get_name(self):
        return 'recorder_test'

    def get_topic_names_and_types(self):
        return [(name, ['std_msgs/msg/String']) for name in self.topics]

    def get_publishers_info_by_topic(self, name):
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        return [SimpleNamespace(node_name='talker', qos_profile=qos)]

    def create_subscription(self, cls, name, callback, qos, raw=False):
        assert raw
        callback(b'\x00\x01\x00\x00' + b'\x00' * 8)
        self.created.append(name)
        return object()


class ListBag:
    def __init__(self):
        self.topics, self.messages = {}, []

    def add_topic(self, name, type_name, qos_profiles=None):
        self.topics[name] = type_name

    def write(self, topic, data, log_time_ns, publish_time_ns=None):
        assert topic in self.topics, f'{topic} written before it was added'
        self.messages.append(topic)


def test_a_message_during_subscription_is_recorded_and_counted():
    node = EagerNode(['/a', '/b'])
    bag = ListBag()
    recorder = TopicRecorder(SimpleNamespace(node=node), bag)
    assert recorder.discover() == ['/a', '/b']
    assert recorder.counts == {'/a': 1, '/b': 1}
    assert bag.messages == ['/a', '/b']
    assert recorder.discover() == []


@pytest.fixture
def client():
    graph = GraphClient(new_domain_id(), name='graph_client_test')
    yield graph
    graph.close()


@pytest.mark.filterwarnings('ignore::pytest.PytestUnhandledThreadExceptionWarning')
def test_a_failing_callback_is_reported_by_check_and_call(client):
    def explode(msg):
        raise KeyError('boom')
    client.node.create_subscription(String, 'explode', explode, 10)
    pub = client.node.create_publisher(String, 'explode', 10)
    client.check()  # nothing wrong yet
    wait_for(lambda: pub.get_subscription_count() >= 1, 10.0, 'own subscription matched')
    pub.publish(String(data='x'))
    wait_for(lambda: client.error is not None, 10.0, 'the executor thread to fail')
    with pytest.raises(RuntimeError, match="KeyError: 'boom'"):
        client.check()
    server = client.node.create_service(Trigger, 'nobody_serves', lambda req, res: res)
    started = time.monotonic()
    with pytest.raises(RuntimeError, match='executor stopped'):
        client.call('/nobody_serves', Trigger, timeout=5.0)
    assert time.monotonic() - started < 2.0
    client.node.destroy_service(server)


def test_a_client_in_a_namespace_sees_the_suite_there_and_the_clock_at_the_root():
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    graph = GraphClient(new_domain_id(), name='graph_ns_test', namespace='robot1')
    try:
        assert graph.namespace == '/robot1'
        assert graph.node.get_namespace() == '/robot1'
        assert graph.resolve('joint_states') == '/robot1/joint_states'
        assert graph.resolve('/clock') == '/clock'
        # a suite node in /robot1: its relative names are the client's relative names
        suite = Node('talker', namespace='/robot1', context=graph.context)
        pub = suite.create_publisher(String, 'joint_states', 10)
        suite.create_service(Trigger, 'sim_bridge/reset',
                             lambda req, res: setattr(res, 'success', True) or res)
        clock = suite.create_publisher(Clock, '/clock', 10)
        graph.executor.add_node(suite)
        wait_for(lambda: graph.publishers('joint_states') >= 1, 10.0, 'the namespaced topic')
        assert graph.publishers('/joint_states') == 0
        assert graph.call('sim_bridge/reset', Trigger, timeout=10.0).success
        wait_for(lambda: clock.get_subscription_count() >= 1, 10.0, 'the client on /clock')
        clock.publish(Clock())
        wait_for(lambda: graph.sim_time is not None, 10.0, 'the clock')
        assert pub.topic_name == '/robot1/joint_states'
    finally:
        graph.close()
    with pytest.raises(ValueError, match='invalid namespace'):
        GraphClient(new_domain_id(), namespace='/robot 1')
