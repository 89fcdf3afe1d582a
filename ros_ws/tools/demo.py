"""The demo: the simulated suite end to end on one scenario (``ros_ws/demo``).

1. starts the five nodes with the launcher (each its own process, output in ``launch.log``;
   the launcher's reports and the nodes' errors also on the terminal);
2. waits until every node's endpoints are matched;
3. records every topic into ``recording/`` (rosbag2, MCAP storage), resets the simulation so the
   scenario starts afresh (and in ``approach`` calls ``gaze_controller/approach``);
4. shows the scenario's progress on the sim clock until ``--duration`` simulated seconds;
5. stops the suite, then analyses the recording: prints the summary table (also
   ``summary.txt`` / ``summary.json``), writes the plots (``*.png``) and a description of the
   run (``scenario.yaml``, ``README.txt``).

If a node dies the launcher reports which and how; without ``--restart`` the suite stops, the
demo still writes what it recorded and exits with status 1.

With ``--namespace /robot1`` every node runs under that namespace; the demo's own node joins
it, so it waits for, calls and analyses the suite's topics there (the clock stays ``/clock``).
The recording keeps the names as they were on the graph (``/robot1/joint_states``).
"""

import argparse
from datetime import datetime, timezone
import json
import os
from pathlib import Path
import platform
import subprocess
import sys
import threading
import time

REPO = Path(__file__).resolve().parents[2]
if str(REPO / 'ros_ws') not in sys.path:
    sys.path.insert(0, str(REPO / 'ros_ws'))

from launcher.names import normalize_namespace, resolve_name  # noqa: E402
from launcher.suite import node_specs  # noqa: E402
from launcher.supervisor import Supervisor  # noqa: E402

__all__ = ['main', 'SCENARIO_DURATION', 'wait_until_ready', 'machine_description',
           'analysis_topics']

#: Default simulated duration of each scenario (s): orbit = 2 s lead-in + 200 deg at 10 deg/s
#: + settling; approach = turn + 1.6 m drive + stop; step = four 3 s holds.
SCENARIO_DURATION = {'orbit': 24.0, 'approach': 10.0, 'static': 6.0, 'step': 12.5}


def parse_args(argv=None):
    """The demo's command line."""
    p = argparse.ArgumentParser(
        prog='ros_ws/demo', description='Run the simulated suite on a scenario: progress, '
        'summary table, plots and a rosbag2 (MCAP) recording.')
    p.add_argument('--scenario', choices=sorted(SCENARIO_DURATION), default='orbit',
                   help='what the target does (default orbit)')
    p.add_argument('--duration', type=float, default=None, metavar='S',
                   help='simulated seconds to run (default: per scenario, orbit 24)')
    p.add_argument('--strategy', choices=['hierarchy', 'virtual_mechanism'],
                   default='hierarchy', help='gaze strategy (default hierarchy)')
    p.add_argument('--eye-policy', choices=['symmetric', 'verge'], default='symmetric',
                   help='eye policy of the hierarchy (default symmetric)')
    p.add_argument('--out', default=None, metavar='DIR',
                   help='output directory (default demo_output/<scenario>_<date>)')
    p.add_argument('--image-rate', type=float, default=0.0, metavar='HZ',
                   help='record the camera images at most at this rate (default 0: every '
                        'frame, about 20 MB/s before compression)')
    p.add_argument('--restart', action='store_true',
                   help='restart a node that dies instead of stopping the demo')
    p.add_argument('--domain-id', type=int, default=None, metavar='N',
                   help='ROS_DOMAIN_ID (default: $DEMO_DOMAIN_ID or 73, a domain of the '
                        "demo's own, so that it does not meet other ROS graphs)")
    p.add_argument('--namespace', default='', metavar='NS',
                   help='ROS namespace of the suite, for example /robot1 (default: the root '
                        'namespace); the sim clock stays /clock')
    p.add_argument('--ready-timeout', type=float, default=60.0, metavar='S',
                   help='wall seconds to wait for the nodes to connect (default 60)')
    p.add_argument('-p', '--param', action='append', default=[], metavar='NODE:NAME:=VALUE',
                   help='extra parameter for a node, as for the launcher')
    return p.parse_args(argv)


