"""Two computers on one network link, as two Linux network namespaces (root only).

:class:`TwoHosts` makes namespaces ``a`` and ``b`` with an address each on a link between them
(10.77.<n>.1 and 10.77.<n>.2) with a one-way delay and a loss probability per packet:

* a veth pair with netem on both ends (``tc qdisc add ... netem delay 5ms loss 1%``) where the
  kernel has netem;
* otherwise a pair of TUN devices with :mod:`support.link_emulator` between them, which does in
  user space what netem does (:attr:`TwoHosts.link` says which, and why).

Nodes start on a host with :meth:`TwoHosts.prefix` before their command and
:meth:`TwoHosts.env` in their environment: the Fast DDS profile ``config/fastdds_two_hosts.xml``
(shared memory inside a host, UDPv4 between them), ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``
and the other host as the one static peer, the set-up the README gives for a two-computer robot.
Fast DDS takes the two namespaces for two hosts: it uses shared memory inside each, the link
between them. :meth:`TwoHosts.set_loss` changes the loss; :meth:`TwoHosts.close` ends what is
left running in the namespaces and removes them (and with them the link).
"""

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

from .rosgraph import CONFIG

PROFILE = CONFIG / 'fastdds_two_hosts.xml'
TESTS = Path(__file__).resolve().parents[1]


class Unavailable(RuntimeError):
    """Network namespaces cannot be made here (not root, no ``ip``, a kernel without them)."""


def _run(cmd, check=True):
    """Run ``cmd`` (a list); its CompletedProcess. ``check``: raise on failure, with stderr."""
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
    if check and done.returncode != 0:
        raise RuntimeError(f'{" ".join(cmd)}: {done.stderr.strip() or done.returncode}')
    return done


