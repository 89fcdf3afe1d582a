"""Topic-level test harness: real node processes, a private ROS domain, a probe node.

* :func:`new_domain_id` gives each test its own ROS_DOMAIN_ID (localhost discovery only).
* :class:`NodeProcess` starts an executable exactly as ``ros2 run`` resolves it (ament index
  prefix, then ``lib/<pkg>/<exe>``), with the project's parameter file, extra ``-p`` values and
  remaps, and stops it with SIGINT.
* :class:`Probe` is an rclpy node in its own Context, spinning in a thread, with waits on
  matched endpoints and on predicates: never a fixed sleep.

Both take ``namespace=`` (``'/robot1'``): the node runs with ``-r __ns:=/robot1`` (its file in
``config/`` is keyed ``/**/<node>:``, so it applies there too) and the probe lives in the same
namespace, so the tests' relative names (``joint_states``,
``sim_bridge/reset``) follow. The simulator's clock is ``/clock`` in any namespace: a probe in a
namespace records it as ``'/clock'``, not ``'clock'``.
"""

import ctypes
import itertools
import os
from pathlib import Path
import signal
import subprocess
import threading
import time

from ament_index_python.packages import get_package_prefix
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.validate_namespace import validate_namespace

#: For a probe counting a sensor stream: best effort like the sensor-data profile (REP-2003), so
#: it matches any publisher, but with a history deep enough (4 s at 120 Hz) that a probe thread
#: starved by a loaded machine drops nothing. With the profile's depth of 5 a 40 ms stall lost
#: joint states and read as a stalled simulator.
SENSOR_RECORD_QOS = QoSProfile(depth=500, reliability=ReliabilityPolicy.BEST_EFFORT)

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / 'config'
LOG_DIR = Path(os.environ.get('TEST_LOG_DIR', REPO / 'ros_ws' / 'log' / 'tests'))

#: Highest ROS_DOMAIN_ID Fast DDS can map to UDP ports on Linux; above it the participant
#: fails ("Calculated port number is too high") and the node dies at start-up.
MAX_DOMAIN_ID = 232

_domain_counter = itertools.count()


def new_domain_id():
    """A ROS_DOMAIN_ID no other test of this run uses.

    IDs run from $TEST_DOMAIN_BASE (20) over $TEST_DOMAIN_SPAN (100) values, so that several
    test runs on one machine can each keep to a range of their own; pytest-xdist workers split
    the range between them.
    """
    base = int(os.environ.get('TEST_DOMAIN_BASE', '20'))
    span = int(os.environ.get('TEST_DOMAIN_SPAN', '100'))
    if not (span >= 1 and 0 <= base and base + span - 1 <= MAX_DOMAIN_ID):
        raise ValueError(f'TEST_DOMAIN_BASE={base}, TEST_DOMAIN_SPAN={span}: the domain IDs '
                         f'must lie within 0-{MAX_DOMAIN_ID}')
    # pytest-xdist workers (gw0, gw1, ...) each take a share of the range of their own.
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')
    workers = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1'))
    if worker.startswith('gw') and workers > 1:
        share = span // workers
        if share < 1:
            raise ValueError(f'TEST_DOMAIN_SPAN={span} is too small for {workers} workers')
        base, span = base + int(worker[2:]) * share, share
    return base + next(_domain_counter) % span


def ros_env(domain_id, extra=None):
    """The environment for a node process: localhost-only discovery in ``domain_id``."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    if extra:
        env.update(extra)
    return env


def executable_path(package, executable):
    """``<prefix>/lib/<package>/<executable>`` as ``ros2 run`` finds it via the ament index."""
    path = Path(get_package_prefix(package)) / 'lib' / package / executable
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{path} is not an executable')
    return path


def absolute_namespace(namespace):
    """``namespace`` made absolute (``robot1`` -> ``/robot1``), ``''`` for the root; raises
    rclpy's ``InvalidNamespaceException`` for an invalid one."""
    if not namespace or namespace == '/':
        return ''
    ns = namespace if namespace.startswith('/') else '/' + namespace
    validate_namespace(ns)
    return ns


_PR_SET_PDEATHSIG = 1


