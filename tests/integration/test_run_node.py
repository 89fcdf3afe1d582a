"""run_node, the entry point body of every executable: what Ctrl-C and a failure during
shutdown mean.

A callback that fails once the context is shut down (by another thread, while the executor
takes a message or a callback publishes) is the shutdown, exit 0 without a traceback; the same
failure while the context is up is an error, raised with its traceback. Ctrl-C lets the
callback running then finish before the node stops; a second Ctrl-C stops it at once.
"""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from support.rosgraph import new_domain_id, wait_for

pytestmark = pytest.mark.integration

SCRIPT = textwrap.dedent("""
    import sys
    import threading
    import time
    import rclpy
    from rclpy.node import Node
    from head_kinematics.ros_utils import run_node

    MODE = sys.argv[1]   # shutdown, running: the callback fails; once, forever: it is busy;
                         # thread: a worker thread dies

    class Probe(Node):
        def __init__(self):
            super().__init__('run_node_probe')
            if MODE == 'thread':
                threading.Thread(target=self._worker, daemon=True).start()
                return
            self.create_timer(0.05, self._work)

        def _worker(self):
            time.sleep(0.3)
            try:
                raise RuntimeError('physics server gone')
            except RuntimeError as exc:
                self.fatal_error = exc

        def _work(self):
            if MODE in ('shutdown', 'running'):
                if MODE == 'shutdown':
                    rclpy.shutdown()
                raise RuntimeError('Unable to convert call argument')
            print('callback started', flush=True)
            end = time.monotonic() + 1.0
            while MODE == 'forever' or time.monotonic() < end:
                sum(range(1000))            # Python work: a signal is handled in here
            print('callback finished', flush=True)

    run_node(Probe)
""")


def _env():
    return dict(os.environ, ROS_DOMAIN_ID=str(new_domain_id()),
                ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')


def run(mode):
    return subprocess.run([sys.executable, '-c', SCRIPT, mode], env=_env(), capture_output=True,
                          text=True, timeout=60)


def test_a_failure_after_the_shutdown_is_a_clean_exit():
    done = run('shutdown')
    assert done.returncode == 0, done.stderr
    assert 'Traceback' not in done.stderr, done.stderr


def test_a_dead_worker_thread_ends_the_process_with_its_reason():
    done = run('thread')
    assert done.returncode == 1, done.stderr
    assert "stopping: RuntimeError('physics server gone')" in done.stderr, done.stderr


def test_a_failure_while_running_is_raised():
    done = run('running')
    assert done.returncode != 0
    assert 'RuntimeError: Unable to convert call argument' in done.stderr, done.stderr


def ctrl_c(mode, tmp_path, times):
    """Start the probe in ``mode``; once its callback runs, Ctrl-C ``times`` times (0.3 s
    apart, the process still running before each further one). Returns (exit code, output)."""
    log = tmp_path / 'busy.log'
    with open(log, 'w') as out:
        proc = subprocess.Popen([sys.executable, '-c', SCRIPT, mode], env=_env(), stdout=out,
                                stderr=subprocess.STDOUT)
    try:
        wait_for(lambda: 'callback started' in log.read_text() or proc.poll() is not None,
                 30.0, 'the callback to start')
        for i in range(times):
            if i:
                time.sleep(0.3)             # the first one only asks the loop to stop
                assert proc.poll() is None, log.read_text()
            proc.send_signal(signal.SIGINT)
        code = proc.wait(10.0)
    finally:
        proc.kill()
    return code, log.read_text()


def test_ctrl_c_lets_the_running_callback_finish(tmp_path):
    code, out = ctrl_c('once', tmp_path, times=1)
    assert code == 0, out
    assert out.count('callback finished') == out.count('callback started') >= 1, out
    for word in ('Traceback', 'Exception', 'FATAL', 'KeyboardInterrupt'):
        assert word not in out, out


def test_a_second_ctrl_c_stops_a_callback_that_does_not_end(tmp_path):
    code, out = ctrl_c('forever', tmp_path, times=2)
    assert code == 0, out
    assert 'callback finished' not in out, out