class Terminal:
    """Progress line and messages on one terminal without mixing them up."""

    def __init__(self, stream=sys.stdout):
        self.stream = stream
        self.tty = stream.isatty()
        self._lock = threading.Lock()
        self._progress_shown = False
        self._last_plain = 0.0

    def say(self, text):
        with self._lock:
            if self._progress_shown:
                self.stream.write('\r\033[K')
                self._progress_shown = False
            self.stream.write(text + '\n')
            self.stream.flush()

    def progress(self, text):
        with self._lock:
            if self.tty:
                self.stream.write('\r\033[K' + text)
                self._progress_shown = True
                self.stream.flush()
            elif time.monotonic() - self._last_plain > 2.0:
                self._last_plain = time.monotonic()
                self.stream.write(text + '\n')
                self.stream.flush()

    def end_progress(self):
        with self._lock:
            if self._progress_shown:
                self.stream.write('\n')
                self._progress_shown = False


class LaunchLog:
    """Supervisor sink: every line into ``launch.log``; reports and errors on the terminal."""

    def __init__(self, path, terminal):
        self.file = open(path, 'w')
        self.terminal = terminal
        self.lines = 0

    def __call__(self, line):
        self.file.write(line + '\n')
        self.file.flush()
        self.lines += 1
        if line.startswith('[launcher]') or '[ERROR]' in line or '[FATAL]' in line \
                or 'Traceback' in line:
            self.terminal.say(line)

    def close(self):
        self.file.close()


# Endpoints that show each node is up and connected: (what, kind, name, count). Names are the
# suite's: relative ones resolve in the graph client's namespace, the clock is absolute.
READY_CHECKS = {
    'sim_bridge': [('publishers', '/clock', 1), ('publishers', 'joint_states', 1),
                   ('subscribers', 'head_controller/joint_trajectory', 1),
                   ('subscribers', 'wheel_controller/joint_trajectory', 1)],
    'stereo_perception': [('subscribers', 'stereo/left/image_raw', 1),
                          ('subscribers', 'stereo/right/image_raw', 1),
                          ('publishers', 'target/point', 1)],
    'gaze_controller': [('subscribers', 'target/point', 1),
                        ('publishers', 'head_controller/joint_trajectory', 1),
                        ('publishers', 'base_driver/goal', 1)],
    'base_driver': [('subscribers', 'base_driver/goal', 1),
                    ('publishers', 'wheel_controller/joint_trajectory', 1)],
    'head_state_publisher': [('publishers', 'gaze/fixation_point', 1)],
}


def analysis_topics(namespace, topics):
    """``{name recorded: name the analysis reads}`` for the suite run in ``namespace``.

    ``topics`` are the root-namespace names of :data:`tools.analysis.RECORDED_FOR_ANALYSIS`
    (``/joint_states``); each is recorded under the namespace (``/robot1/joint_states``) except
    the simulator's clock, which is ``/clock`` in any namespace."""
    return {t if t == '/clock' else resolve_name(t.lstrip('/'), namespace): t for t in topics}


def wait_until_ready(client, supervisor, nodes, timeout, services=()):
    """Block until the endpoints of ``nodes`` are matched and ``services`` answer.

    Returns None when ready, else a reason (a node died, or what is still missing)."""
    deadline = time.monotonic() + timeout
    missing = []
    while time.monotonic() < deadline:
        if not supervisor.running or supervisor.failed:
            return 'a node died while starting'
        missing = []
        for node in nodes:
            for kind, topic, count in READY_CHECKS.get(node, []):
                have = getattr(client, kind)(topic)
                if have < count:
                    missing.append(f'{node}: {kind} on {topic}')
        for name, srv_type in services:
            if not client.service_ready(name, srv_type):
                missing.append(f'service {name}')
        if client.sim_time is None:
            missing.append('clock')
        if not missing:
            return None
        time.sleep(0.1)
    return 'timed out waiting for ' + '; '.join(missing)