class TwoHosts:
    """Namespaces ``a`` and ``b`` joined by a link with ``delay`` (s) one way and ``loss``
    (probability per packet, both directions). ``tag`` (0-255) keeps names and addresses apart
    from another instance's."""

    def __init__(self, tag, delay=0.005, loss=0.01, seed=0):
        self.delay, self.loss = delay, loss
        suffix = f'{os.getpid()}_{tag}'
        self.names = {'a': f'avtest_{suffix}_a', 'b': f'avtest_{suffix}_b'}
        self.addresses = {'a': f'10.77.{tag}.1', 'b': f'10.77.{tag}.2'}
        self.devices = {h: f'av{tag}{os.getpid() % 100000}{h}' for h in 'ab'}  # <= 15 chars
        self.link = None
        self.emulator = None
        self.emulator_counts = None
        self._made = []
        if shutil.which('ip') is None:
            raise Unavailable('the ip command (iproute2) is not installed')
        try:
            for host in 'ab':
                done = _run(['ip', 'netns', 'add', self.names[host]], check=False)
                if done.returncode != 0:
                    raise Unavailable(f'ip netns add failed: {done.stderr.strip()}')
                self._made.append(self.names[host])
                self._ip(host, 'link', 'set', 'lo', 'up')
            reason = self._veth_with_netem(seed)
            if reason is not None:
                self._emulated_link(seed, reason)
        except BaseException:
            self.close()
            raise

    # -- set-up ------------------------------------------------------------------------------

    def _ip(self, host, *args):
        return _run(['ip', '-n', self.names[host], *args])

    def _netem_args(self, seed):
        args = ['netem', 'delay', f'{1e3 * self.delay:g}ms', 'loss', f'{100 * self.loss:g}%']
        return args + (['seed', str(seed)] if seed else [])

    def _veth_with_netem(self, seed):
        """A veth pair with netem on both ends; None, or why not (the pair is then gone)."""
        dev = self.devices
        if shutil.which('tc') is None:
            return 'the tc command (iproute2) is not installed'
        done = _run(['ip', '-n', self.names['a'], 'link', 'add', dev['a'], 'type', 'veth',
                     'peer', 'name', dev['b'], 'netns', self.names['b']], check=False)
        if done.returncode != 0:
            return f'no veth pair: {done.stderr.strip()}'
        for host in 'ab':
            done = _run(['ip', 'netns', 'exec', self.names[host], 'tc', 'qdisc', 'add', 'dev',
                         dev[host], 'root', *self._netem_args(seed)], check=False)
            if done.returncode != 0:
                self._ip('a', 'link', 'del', dev['a'])  # takes its peer along
                return f'tc netem failed: {done.stderr.strip()}'
        for host in 'ab':
            self._ip(host, 'addr', 'add', f'{self.addresses[host]}/24', 'dev', dev[host])
            self._ip(host, 'link', 'set', dev[host], 'up')
        self.link = (f'veth pair with netem on both ends: delay {1e3 * self.delay:g} ms, '
                     f'loss {100 * self.loss:g} % per packet')
        return None

    def _emulated_link(self, seed, reason):
        """Two TUN devices relayed by :mod:`support.link_emulator`."""
        dev = self.devices
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [str(TESTS), os.environ.get('PYTHONPATH', '')]))
        self.emulator = subprocess.Popen(
            [sys.executable, '-m', 'support.link_emulator', dev['a'], dev['b'],
             '--delay', str(self.delay), '--loss', str(self.loss), '--seed', str(seed)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env=env, start_new_session=True)
        first = self.emulator.stdout.readline().strip()
        if first != 'ready':
            self.emulator.wait(10)
            raise Unavailable(f'{reason}; the user-space link emulator did not start either: '
                              f'{self.emulator.stderr.read().strip() or first}')
        for host, other in (('a', 'b'), ('b', 'a')):
            _run(['ip', 'link', 'set', dev[host], 'netns', self.names[host]])
            # An image is some 250 packets, sent twice (README): a queue of 500 drops some.
            self._ip(host, 'link', 'set', dev[host], 'txqueuelen', '10000')
            self._ip(host, 'addr', 'add', self.addresses[host], 'peer',
                     f'{self.addresses[other]}/32', 'dev', dev[host])
            self._ip(host, 'link', 'set', dev[host], 'up')
        self.link = (f'TUN pair relayed in user space (support.link_emulator), as {reason}; '
                     f'delay {1e3 * self.delay:g} ms, loss {100 * self.loss:g} % per packet')

    # -- use ---------------------------------------------------------------------------------

    def set_loss(self, loss):
        """Make the link lose ``loss`` (probability per packet) from now on."""
        self.loss = loss
        if self.emulator is not None:
            self.emulator.stdin.write(f'loss {loss}\n')
            self.emulator.stdin.flush()
            answer = self.emulator.stdout.readline().strip()
            if answer != f'loss {loss:g}':
                raise RuntimeError(f'the link emulator answered {answer!r} to loss {loss}')
            return
        for host in 'ab':
            _run(['ip', 'netns', 'exec', self.names[host], 'tc', 'qdisc', 'change', 'dev',
                  self.devices[host], 'root', *self._netem_args(0)])

    def prefix(self, host):
        """The command prefix that runs a command on ``host`` ('a' or 'b')."""
        return ['ip', 'netns', 'exec', self.names[host]]

    def env(self, host):
        """Environment of a ROS process on ``host``: the two-host profile, discovery of the
        own host and of the other one (its address the one static peer)."""
        other = 'b' if host == 'a' else 'a'
        return {'FASTRTPS_DEFAULT_PROFILES_FILE': str(PROFILE),
                'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                'ROS_STATIC_PEERS': self.addresses[other]}

    def close(self):
        """End the processes still in the namespaces (by pid), the emulator, the namespaces.
        Each step runs whatever the one before did: the namespaces go in any case."""
        try:
            for name in self._made:
                pids = _run(['ip', 'netns', 'pids', name], check=False).stdout.split()
                for pid in pids:
                    try:
                        os.kill(int(pid), signal.SIGKILL)
                    except (ProcessLookupError, ValueError):
                        pass
        finally:
            try:
                self._stop_emulator()
            finally:
                self._remove_namespaces()

    def _stop_emulator(self):
        if self.emulator is None or self.emulator.poll() is not None:
            return
        self.emulator.send_signal(signal.SIGINT)
        try:
            out, _ = self.emulator.communicate(timeout=10)
            lines = out.strip().splitlines()
            self.emulator_counts = lines[-1] if lines else None
        except subprocess.TimeoutExpired:
            self.emulator.kill()
            self.emulator.communicate()

    def _remove_namespaces(self):
        deadline = time.monotonic() + 10.0
        for name in list(self._made):
            while _run(['ip', 'netns', 'del', name], check=False).returncode != 0:
                if time.monotonic() > deadline:
                    break
                time.sleep(0.1)
            self._made.remove(name)
