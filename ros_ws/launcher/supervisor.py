"""Supervise a set of child processes: prefixed output, crash reports, restarts, clean stop.

No ROS import: the children are plain commands (the suite's nodes, or dummies in tests).

* Every child runs in its own session, so a terminal's Ctrl-C reaches the supervisor only and
  the supervisor decides the order: SIGINT to every child, SIGTERM to those still running after
  ``sigint_timeout`` s, SIGKILL after ``sigterm_timeout`` s more. A second stop request skips
  straight to SIGKILL.
* Each child also gets SIGTERM if the supervising thread dies (Linux ``PR_SET_PDEATHSIG``), so a
  killed launcher leaves no orphan nodes on the ROS graph.
* A child that ends with code 0 on its own is reported and left ended. A child that ends with
  any other code or by a signal has crashed: it is reported with its exit code or signal, and
  then restarted (``restart=True``, at most ``max_restarts`` times) or the others are stopped.
  :attr:`Supervisor.exit_code` is 1 after an unrecovered crash, else 0.
"""

from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

__all__ = ['ProcessSpec', 'Supervisor', 'describe_returncode', 'crashed']

PR_SET_PDEATHSIG = 1

try:
    import ctypes
    _prctl = ctypes.CDLL(None, use_errno=True).prctl
except (OSError, AttributeError):  # not Linux: children simply outlive a killed launcher
    _prctl = None


def _child_setup():
    # Runs in the forked child before exec. A launcher started in the background by a
    # non-interactive shell inherits SIGINT ignored, and so would its children: Python then
    # never raises KeyboardInterrupt and the SIGINT stop would not work. Restore the default.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    # Die with the supervising thread.
    if _prctl is not None:
        _prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)


def describe_returncode(code):
    """How a process ended, in words: ``exited with code 1``, ``killed by signal SIGKILL (9)``."""
    if code is None:
        return 'still running'
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = 'unknown signal'
        return f'killed by signal {name} ({-code})'
    if code == 0:
        return 'exited cleanly (code 0)'
    return f'exited with code {code}'


def crashed(code):
    """True if an exit status means a crash (non-zero code or a signal)."""
    return code is not None and code != 0


@dataclass
class ProcessSpec:
    """One child: a display name, the argv list, extra environment variables, working dir."""

    name: str
    cmd: list
    env: dict = field(default_factory=dict)
    cwd: str = None


@dataclass
class Event:
    """Something that happened to a child: ``started``, ``exited``, ``crashed``, ``restarted``,
    ``stopped``, ``escalated``; wall time (s, ``time.monotonic``) and the exit status."""

    time: float
    name: str
    kind: str
    returncode: int = None
    pid: int = None


class _Child:
    def __init__(self, spec):
        self.spec = spec
        self.proc = None
        self.reader = None
        self.log = None
        self.restarts = 0
        self.restart_due = None
        self.ended = False      # ended for good (clean exit, given up, or stopped)