def machine_description():
    """``{'cpu', 'cores', 'memory_gb', 'os', 'python'}`` of this machine."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    mem = None
    try:
        for line in Path('/proc/meminfo').read_text().splitlines():
            if line.startswith('MemTotal'):
                mem = round(int(line.split()[1]) / 1024 / 1024, 1)
    except OSError:
        pass
    return {'cpu': cpu, 'cores': os.cpu_count(), 'memory_gb': mem,
            'os': f'{platform.system()} {platform.release()}',
            'python': platform.python_version()}


def _git_commit():
    try:
        out = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=REPO,
                             capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or None
    except (OSError, subprocess.TimeoutExpired):
        return None


def _bar(fraction, width=30):
    n = int(round(max(0.0, min(1.0, fraction)) * width))
    return '#' * n + '-' * (width - n)


def _start_approach(client, recorder, term, timeout=30.0):
    """Wait until the target is seen (a target point more than were recorded before), then
    call ``gaze_controller/approach``.

    The approach target stands 35 deg to the left, outside both cameras' view (+-29.7 deg) at
    the home pose: the gaze controller's eye search finds it first.
    """
    from std_srvs.srv import Trigger
    deadline = time.monotonic() + timeout
    term.say('[demo] approach: waiting for the eyes to find the target')
    points = client.resolve('target/point')
    seen_before = recorder.counts.get(points, 0)
    while recorder.counts.get(points, 0) <= seen_before:
        recorder.discover()
        if client.error is not None:
            return f'the demo stopped hearing the suite: {client.error!r}'
        if time.monotonic() > deadline:
            return 'the target was never seen'
        time.sleep(0.05)
    response = client.call('gaze_controller/approach', Trigger)
    term.say(f'[demo] gaze_controller/approach: {response.message}')
    return None if response.success else f'gaze_controller/approach: {response.message}'


def _analysis_policy(args):
    """The eye policy the pixel errors are measured against: the virtual mechanism fixates
    (both eyes centred on the target, paper 001), the hierarchy follows ``--eye-policy``."""
    return 'verge' if args.strategy == 'virtual_mechanism' else args.eye_policy


def _params(args):
    """Parameters by node, and the gaze controller's mode for the run. The controller starts
    idle (the head holds while the suite comes up and the simulation is reset, so the run
    starts from the home pose with nothing seen) and gets its mode after the reset."""
    from launcher.suite import parse_assignment
    params = {'sim_bridge': {'scenario': args.scenario},
              'gaze_controller': {'strategy': args.strategy, 'eye_policy': args.eye_policy}}
    names = list(READY_CHECKS)
    for text in args.param:
        node, key, value = parse_assignment(text, names)
        params.setdefault(node or '*', {})[key] = value
    gaze = params['gaze_controller']
    mode = gaze.get('mode', params.get('*', {}).get('mode', 'track'))
    gaze['mode'] = 'idle'
    return params, mode


def main(argv=None):
    """Run the demo; returns the exit status (0, or 1 when a node crashed)."""
    args = parse_args(argv)
    term = Terminal()
    duration = args.duration if args.duration is not None else SCENARIO_DURATION[args.scenario]
    if duration <= 0:
        term.say('[demo] --duration must be positive')
        return 2
    try:
        namespace = normalize_namespace(args.namespace)
    except ValueError as exc:
        term.say(f'[demo] --namespace: {exc}')
        return 2
    stamp = datetime.now().strftime('%Y%m%d_%H%M%S')
    out = Path(args.out) if args.out else REPO / 'demo_output' / f'{args.scenario}_{stamp}'
    if out.exists() and any(out.iterdir()):
        term.say(f'[demo] {out} exists and is not empty: choose another --out')
        return 2
    out.mkdir(parents=True, exist_ok=True)
    domain = args.domain_id if args.domain_id is not None else int(
        os.environ.get('DEMO_DOMAIN_ID', '73'))

    # Imports that need the sourced workspace (rclpy, the message packages, head_kinematics).
    from std_srvs.srv import Trigger

    from tools.analysis import build_run, format_summary, RECORDED_FOR_ANALYSIS, summarize
    from tools.bag import BagWriter, read_bag
    from tools.plots import write_all
    from tools.recorder import GraphClient, TopicRecorder

    nodes = list(READY_CHECKS)
    params, gaze_mode = _params(args)
    specs = node_specs(nodes, params=params, namespace=namespace,
                       env={'ROS_DOMAIN_ID': str(domain), 'RCUTILS_COLORIZED_OUTPUT': '0'})
    log = LaunchLog(out / 'launch.log', term)
    sup = Supervisor(specs, restart=args.restart, sink=log)
    term.say(f'[demo] scenario {args.scenario} for {duration:g} s of simulated time, strategy '
             f'{args.strategy}, eye policy {args.eye_policy}, ROS_DOMAIN_ID {domain}'
             + (f', namespace {namespace}' if namespace else ''))
    term.say(f'[demo] output in {out}')

    client = GraphClient(domain, name='demo', namespace=namespace)
    bag = None
    recorder = None
    t_start = t_end = None
    interrupted = False
    problem = None
    wall_start = time.monotonic()
    try:
        sup.start_background()
        services = [('sim_bridge/reset', Trigger)]
        if args.scenario == 'approach':
            services.append(('gaze_controller/approach', Trigger))
        problem = wait_until_ready(client, sup, nodes, args.ready_timeout, services)
        if problem is None:
            term.say(f'[demo] all nodes connected after {time.monotonic() - wall_start:.1f} s')
            bag = BagWriter(out / 'recording')
            recorder = TopicRecorder(client, bag, image_period=(
                1.0 / args.image_rate if args.image_rate > 0 else 0.0))
            recorder.discover()
            response = client.call('sim_bridge/reset', Trigger)
            if not response.success:
                problem = f'sim_bridge/reset failed: {response.message}'
        if problem is None:
            t_start = client.sim_time
            result = client.set_parameters('gaze_controller', {'mode': gaze_mode})[0]
            if not result.successful:
                problem = f'gaze_controller mode {gaze_mode!r} refused: {result.reason}'
        if problem is None:
            if args.scenario == 'approach':
                problem = _start_approach(client, recorder, term)
            wall0, sim0 = time.monotonic(), t_start
            last_discover = 0.0
            while True:
                if sup.failed or not sup.running:
                    problem = 'a node crashed'
                    break
                if client.error is not None:
                    problem = f'the demo stopped hearing the suite: {client.error!r}'
                    break
                now = client.sim_time
                elapsed = now - t_start
                wall = time.monotonic() - wall0
                rtf = (now - sim0) / wall if wall > 0.5 else float('nan')
                term.progress(f'[demo] {args.scenario} {min(elapsed, duration):5.1f} / '
                              f'{duration:.1f} s [{_bar(elapsed / duration)}] sim/wall '
                              f'{rtf:.2f}')
                if elapsed >= duration:
                    break
                if client.clock_age() > 10.0:
                    problem = 'the sim clock stopped'
                    break
                if time.monotonic() - last_discover > 1.0:
                    recorder.discover()
                    last_discover = time.monotonic()
                time.sleep(0.1)
            term.end_progress()
            t_end = client.sim_time
    except KeyboardInterrupt:
        interrupted = True
        term.end_progress()
        term.say('[demo] interrupted: stopping the suite')
        t_end = client.sim_time if t_start is not None else None
    finally:
        if recorder is not None:
            recorder.stop()
        if bag is not None:
            bag.close()
        sup.shutdown()
        client.close()
        log.close()

    crashed = sup.failed
    if problem:
        term.say(f'[demo] {problem}')
    if crashed:
        for event in sup.events:
            if event.kind == 'crashed':
                from launcher.supervisor import describe_returncode
                term.say(f'[demo] {event.name} died: {describe_returncode(event.returncode)} '
                         f'(its output is in {out / "launch.log"})')
    if bag is None or t_start is None or t_end is None or t_end <= t_start:
        term.say('[demo] nothing recorded to analyse')
        return 1 if (crashed or problem) else (130 if interrupted else 1)

    term.say(f'[demo] analysing {bag.message_count} recorded messages')
    names = analysis_topics(namespace, RECORDED_FOR_ANALYSIS)
    messages = ((names[topic], msg, log_ns) for topic, msg, log_ns
                in read_bag(out / 'recording', topics=list(names)))
    run = build_run(messages, scenario=args.scenario, policy=_analysis_policy(args),
                    t_start=t_start, t_end=t_end)
    summary = summarize(run)
    text = format_summary(summary)
    term.say('')
    term.say(text)
    term.say('')
    (out / 'summary.txt').write_text(text + '\n')
    (out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    plots = write_all(run, out)
    _describe(out, args, duration, domain, namespace, t_start, t_end, summary, plots,
              recorder, specs, crashed or bool(problem) or interrupted, sup)
    term.say('[demo] wrote ' + ', '.join(p.name for p in plots) + ', summary.txt, '
             'summary.json, scenario.yaml, README.txt and recording/ (ros2 bag info '
             f'{out / "recording"})')
    if crashed or problem:
        return 1
    return 130 if interrupted else 0


def _describe(out, args, duration, domain, namespace, t_start, t_end, summary, plots,
              recorder, specs, incomplete, sup):
    import yaml
    from tools.bag import bag_topics
    topics = bag_topics(out / 'recording')
    description = {
        'scenario': args.scenario,
        'requested_duration_s': duration,
        'simulated_span_s': [round(t_start, 4), round(t_end, 4)],
        'strategy': args.strategy,
        'eye_policy': args.eye_policy,
        'complete': not incomplete,
        'date': datetime.now(timezone.utc).isoformat(timespec='seconds'),
        'machine': machine_description(),
        'git_commit': _git_commit(),
        'ros_domain_id': domain,
        'namespace': namespace or '/',
        'image_rate_hz': args.image_rate or 'every frame',
        'nodes': {s.name: ' '.join(s.cmd) for s in specs},
        'node_events': [f'{e.name} {e.kind}' + (f' ({e.returncode})' if e.returncode else '')
                        for e in sup.events if e.kind in ('crashed', 'restarted')],
        'recording': {'path': 'recording/', 'storage': 'mcap', 'format': 'rosbag2 (metadata '
                      'version 9)', 'topics': {t: {'type': ty, 'messages': n}
                                               for t, (ty, n) in sorted(topics.items())}},
        'plots': [p.name for p in plots],
        'summary': 'summary.txt',
    }
    (out / 'scenario.yaml').write_text(yaml.safe_dump(description, sort_keys=False))
    images = 'at every frame' if not args.image_rate else f'at {args.image_rate:g} Hz'
    (out / 'README.txt').write_text(f"""Demo: scenario {args.scenario}, {duration:g} s simulated
