"""The launcher with real nodes: prefixed output, a crash report and a non-zero exit, or a
restart; a clean stop on Ctrl-C (SIGINT)."""

import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading

import pytest
from support.rosgraph import new_domain_id, Probe, wait_for

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]
NODES = ['base_driver', 'head_state_publisher']


class Launcher:
    """``python ros_ws/launcher`` as a subprocess, its output collected line by line."""

    def __init__(self, domain, *args):
        self.proc = subprocess.Popen(
            [sys.executable, str(REPO / 'ros_ws' / 'launcher'), *NODES, '--domain-id',
             str(domain), *args],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env=dict(os.environ, PYTHONUNBUFFERED='1'))
        self.lines = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip('\n'))

    def text(self):
        return '\n'.join(self.lines)

    def pid(self, node):
        found = re.findall(rf'\[launcher\] (?:started|restarted) {node} \(pid (\d+)',
                           self.text())
        return int(found[-1]) if found else None

    def wait(self, timeout=30.0):
        code = self.proc.wait(timeout)
        self._reader.join(5.0)
        return code

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


@pytest.fixture(scope='module')
def probe():
    domain = new_domain_id()
    p = Probe(domain, name='launcher_probe')
    yield p, domain
    p.close()


def nodes_up(probe, names):
    return set(names) <= set(probe.node.get_node_names())


def test_a_killed_node_is_reported_and_stops_the_others(probe):
    p, domain = probe
    launcher = Launcher(domain)
    try:
        wait_for(lambda: nodes_up(p, NODES), 30.0, f'{NODES} in the graph')
        # each node's log lines carry its name
        wait_for(lambda: any(re.match(r'\[base_driver\] +\[INFO\]', line)
                             for line in launcher.lines), 10.0, 'a prefixed base_driver line')
        wait_for(lambda: any(re.match(r'\[head_state_publisher\] +\[INFO\]', line)
                             for line in launcher.lines), 10.0, 'a prefixed head line')
        pid = launcher.pid('base_driver')
        os.kill(pid, signal.SIGKILL)
        code = launcher.wait()
    finally:
        launcher.kill()
    text = launcher.text()
    assert code == 1, text
    assert f'base_driver (pid {pid}) died: killed by signal SIGKILL (9)' in text
    assert 'stopping the others: head_state_publisher' in text
    assert 'Traceback' not in text, text
    wait_for(lambda: 'head_state_publisher' not in p.node.get_node_names(), 10.0,
             'head_state_publisher to leave the graph')


def test_restart_brings_the_node_back_and_ctrl_c_stops_cleanly(probe):
    p, domain = probe
    launcher = Launcher(domain, '--restart', '--restart-delay', '0.2')
    try:
        wait_for(lambda: nodes_up(p, NODES), 30.0, f'{NODES} in the graph')
        first = launcher.pid('base_driver')
        os.kill(first, signal.SIGKILL)
        wait_for(lambda: launcher.pid('base_driver') not in (None, first), 20.0,
                 'base_driver restarted')
        # up again: it logged after its restart (the graph may still list the dead one)
        def logged_again():
            lines = list(launcher.lines)
            marks = [i for i, line in enumerate(lines) if 'restarted base_driver' in line]
            return marks and any(re.match(r'\[base_driver\] +\[INFO\]', line)
                                 for line in lines[marks[-1]:])
        wait_for(logged_again, 30.0, 'base_driver started again')
        wait_for(lambda: nodes_up(p, NODES), 30.0, 'base_driver back in the graph')
        assert launcher.proc.poll() is None
        launcher.proc.send_signal(signal.SIGINT)   # Ctrl-C
        code = launcher.wait()
    finally:
        launcher.kill()
    text = launcher.text()
    assert f'base_driver (pid {first}) died: killed by signal SIGKILL (9)' in text
    assert code == 0, text
    assert 'stopping base_driver, head_state_publisher (SIGINT)' in text
    assert 'sending SIGTERM' not in text and 'sending SIGKILL' not in text, text
    assert 'Traceback' not in text, text
