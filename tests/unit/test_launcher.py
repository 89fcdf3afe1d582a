"""The launcher's supervision, with tiny dummy child commands (no ROS), its command lines and
its namespace option."""

import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import textwrap
import time

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / 'ros_ws'))

from launcher.names import normalize_namespace, resolve_name  # noqa: E402
from launcher.suite import format_value, load_suite, parse_assignment  # noqa: E402
from launcher.supervisor import (describe_returncode, ProcessSpec,  # noqa: E402
                                 Supervisor)


def py(code):
    """argv running a small Python program."""
    return [sys.executable, '-u', '-c', textwrap.dedent(code)]


SLEEPER = py("""
    import signal, sys, time
    print('ready', flush=True)
    try:
        time.sleep(60)
    except KeyboardInterrupt:
        print('got SIGINT, bye', flush=True)
        sys.exit(0)
""")


class Lines:
    """A sink that keeps what the supervisor prints."""

    def __init__(self):
        self.lines = []

    def __call__(self, line):
        self.lines.append(line)

    def text(self):
        return '\n'.join(self.lines)

    def wait_for(self, fragment, timeout=10.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(fragment in line for line in list(self.lines)):
                return
            time.sleep(0.01)
        raise AssertionError(f'{fragment!r} never printed; got:\n{self.text()}')


def run_supervisor(specs, timeout=20.0, **kwargs):
    sink = Lines()
    sup = Supervisor(specs, sink=sink, **kwargs)
    sup.start_background(period=0.01)
    assert sup.wait(timeout), f'supervision did not end; output:\n{sink.text()}'
    return sup, sink


def test_output_is_prefixed_with_the_node_name():
    sup, sink = run_supervisor([
        ProcessSpec('alpha', py("print('hello from alpha')")),
        ProcessSpec('beta_node', py("import sys; print('oops', file=sys.stderr)")),
    ])
    assert any(line.startswith('[alpha]') and line.endswith('hello from alpha')
               for line in sink.lines), sink.text()
    # stderr comes through too, with its own prefix
    assert any(line.startswith('[beta_node]') and line.endswith('oops')
               for line in sink.lines), sink.text()
    assert '[launcher] alpha' in sink.text() and 'exited cleanly (code 0)' in sink.text()
    assert sup.exit_code == 0


def test_a_crash_is_reported_with_its_code_and_stops_the_others():
    sup, sink = run_supervisor([
        ProcessSpec('steady', SLEEPER),
        ProcessSpec('fragile', py("""
            import sys, time
            time.sleep(0.3)
            print('about to fail', flush=True)
            sys.exit(3)
        """)),
    ])
    text = sink.text()
    assert 'fragile' in text and 'died: exited with code 3' in text, text
    # the report comes after the node's last words
    assert text.index('about to fail') < text.index('died: exited with code 3')
    assert 'stopping the others: steady' in text
    assert re.search(r'^\[steady\] +got SIGINT, bye$', text, re.M)   # stopped cleanly
    assert sup.exit_code == 1
    assert not sup.alive('steady')


def test_death_by_signal_names_the_signal():
    sup, sink = run_supervisor([
        ProcessSpec('victim', py('import os, signal, time; time.sleep(0.2); '
                                 'os.kill(os.getpid(), signal.SIGKILL)')),
    ])
    assert 'victim' in sink.text()
    assert 'died: killed by signal SIGKILL (9)' in sink.text()
    assert sup.exit_code == 1


def test_describe_returncode():
    assert describe_returncode(0) == 'exited cleanly (code 0)'
    assert describe_returncode(2) == 'exited with code 2'
    assert describe_returncode(-11) == 'killed by signal SIGSEGV (11)'
    assert describe_returncode(None) == 'still running'


def test_restart_brings_a_crashed_node_back(tmp_path):
    counter = tmp_path / 'runs'
    flaky = py(f"""
        import pathlib, sys, time
        p = pathlib.Path({str(counter)!r})
        n = int(p.read_text()) if p.exists() else 0
        p.write_text(str(n + 1))
        print(f'run {{n + 1}}', flush=True)
        if n == 0:
            sys.exit(5)
        try:
            time.sleep(60)
        except KeyboardInterrupt:
            sys.exit(0)
    """)
    sink = Lines()
    sup = Supervisor([ProcessSpec('flaky', flaky), ProcessSpec('steady', SLEEPER)],
                     restart=True, restart_delay=0.05, sink=sink)
    sup.start_background(period=0.01)
    sink.wait_for('run 2')
    assert sup.alive('flaky') and sup.alive('steady')
    assert sup.shutdown() == 0, sink.text()
    text = sink.text()
    assert 'died: exited with code 5' in text
    assert 'restarted flaky' in text
    assert [e.kind for e in sup.events if e.name == 'flaky'][:3] == [
        'started', 'crashed', 'restarted']


def test_restart_gives_up_after_max_restarts():
    sup, sink = run_supervisor(
        [ProcessSpec('hopeless', py('import sys; sys.exit(1)')), ProcessSpec('steady', SLEEPER)],
        restart=True, max_restarts=2, restart_delay=0.01)
    crashes = [e for e in sup.events if e.name == 'hopeless' and e.kind == 'crashed']
    assert len(crashes) == 3            # first run + 2 restarts
    assert 'giving up' in sink.text()
    assert sup.exit_code == 1
    assert not sup.alive('steady')


def test_stop_escalates_to_sigterm_then_sigkill():
    stubborn = py("""
        import signal, time
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        print('ready', flush=True)
        time.sleep(60)
    """)
    deaf = py("""
        import signal, time
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        print('ready', flush=True)
        time.sleep(60)
    """)
    sink = Lines()
    sup = Supervisor([ProcessSpec('stubborn', stubborn), ProcessSpec('deaf', deaf)],
                     sigint_timeout=0.3, sigterm_timeout=0.3, sink=sink)
    sup.start_background(period=0.01)
    sink.wait_for('[stubborn] ready')
    sink.wait_for('[deaf]     ready')
    assert sup.shutdown() == 0
    text = sink.text()
    assert 'sending SIGTERM' in text and 'sending SIGKILL' in text
    codes = {e.name: e.returncode for e in sup.events if e.kind == 'stopped'}
    assert codes == {'stubborn': -signal.SIGTERM, 'deaf': -signal.SIGKILL}


def test_children_die_with_a_killed_launcher(tmp_path):
    """A SIGKILLed supervisor leaves no orphan behind (PR_SET_PDEATHSIG)."""
    pid_file = tmp_path / 'child.pid'
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(REPO / 'ros_ws')!r})
        from launcher.supervisor import ProcessSpec, Supervisor
        code = ('import os, time; open(%r, "w").write(str(os.getpid())); time.sleep(60)'
                % {str(pid_file)!r})
        child = [sys.executable, '-c', code]
        Supervisor([ProcessSpec('orphan', child)], sink=lambda line: None).run()
    """)
    parent = subprocess.Popen([sys.executable, '-c', script])
    try:
        deadline = time.monotonic() + 10
        while not (pid_file.exists() and pid_file.read_text()) and time.monotonic() < deadline:
            time.sleep(0.02)
        child_pid = int(pid_file.read_text())
        parent.kill()
        parent.wait()
        deadline = time.monotonic() + 5
        while _pid_alive(child_pid) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert not _pid_alive(child_pid)
    finally:
        if parent.poll() is None:
            parent.kill()


def _pid_alive(pid):
    try:
        with open(f'/proc/{pid}/stat') as f:
            state = f.read().rsplit(')', 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != 'Z'


def test_unique_names_and_bad_arguments():
    with pytest.raises(ValueError, match='unique'):
        Supervisor([ProcessSpec('a', SLEEPER), ProcessSpec('a', SLEEPER)])
    with pytest.raises(ValueError, match='max_restarts'):
        Supervisor([ProcessSpec('a', SLEEPER)], max_restarts=-1)


def test_a_command_that_cannot_start_is_a_crash():
    sup, sink = run_supervisor([ProcessSpec('ghost', ['/nonexistent/executable'])])
    assert 'cannot start ghost' in sink.text()
    assert sup.exit_code == 1


# -- the suite's command lines -----------------------------------------------------------------

def test_parse_assignment_targets_one_node_or_all():
    names = ['sim_bridge', 'gaze_controller']
    assert parse_assignment('gaze_controller:mode:=approach', names) == (
        'gaze_controller', 'mode', 'approach')
    assert parse_assignment('use_sim_time:=false', names) == (None, 'use_sim_time', 'false')
    # a colon inside a name that is not a node stays part of the name
    assert parse_assignment('target/point:=target/filtered', names) == (
        None, 'target/point', 'target/filtered')
    with pytest.raises(ValueError, match='expected'):
        parse_assignment('mode=approach', names)
    with pytest.raises(ValueError, match='empty name'):
        parse_assignment('sim_bridge::=x', names)


def test_format_value_is_ros_args_yaml():
    assert format_value(True) == 'true'
    assert format_value(1.0) == '1.0'
    assert format_value([1, 2.5]) == '[1,2.5]'


def test_suite_file_lists_the_five_executables():
    suite = load_suite()
    assert list(suite) == ['sim_bridge', 'stereo_perception', 'gaze_controller', 'base_driver',
                           'head_state_publisher']
    assert suite['head_state_publisher'].package == 'head_kinematics'
    for entry in suite.values():
        assert entry.params_file == REPO / 'config' / f'{entry.name}.yaml'


def test_cli_lists_commands_with_overrides_and_remaps():
    env = dict(os.environ)
    out = subprocess.run(
        [sys.executable, str(REPO / 'ros_ws' / 'launcher'), 'sim_bridge', 'gaze_controller',
         '-p', 'gaze_controller:mode:=approach', '-p', 'use_sim_time:=true',
         '-r', 'gaze_controller:target/point:=target/other', '--list'],
        capture_output=True, text=True, env=env, timeout=30)
    assert out.returncode == 0, out.stderr
    lines = dict(line.split(': ', 1) for line in out.stdout.splitlines())
    assert set(lines) == {'sim_bridge', 'gaze_controller'}
    gaze = lines['gaze_controller'].split()
    assert gaze[0].endswith('lib/gaze_controller/gaze_controller')
    assert gaze[1] == '--ros-args'
    assert gaze[gaze.index('--params-file') + 1].endswith('config/gaze_controller.yaml')
    assert 'mode:=approach' in gaze and 'use_sim_time:=true' in gaze
    assert 'target/point:=target/other' in gaze
    sim = lines['sim_bridge'].split()
    assert 'use_sim_time:=true' in sim and 'mode:=approach' not in sim


def test_cli_refuses_an_unknown_node():
    out = subprocess.run([sys.executable, str(REPO / 'ros_ws' / 'launcher'), 'no_such_node'],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 2
    assert 'unknown node' in out.stderr


def test_log_dir_keeps_each_nodes_raw_output(tmp_path):
    sup, sink = run_supervisor([ProcessSpec('talker', py("print('one'); print('two')"))],
                               log_dir=tmp_path / 'logs')
    assert (tmp_path / 'logs' / 'talker.log').read_text() == 'one\ntwo\n'
    assert sup.exit_code == 0


# -- namespace -------------------------------------------------------------------------------

NAMESPACE_CASES = ['/robot1', '/a/b_2', '/_x', '/', '', 'robot1', '/1robot', '/robot-1',
                   '/a//b', '/a/', '//', '/a b', '/~', '/{ns}', '/rob\u00f6t', '/' + 'a' * 244,
                   '/' + 'a' * 245]


@pytest.mark.parametrize('text', NAMESPACE_CASES)
def test_namespace_is_checked_as_rcl_checks_it(text):
    validate = pytest.importorskip('rclpy.validate_namespace').validate_namespace
    absolute = text if text.startswith('/') else '/' + text
    try:
        validate(absolute)
        rcl_accepts = True
    except Exception:
        rcl_accepts = False
    if rcl_accepts:
        assert normalize_namespace(text) == ('' if absolute == '/' else absolute)
    else:
        with pytest.raises(ValueError, match=r'invalid namespace .*a ROS namespace '):
            normalize_namespace(text)


def test_namespace_errors_say_what_is_wrong():
    with pytest.raises(ValueError, match='starts with a digit'):
        normalize_namespace('/robot1/2nd')
    with pytest.raises(ValueError, match="only letters, digits, '_' and '/'"):
        normalize_namespace('/robot-1')
    with pytest.raises(ValueError, match="must not end with '/'"):
        normalize_namespace('/robot1/')
    with pytest.raises(ValueError, match="repeated '/'"):
        normalize_namespace('/robot1//head')


def test_names_resolve_in_the_namespace_but_the_clock_stays():
    assert resolve_name('joint_states', '/robot1') == '/robot1/joint_states'
    assert resolve_name('sim_bridge/reset', 'robot1') == '/robot1/sim_bridge/reset'
    assert resolve_name('/clock', '/robot1') == '/clock'
    assert resolve_name('joint_states', '') == '/joint_states'
    with pytest.raises(ValueError):
        resolve_name('~/private', '/robot1')


def test_demo_reads_the_namespaced_recording_under_the_analysis_names():
    from tools.demo import analysis_topics
    topics = ['/clock', '/joint_states', '/target/point', '/stereo/left/camera_info']
    assert analysis_topics('/robot1', topics) == {
        '/clock': '/clock', '/robot1/joint_states': '/joint_states',
        '/robot1/target/point': '/target/point',
        '/robot1/stereo/left/camera_info': '/stereo/left/camera_info'}
    assert analysis_topics('', topics) == {t: t for t in topics}


def _launcher(*args):
    return subprocess.run([sys.executable, str(REPO / 'ros_ws' / 'launcher'), *args],
                          capture_output=True, text=True, timeout=30)


def test_cli_puts_every_node_in_the_namespace_with_its_parameters(tmp_path):
    out = _launcher('--namespace', '/robot1', '--log-dir', str(tmp_path), '--list',
                    '-r', 'gaze_controller:target/point:=target/other')
    assert out.returncode == 0, out.stderr
    lines = dict(line.split(': ', 1) for line in out.stdout.splitlines())
    assert list(lines) == list(load_suite())
    for name, cmd in lines.items():
        argv = cmd.split()
        assert argv[-2:] == ['-r', '__ns:=/robot1'], cmd
        # its file as it is: config/ keys it for the node in any namespace
        params = Path(argv[argv.index('--params-file') + 1])
        assert params == REPO / 'config' / f'{name}.yaml'
    assert 'target/point:=target/other' in lines['gaze_controller']


def test_cli_root_namespace_changes_nothing():
    plain, root = _launcher('--list'), _launcher('--namespace', '/', '--list')
    assert root.returncode == plain.returncode == 0
    assert root.stdout == plain.stdout
    assert '__ns' not in plain.stdout and '/config/sim_bridge.yaml' in plain.stdout


def test_cli_refuses_an_invalid_namespace():
    out = _launcher('--namespace', '/robot 1', '--list')
    assert out.returncode == 2
    assert "invalid namespace '/robot 1'" in out.stderr
    assert "only letters, digits, '_' and '/'" in out.stderr
    assert out.stdout == ''


def test_a_namespaced_node_gets_a_parameter_file_keyed_for_any_namespace(tmp_path):
    """rcl matches a parameter file's keys against the node's full name: ``<node>:`` misses
    the node under a namespace, ``/**/<node>:`` (as config/ keys its files) reaches it there
    and in the root namespace."""
    pytest.importorskip('rclpy')
    from support.rosgraph import new_domain_id
    plain, keyed = tmp_path / 'plain.yaml', tmp_path / 'keyed.yaml'
    plain.write_text('probe_node:\n  ros__parameters:\n    answer: 42\n')
    keyed.write_text('/**/probe_node:\n  ros__parameters:\n    answer: 42\n')
    script = textwrap.dedent("""
        import sys, rclpy
        from rclpy.node import Node
        rclpy.init(args=sys.argv)
        node = Node('probe_node')
        print(node.get_fully_qualified_name(), node.declare_parameter('answer', 0).value)
        node.destroy_node()
        rclpy.shutdown()
    """)
    env = dict(os.environ, ROS_DOMAIN_ID=str(new_domain_id()),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')

    def run(path, *ros_args):
        out = subprocess.run([sys.executable, '-c', script, '--ros-args', '--params-file',
                              str(path), *ros_args], capture_output=True, text=True, env=env,
                             timeout=60)
        assert out.returncode == 0, out.stderr
        return out.stdout.split()

    assert run(plain) == ['/probe_node', '42']
    assert run(plain, '-r', '__ns:=/robot1') == ['/robot1/probe_node', '0']   # missed
    assert run(keyed, '-r', '__ns:=/robot1') == ['/robot1/probe_node', '42']
    assert run(keyed) == ['/probe_node', '42']