def _default_sigint():
    # A test run started in the background inherits SIGINT ignored; the node must see it.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    # A test process that is killed (a timeout, a Ctrl-C twice) takes its nodes with it:
    # left running, they would publish into the next run's domain and load the machine.
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):    # not Linux
        pass


def _format_value(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_format_value(v) for v in value) + ']'
    return str(value)


class NodeProcess:
    """One node as a separate process; its output goes to a log file under ``LOG_DIR``."""

    def __init__(self, package, executable, domain_id, params=None, params_file='default',
                 remaps=None, name=None, env=None, namespace='', prefix=None):
        """``env`` adds to (and overrides) :func:`ros_env`; ``prefix`` is put before the
        command, e.g. ``['ip', 'netns', 'exec', 'robot_b']`` to start the node in that network
        namespace (it must exec the command, so that signals reach the node)."""
        self.package = package
        self.namespace = absolute_namespace(namespace)
        self.executable = executable
        self.name = name or executable
        if params_file == 'default':
            params_file = CONFIG / f'{self.name}.yaml'
            if not params_file.exists():
                params_file = None
        cmd = [str(executable_path(package, executable)), '--ros-args']
        LOG_DIR.mkdir(parents=True, exist_ok=True)
        self.log_path = LOG_DIR / f'{self.name}_{domain_id}_{os.getpid()}.log'
        if params_file:
            cmd += ['--params-file', str(params_file)]
        for key, value in (params or {}).items():
            cmd += ['-p', f'{key}:={_format_value(value)}']
        for src, dst in (remaps or {}).items():
            cmd += ['-r', f'{src}:={dst}']
        if self.namespace:
            cmd += ['-r', f'__ns:={self.namespace}']
        self.cmd = list(prefix or []) + cmd
        self._log = open(self.log_path, 'w')
        self.proc = subprocess.Popen(self.cmd, env=ros_env(domain_id, env), stdout=self._log,
                                     stderr=subprocess.STDOUT, start_new_session=True,
                                     preexec_fn=_default_sigint)

    def alive(self):
        """True while the process runs."""
        return self.proc.poll() is None

    def stop(self, timeout=10.0):
        """SIGINT, wait; SIGKILL if it hangs. Returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode

    def kill(self):
        """SIGKILL at once (a crash), then reap."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        return self.proc.returncode

    def output(self):
        """Everything the process printed so far (also after :meth:`stop`)."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors='replace')


class Probe:
    """A test-side rclpy node in a private Context, spinning in a background thread; in
    ``namespace`` (default: the root), where its relative topic and service names resolve."""

    def __init__(self, domain_id, name='test_probe', namespace=''):
        self.namespace = absolute_namespace(namespace)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, namespace=self.namespace or None, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while self.context.ok():
            try:
                with self._lock:
                    self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # context shut down while spinning
                if not self.context.ok():
                    return
                raise

    def close(self):
        """Destroy the node and shut the private context down."""
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=2.0)

    def destroy_subscription(self, subscription):
        """Destroy one of the probe's subscriptions between two turns of its spin thread: done
        while the executor waits on it, the thread dies of the stale handle, and every later
        service call and recording of the probe silently times out."""
        with self._lock:
            self.node.destroy_subscription(subscription)

    # -- endpoints ---------------------------------------------------------------------------

    def publisher(self, msg_type, topic, qos=None):
        """A reliable depth-10 publisher (or ``qos``)."""
        return self.node.create_publisher(msg_type, topic, qos or QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE))

    def recorder(self, msg_type, topic, qos=None, keep=100000):
        """Subscribe and keep every message with its receive time: returns a :class:`Recorder`."""
        rec = Recorder(keep)
        rec.subscription = self.node.create_subscription(
            msg_type, topic, rec.add, qos or QoSProfile(
                depth=50, reliability=ReliabilityPolicy.RELIABLE))
        return rec

    def client(self, srv_type, name):
        """A service client."""
        return self.node.create_client(srv_type, name)

    def call(self, client, request, timeout=10.0):
        """Wait for the service, call it, return the response (``TimeoutError`` otherwise)."""
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f'service {client.srv_name} not available')
        future = client.call_async(request)
        wait_for(future.done, timeout, f'response of {client.srv_name}')
        return future.result()

    def wait_for_subscribers(self, publisher, count=1, timeout=20.0):
        """Block until ``publisher`` is matched by ``count`` subscriptions."""
        wait_for(lambda: publisher.get_subscription_count() >= count, timeout,
                 f'{count} subscriber(s) on {publisher.topic_name}')

    def wait_for_publishers(self, recorder, count=1, timeout=20.0):
        """Block until the recorder's subscription is matched by ``count`` publishers."""
        wait_for(lambda: recorder.subscription.get_publisher_count() >= count, timeout,
                 f'{count} publisher(s) on {recorder.subscription.topic_name}')


