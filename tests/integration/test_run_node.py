"""run_node, the entry point body of every executable: what a failure during shutdown means.

A callback that fails once the context is shut down (Ctrl-C arrives while the executor takes a
message or a callback publishes) is the shutdown, exit 0 without a traceback; the same failure
while the context is up is an error, raised with its traceback.
"""

import os
import subprocess
import sys
import textwrap

import pytest
from support.rosgraph import new_domain_id

pytestmark = pytest.mark.integration

SCRIPT = textwrap.dedent("""
    import sys
    import rclpy
    from rclpy.node import Node
    from head_kinematics.ros_utils import run_node

    SHUT_DOWN_FIRST = sys.argv[1] == 'shutdown'

    class Failing(Node):
        def __init__(self):
            super().__init__('run_node_probe')
            self.create_timer(0.05, self._fail)

        def _fail(self):
            if SHUT_DOWN_FIRST:
                rclpy.shutdown()
            raise RuntimeError('Unable to convert call argument')

    run_node(Failing)
""")


def run(mode):
    env = dict(os.environ, ROS_DOMAIN_ID=str(new_domain_id()),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return subprocess.run([sys.executable, '-c', SCRIPT, mode], env=env, capture_output=True,
                          text=True, timeout=60)


def test_a_failure_after_the_shutdown_is_a_clean_exit():
    done = run('shutdown')
    assert done.returncode == 0, done.stderr
    assert 'Traceback' not in done.stderr, done.stderr


def test_a_failure_while_running_is_raised():
    done = run('running')
    assert done.returncode != 0
    assert 'RuntimeError: Unable to convert call argument' in done.stderr, done.stderr