class Supervisor:
    """Start, watch and stop a set of :class:`ProcessSpec` children.

    Parameters
    ----------
    specs : list of ProcessSpec
        Started in this order.
    restart : bool
        Restart a crashed child (after ``restart_delay`` s) instead of stopping the others.
    max_restarts : int
        Restarts allowed per child; one more crash after that stops everything.
    sigint_timeout, sigterm_timeout : float
        Seconds to wait after SIGINT, then after SIGTERM, before escalating.
    sink : callable(str), optional
        Receives every output line, already prefixed with ``[name] ``, and the supervisor's own
        reports (prefixed ``[launcher] ``). Defaults to printing on stdout.
    log_dir : path, optional
        Also write each child's raw output to ``<log_dir>/<name>.log``.
    """

    def __init__(self, specs, *, restart=False, max_restarts=3, restart_delay=1.0,
                 sigint_timeout=5.0, sigterm_timeout=3.0, sink=None, log_dir=None,
                 label='launcher'):
        names = [s.name for s in specs]
        if len(set(names)) != len(names):
            raise ValueError(f'process names must be unique, got {names}')
        if max_restarts < 0:
            raise ValueError('max_restarts must be >= 0')
        self.children = {s.name: _Child(s) for s in specs}
        self.restart = restart
        self.max_restarts = max_restarts
        self.restart_delay = restart_delay
        self.sigint_timeout = sigint_timeout
        self.sigterm_timeout = sigterm_timeout
        self.sink = sink or _print_line
        self.log_dir = Path(log_dir) if log_dir else None
        self.label = label
        self.events = []
        self.failed = False          # an unrecovered crash happened
        self._lock = threading.Lock()
        self._stop_requested = threading.Event()
        self._escalate = threading.Event()
        self._stopping = False
        self._stopped = threading.Event()
        self._thread = None
        self._width = max((len(n) for n in names), default=0)

    # -- output --------------------------------------------------------------------------------

    def _emit(self, line):
        with self._lock:
            try:
                self.sink(line)
            except Exception:  # a broken sink must not kill supervision
                pass

    def report(self, message):
        """Print one of the supervisor's own messages (``[launcher] ...``)."""
        self._emit(f'[{self.label}] {message}')

    def _read(self, child, proc):
        prefix = f'[{child.spec.name}] '.ljust(self._width + 3)
        for raw in iter(proc.stdout.readline, b''):
            text = raw.decode('utf-8', errors='replace').rstrip('\r\n')
            self._emit(prefix + text)
            if child.log is not None:
                try:
                    child.log.write(text + '\n')
                    child.log.flush()
                except ValueError:  # log closed during shutdown
                    pass
        proc.stdout.close()

    # -- processes ----------------------------------------------------------------------------

    def _spawn(self, child):
        spec = child.spec
        env = dict(os.environ)
        env.update({k: str(v) for k, v in spec.env.items()})
        env.setdefault('PYTHONUNBUFFERED', '1')
        if self.log_dir is not None and child.log is None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            child.log = open(self.log_dir / f'{spec.name}.log', 'a')
        try:
            proc = subprocess.Popen(
                spec.cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT, env=env, cwd=spec.cwd, start_new_session=True,
                preexec_fn=_child_setup)
        except OSError as exc:
            self.report(f'cannot start {spec.name}: {exc}')
            child.ended = True
            self.failed = True
            self._record(spec.name, 'crashed', returncode=127)
            return False
        child.proc = proc
        child.reader = threading.Thread(target=self._read, args=(child, proc), daemon=True,
                                        name=f'output-{spec.name}')
        child.reader.start()
        return True

    def _record(self, name, kind, returncode=None, pid=None):
        self.events.append(Event(time.monotonic(), name, kind, returncode, pid))

    def start(self):
        """Start every child (in order)."""
        for child in self.children.values():
            if self._spawn(child):
                self._record(child.spec.name, 'started', pid=child.proc.pid)
                self.report(f'started {child.spec.name} (pid {child.proc.pid})')
        if self.failed:
            self.stop()

    def pids(self):
        """``{name: pid}`` of the children running now."""
        return {name: c.proc.pid for name, c in self.children.items()
                if c.proc is not None and c.proc.poll() is None}

    def alive(self, name):
        """True if the child ``name`` runs now."""
        c = self.children[name]
        return c.proc is not None and c.proc.poll() is None

    @property
    def running(self):
        """True while supervision goes on (some child runs or waits for its restart)."""
        return not self._stopped.is_set()

    @property
    def exit_code(self):
        """1 after an unrecovered crash, else 0."""
        return 1 if self.failed else 0

    def poll(self):
        """Check the children once: report ends, restart or stop. False when all have ended."""
        if self._stop_requested.is_set() and not self._stopping:
            self.stop()
            return False
        now = time.monotonic()
        for child in self.children.values():
            if child.ended:
                continue
            if child.restart_due is not None:
                if now >= child.restart_due:
                    child.restart_due = None
                    child.restarts += 1
                    if self._spawn(child):
                        self._record(child.spec.name, 'restarted', pid=child.proc.pid)
                        self.report(f'restarted {child.spec.name} (pid {child.proc.pid}, '
                                    f'restart {child.restarts} of {self.max_restarts})')
                continue
            if child.proc is None or child.proc.poll() is None:
                continue
            self._on_exit(child)
            if self._stopping:
                return False
        if all(c.ended for c in self.children.values()):
            self._finish()
            return False
        return True

    def _on_exit(self, child):
        proc = child.proc
        code = proc.returncode
        if child.reader is not None:
            child.reader.join(timeout=1.0)  # let its last words come out before the report
        name = child.spec.name
        if not crashed(code):
            self._record(name, 'exited', returncode=code, pid=proc.pid)
            self.report(f'{name} (pid {proc.pid}) {describe_returncode(code)}')
            child.ended = True
            return
        self._record(name, 'crashed', returncode=code, pid=proc.pid)
        self.report(f'{name} (pid {proc.pid}) died: {describe_returncode(code)}')
        if self.restart and child.restarts < self.max_restarts:
            child.restart_due = time.monotonic() + self.restart_delay
            self.report(f'restarting {name} in {self.restart_delay:.1f} s')
            return
        if self.restart:
            self.report(f'{name} crashed again after {child.restarts} restart(s): giving up')
        child.ended = True
        self.failed = True
        others = [n for n, c in self.children.items() if not c.ended]
        if others:
            self.report(f'stopping the others: {", ".join(others)}')
        self.stop()

    def request_stop(self):
        """Ask for a stop (safe from a signal handler); a second request escalates to SIGKILL."""
        if self._stop_requested.is_set():
            self._escalate.set()
        self._stop_requested.set()

    def stop(self):
        """SIGINT every running child, then SIGTERM, then SIGKILL; wait for all; close logs."""
        if self._stopping:
            return
        self._stopping = True
        self._stop_requested.set()
        for child in self.children.values():
            child.restart_due = None
        live = [c for c in self.children.values() if c.proc is not None and c.proc.poll() is None]
        if live:
            self.report(f'stopping {", ".join(c.spec.name for c in live)} (SIGINT)')
        for sig, timeout in ((signal.SIGINT, self.sigint_timeout),
                             (signal.SIGTERM, self.sigterm_timeout),
                             (signal.SIGKILL, 5.0)):
            live = [c for c in live if c.proc.poll() is None]
            if not live:
                break
            if sig != signal.SIGINT:
                names = ', '.join(c.spec.name for c in live)
                self.report(f'{names} still running: sending {sig.name}')
                for c in live:
                    self._record(c.spec.name, 'escalated', pid=c.proc.pid)
            for c in live:
                try:
                    os.kill(c.proc.pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline and any(c.proc.poll() is None for c in live):
                if self._escalate.is_set() and sig != signal.SIGKILL:
                    break
                time.sleep(0.02)
            if self._escalate.is_set() and sig == signal.SIGINT:
                # Second Ctrl-C: no patience left, skip SIGTERM.
                live = [c for c in live if c.proc.poll() is None]
                for c in live:
                    try:
                        os.kill(c.proc.pid, signal.SIGKILL)
                    except ProcessLookupError:
                        pass
        for child in self.children.values():
            if child.proc is not None:
                child.proc.wait()
                if not child.ended:
                    self._record(child.spec.name, 'stopped', child.proc.returncode,
                                 child.proc.pid)
            child.ended = True
        self._finish()

    def _finish(self):
        for child in self.children.values():
            if child.reader is not None:
                child.reader.join(timeout=2.0)
            if child.log is not None:
                child.log.close()
                child.log = None
        if not self._stopped.is_set():
            self._stopped.set()
            if self.failed:
                self.report('a node crashed: exit status 1')

    # -- loops ----------------------------------------------------------------------------------

    def run(self, period=0.05):
        """Start, supervise until everything ended (or a stop was requested); the exit code."""
        self.start()
        while self.poll():
            self._stop_requested.wait(period)
        return self.exit_code

    def start_background(self, period=0.05):
        """Start, then supervise in a background thread (use :meth:`shutdown` to end)."""
        def loop():
            while self.poll():
                self._stop_requested.wait(period)
        self.start()
        self._thread = threading.Thread(target=loop, daemon=True, name='supervisor')
        self._thread.start()
        return self

    def shutdown(self, timeout=30.0):
        """Stop everything and wait for the background loop; the exit code."""
        self.request_stop()
        if self._thread is not None:
            self._thread.join(timeout)
        else:
            self.stop()
        return self.exit_code

    def wait(self, timeout=None):
        """Block until supervision ended (True) or ``timeout`` s passed (False)."""
        return self._stopped.wait(timeout)


def _print_line(line):
    sys.stdout.write(line + '\n')
    sys.stdout.flush()
