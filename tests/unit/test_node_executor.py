"""make_executor: the executor every node of the suite spins in, chosen by
ACTIVE_VISION_EXECUTOR (single by default, events on request); anything else is refused."""

from head_kinematics.ros_utils import EXECUTOR_ENV_VAR, make_executor
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation


@pytest.fixture
def ros():
    rclpy.init()
    yield
    rclpy.shutdown()


def test_single_threaded_executor_by_default(ros, monkeypatch):
    monkeypatch.delenv(EXECUTOR_ENV_VAR, raising=False)
    assert isinstance(make_executor(), SingleThreadedExecutor)


def test_events_executor_on_request(ros, monkeypatch):
    monkeypatch.setenv(EXECUTOR_ENV_VAR, 'events')
    # rclpy.experimental.EventsExecutor() returns an instance of this C++ class
    assert isinstance(make_executor(), rclpy_implementation.EventsExecutor)


def test_unknown_executor_is_refused(ros, monkeypatch):
    monkeypatch.setenv(EXECUTOR_ENV_VAR, 'multi')
    with pytest.raises(ValueError, match='ACTIVE_VISION_EXECUTOR'):
        make_executor()