strategy {args.strategy}, eye policy {args.eye_policy}, {description['date']}

The robot starts at the world origin facing +x; the simulation was reset when recording began
(simulated time {t_start:.3f} s), so the scenario starts at 0 s on every plot.
{_SCENARIO_TEXT[args.scenario]}

Files
  summary.txt / summary.json   the summary table (pixel errors from ground truth, settle time,
                               travel, stop distance, 3D error of target/point)
  image_coordinates.png        u and v of the target in both images, with the desired values
  motors.png                   each motor: desired (gaze/desired_pose), commanded, actual
  angles.png                   T-h, T-r, R-r, T-o (paper 002 figures 11j / 13j)
  target.png                   the target in the world and robot frames
  scenario.yaml                this run's settings, node command lines, topics recorded
  launch.log                   every node's output, prefixed with its name
  recording/                   rosbag2 recording, MCAP storage, every topic

Open the recording with `ros2 bag info recording` / `ros2 bag play recording` on a ROS 2 Jazzy
install, or with Foxglove (open recording/recording_0.mcap). Images were recorded {images}
as sensor_msgs/Image (rgb8); the MCAP chunks are LZ4-compressed.
""")


_SCENARIO_TEXT = {
    'orbit': 'orbit: the target circles the robot at 1.2 m and eye height, sweeping 200 deg at '
             '10 deg/s\n(after a 2 s lead-in) with +-0.05 m vertical wobble.',
    'approach': 'approach: the target sits 2.2 m away, 35 deg to the left; the robot turns to '
                'face it,\ndrives up to it (<= 1 m/s) and stops 0.6 m short.',
    'static': 'static: the target sits 1.5 m ahead, 0.2 m to the left, at eye height.',
    'step': 'step: the target jumps between points 15-40 deg apart every 3 s (saccades).',
}


if __name__ == '__main__':
    sys.exit(main())