class Recorder:
    """Messages of one subscription, with their receive times (monotonic s)."""

    def __init__(self, keep):
        self.keep = keep
        self.messages = []
        self.times = []
        self.subscription = None
        self._lock = threading.Lock()

    def add(self, msg):
        with self._lock:
            self.messages.append(msg)
            self.times.append(time.monotonic())
            if len(self.messages) > self.keep:
                del self.messages[0]
                del self.times[0]

    def __len__(self):
        return len(self.messages)

    def last(self):
        """The newest message, or None."""
        with self._lock:
            return self.messages[-1] if self.messages else None

    def snapshot(self):
        """A copy of the message list."""
        with self._lock:
            return list(self.messages)

    def clear(self):
        with self._lock:
            self.messages.clear()
            self.times.clear()

    def wait(self, count=1, timeout=20.0):
        """Block until at least ``count`` messages arrived; returns the newest."""
        wait_for(lambda: len(self.messages) >= count, timeout,
                 f'{count} message(s) on {self.subscription.topic_name}')
        return self.last()

    def wait_stamp(self, t, timeout=10.0):
        """Block until a message stamped ``t`` (s) or later arrived (header stamps).

        Streams published together reach a busy probe at different times: a window joined
        across them is complete only once each has caught up with its end."""
        def caught_up():
            msg = self.last()
            return msg is not None and (msg.header.stamp.sec
                                        + 1e-9 * msg.header.stamp.nanosec) >= t - 1e-6
        wait_for(caught_up, timeout, f'{self.subscription.topic_name} stamped {t:.3f} s')


def wait_for(predicate, timeout, what='condition', period=0.02):
    """Poll ``predicate`` until true; ``TimeoutError`` naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(period)
    if predicate():
        return
    raise TimeoutError(f'timed out after {timeout:.1f} s waiting for {what}')


def wait_for_time(now, t_end, what='simulated time', stall=20.0):
    """Block until ``now()`` (a clock, s) reaches ``t_end``, however slowly it runs: a loaded
    machine runs the simulator below real time. ``TimeoutError`` only when the clock does not
    move for ``stall`` s (wall): then it has stopped."""
    last, moved = now(), time.monotonic()
    while True:
        t = now()
        if t >= t_end:
            return
        if t > last:
            last, moved = t, time.monotonic()
        elif time.monotonic() - moved > stall:
            raise TimeoutError(f'waiting for {what}: the clock stood still at {t:.3f} s for '
                               f'{stall:.0f} s, {t_end - t:.3f} s short')
        time.sleep(0.02)


def node_parameters(node):
    """The ``ros__parameters`` of ``config/<node>.yaml`` (keyed ``/**/<node>``)."""
    import yaml
    with open(CONFIG / f'{node}.yaml', encoding='utf-8') as f:
        return yaml.safe_load(f)[f'/**/{node}']['ros__parameters']


def parameter_value(value):
    """An rcl_interfaces ParameterValue of a Python bool, int, float, str or list of them."""
    from rcl_interfaces.msg import ParameterValue
    from rclpy.parameter import Parameter
    return Parameter('value', value=value).get_parameter_value() if value is not None else \
        ParameterValue()


def set_parameters(probe, node, **values):
    """Set parameters of ``node`` (its name, relative to the probe's namespace) through its
    set_parameters service; the SetParameters results, in the order given."""
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import SetParameters
    client = probe.client(SetParameters, f'{node}/set_parameters')
    request = SetParameters.Request(parameters=[
        Parameter(name=name, value=parameter_value(value)) for name, value in values.items()])
    return list(probe.call(client, request).results)
