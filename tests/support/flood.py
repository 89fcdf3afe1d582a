"""Floods of a node's subscribed topics, and what the node does meanwhile.

A flood is a tight loop of pre-built messages published as fast as one Python publisher can,
from a process of its own (this file run as a script: a dedicated rclpy context doing nothing
else, so the rate is not shared with the measuring side). Each message is built once and only
its header stamp is rewritten before each publish: ``now`` (the wall clock, plus an offset),
far in the future or the past, or as built (a zero stamp). By default the loop publishes message
objects, as any rclpy publisher does (each publish serializes); ``raw=True`` publishes the
pre-serialized bytes instead (every message of the suite's topics starts with a
``std_msgs/Header``, so the stamp is the 8 bytes after the CDR encapsulation), which reaches
several times the rate. ``max_rate`` caps the rate. Topics flooded together take turns message
by message, and each topic's variants (valid and invalid ones, :class:`Variant`) take turns
within it.

While the flood runs, :class:`FloodRun` measures the node process:

* its memory (:func:`memory_mb`: VmRSS, RssAnon, RssShmem of ``/proc/<pid>/status``, MB)
  before, at its peak and after;
* how long it takes to answer ``get_parameters`` (the service ``ros2 param get`` calls), from a
  probe of its own sending one request every ``ping_period`` s whether or not the previous
  one was answered: latencies before, during and after the flood, and the recovery time (from
  the end of the flood until a request sent after it is answered);
* its log: lines per kind (:func:`log_kind`) in the flood and after it, the most lines of one
  kind in any second.

What "moved" means depends on the node; the caller watches the node's outputs itself (see
``support.flood_cases``).
"""

from dataclasses import dataclass, field
import importlib
import itertools
import json
import math
import os
from pathlib import Path
import pickle
import re
import struct
import subprocess
import sys
import tempfile
import threading
import time

#: Offset of ``header.stamp`` in a CDR serialized message that starts with a std_msgs/Header:
#: 4 bytes of encapsulation, then ``sec`` (int32) and ``nanosec`` (uint32).
_STAMP_OFFSET = 4
#: Stamp modes of :class:`Variant`: the publisher's clock at each publish, that plus
#: :data:`FAR` seconds or minus it, or the stamp the message was built with.
STAMP_MODES = ('now', 'future', 'stale', 'as_built')
#: s: how far a ``future`` / ``stale`` stamp lies from now (far beyond any node's tolerance).
FAR = 100.0
MB = 1024.0 * 1024.0
_PINGERS = itertools.count()


@dataclass
class Variant:
    """One message a flood repeats: ``msg`` (with a header first) stamped per ``stamp``
    (:data:`STAMP_MODES`); ``valid`` says whether the node should take it."""

    label: str
    msg: object
    stamp: str = 'now'
    valid: bool = False

    def __post_init__(self):
        if self.stamp not in STAMP_MODES:
            raise ValueError(f'stamp mode {self.stamp!r} is not one of {STAMP_MODES}')


@dataclass
class TopicFlood:
    """The variants flooded on ``topic`` (relative names follow the namespace); the flood waits
    until ``subscribers`` subscriptions matched its publisher."""

    topic: str
    variants: list
    subscribers: int = 1


# -- the publishing side (a process of its own) ------------------------------------------------

def _type_name(msg):
    module = type(msg).__module__.split('.')
    return f'{module[0]}/{module[1]}/{type(msg).__name__}'


def write_plan(path, floods, namespace='', clock_offset=0.0, max_rate=None, raw=False,
               match_timeout=60.0):
    """Write the plan a flooder process reads: every variant serialized once."""
    from rclpy.serialization import serialize_message
    plan = {'namespace': namespace,
            'clock_offset': float(clock_offset), 'max_rate': max_rate, 'raw': bool(raw),
            'match_timeout': float(match_timeout), 'topics': []}
    for flood in floods:
        if not flood.variants:
            raise ValueError(f'{flood.topic}: no variants')
        types = {_type_name(v.msg) for v in flood.variants}
        if len(types) != 1:
            raise ValueError(f'{flood.topic}: variants of several types {sorted(types)}')
        plan['topics'].append({
            'topic': flood.topic, 'type': types.pop(), 'subscribers': flood.subscribers,
            'variants': [(v.label, v.stamp, bytes(serialize_message(v.msg)))
                         for v in flood.variants]})
    with open(path, 'wb') as f:
        pickle.dump(plan, f)


def _message_type(name):
    """The class of ``'pkg/msg/Type'``."""
    package, module, cls = name.split('/')
    return getattr(importlib.import_module(f'{package}.{module}'), cls)


def _emit(event, **values):
    sys.stdout.write(json.dumps({'event': event, **values}) + '\n')
    sys.stdout.flush()


def flooder_main(plan_path):
    """Body of the flooder process: match, wait for the go, flood, report counts.

    Prints JSON lines: ``matched`` (every publisher has its subscribers), then, once a line
    ``{"duration": s}`` came on stdin, ``start`` (monotonic and wall time) and ``end`` (the
    same, and the messages sent per topic and variant). Starting it ahead of the flood takes
    its start-up (imports, discovery) out of the flood's way and out of the figures."""
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message

    with open(plan_path, 'rb') as f:
        plan = pickle.load(f)
    rclpy.init()
    node = Node('flooder', namespace=plan['namespace'] or None)
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    topics = []
    raw = plan['raw']
    for spec in plan['topics']:
        msg_type = _message_type(spec['type'])
        publisher = node.create_publisher(msg_type, spec['topic'], qos)
        variants = [(label, mode, bytearray(data) if raw else
                     deserialize_message(data, msg_type))
                    for label, mode, data in spec['variants']]
        topics.append((spec, publisher, variants))
    deadline = time.monotonic() + plan['match_timeout']
    while any(p.get_subscription_count() < s['subscribers'] for s, p, _ in topics):
        if time.monotonic() > deadline:
            missing = [s['topic'] for s, p, _ in topics
                       if p.get_subscription_count() < s['subscribers']]
            _emit('error', text=f'no subscriber matched on {missing}')
            return 1
        time.sleep(0.01)
    _emit('matched')
    line = sys.stdin.readline()
    if not line.strip():
        return 0            # closed without a go: nothing to flood
    duration = float(json.loads(line)['duration'])
    # The round robin: the topics in turn, each with its own turn of variants. Per topic:
    # [publish, [(stamp mode, bytes or message)], [messages sent per variant], next variant].
    turns = [[publisher.publish, [(mode, item) for _, mode, item in variants],
              [0] * len(variants), 0] for _, publisher, variants in topics]
    offset = plan['clock_offset']
    period = 1.0 / plan['max_rate'] if plan['max_rate'] else 0.0
    pack = struct.pack_into
    start_wall, start = time.time(), time.monotonic()
    _emit('start', monotonic=start, wall=start_wall)
    end = start + duration
    now = start
    i = sent = 0
    n = len(turns)
    while now < end:
        turn = turns[i]
        k = turn[3]
        mode, item = turn[1][k]
        if mode != 'as_built':
            t = time.time() + offset
            if mode == 'future':
                t += FAR
            elif mode == 'stale':
                t -= FAR
            sec = math.floor(t)
            if raw:
                pack('<iI', item, _STAMP_OFFSET, int(sec), int((t - sec) * 1e9))
            else:
                item.header.stamp.sec = int(sec)
                item.header.stamp.nanosec = int((t - sec) * 1e9)
        turn[0](bytes(item) if raw else item)
        turn[2][k] += 1
        turn[3] = k + 1 if k + 1 < len(turn[1]) else 0
        sent += 1
        i = i + 1 if i + 1 < n else 0
        now = time.monotonic()
        if period and now < start + sent * period:
            time.sleep(start + sent * period - now)
            now = time.monotonic()
    end_wall, end = time.time(), time.monotonic()
    per_topic = {spec['topic']: {label: count for (label, _, _), count in zip(variants, turn[2])}
                 for (spec, _, variants), turn in zip(topics, turns)}
    _emit('end', monotonic=end, wall=end_wall, sent=sent, counts=per_topic)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


class Flooder:
    """A flooder process for ``floods`` (:class:`TopicFlood`) in ``domain_id``: it starts,
    matches the subscribers and waits; :meth:`go` starts the flood; :meth:`wait_event` returns
    its reports (``matched``, ``start``, ``end``)."""

    def __init__(self, domain_id, floods, namespace='', clock_offset=0.0, max_rate=None,
                 raw=False, env=None):
        from .rosgraph import LOG_DIR, ros_env
        self.topics = [f.topic for f in floods]
        self._dir = tempfile.TemporaryDirectory(prefix='flood_')
        plan = Path(self._dir.name) / 'plan.pickle'
        write_plan(plan, floods, namespace, clock_offset, max_rate, raw)
        LOG_DIR.mkdir(parents=True, exist_ok=True)
        self._stderr = open(LOG_DIR / f'flooder_{domain_id}_{os.getpid()}.log', 'w')
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), str(plan)],
            env=ros_env(domain_id, env), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=self._stderr, text=True, start_new_session=True)
        self.events = {}
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            try:
                event = json.loads(line)
            except ValueError:
                continue
            with self._cond:
                self.events[event['event']] = event
                self._cond.notify_all()
        with self._cond:
            self.events.setdefault('exit', {'event': 'exit'})
            self._cond.notify_all()

    def wait_event(self, name, timeout):
        """The event ``name`` (dict) once printed; ``RuntimeError`` if the process failed,
        ``TimeoutError`` after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while name not in self.events:
                if 'error' in self.events or 'exit' in self.events:
                    why = self.events.get('error', {}).get('text') or self._stderr_tail()
                    raise RuntimeError(f'flooder failed before {name!r}: {why}')
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f'flooder: no {name!r} within {timeout:.0f} s')
                self._cond.wait(left)
            return self.events[name]

    def go(self, duration):
        """Flood for ``duration`` s (once matched)."""
        self.proc.stdin.write(json.dumps({'duration': float(duration)}) + '\n')
        self.proc.stdin.flush()

    def _stderr_tail(self):
        self._stderr.flush()
        text = Path(self._stderr.name).read_text(errors='replace').strip()
        return '\n'.join(text.splitlines()[-10:]) or 'exited'

    def close(self):
        """Stop the process (if still running) and reap it."""
        try:
            self.proc.stdin.close()     # a flooder still waiting for its go ends
        except OSError:
            pass
        try:
            self.proc.wait(1.0)
        except subprocess.TimeoutExpired:
            pass
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._reader.join(2.0)
        self._stderr.close()
        self._dir.cleanup()


# -- the measuring side ------------------------------------------------------------------------

def memory_mb(pid):
    """``{'rss': VmRSS, 'anon': RssAnon, 'shmem': RssShmem}`` (MB) of process ``pid``; None
    once it is gone. ``shmem`` counts the pages of shared-memory segments the process reads
    (Fast DDS's transport maps each publisher's segment): VmRSS grows by them without the
    process allocating anything."""
    keys = {'VmRSS:': 'rss', 'RssAnon:': 'anon', 'RssShmem:': 'shmem'}
    values = {}
    try:
        with open(f'/proc/{pid}/status') as f:
            for line in f:
                key = keys.get(line.split(':', 1)[0] + ':')
                if key:
                    values[key] = int(line.split()[1]) * 1024.0 / MB
    except (FileNotFoundError, ProcessLookupError):
        return None
    return values if 'rss' in values else None


class RssSampler:
    """:func:`memory_mb` of a process every ``period`` s in a thread: ``samples`` of (monotonic
    s, {name: MB})."""

    def __init__(self, pid, period=0.05):
        self.pid = pid
        self.period = period
        self.samples = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            values = memory_mb(self.pid)
            if values is not None:
                self.samples.append((time.monotonic(), values))
            self._stop.wait(self.period)

    def stop(self):
        self._stop.set()
        self._thread.join(2.0)

    def before(self, t, key='rss'):
        """The last sample before ``t`` (MB), or NaN."""
        values = [v.get(key, math.nan) for s, v in self.samples if s < t]
        return values[-1] if values else math.nan

    def peak(self, t0, t1=math.inf, key='rss'):
        """The largest sample in [t0, t1] (MB), or NaN."""
        values = [v.get(key, math.nan) for s, v in self.samples if t0 <= s <= t1]
        return max(values) if values else math.nan

    def last(self, key='rss'):
        return self.samples[-1][1].get(key, math.nan) if self.samples else math.nan


class ParameterPinger:
    """``get_parameters`` requests to ``/<node>/get_parameters`` every ``period`` s from a probe
    of its own (a private context and executor thread, so the callers' other subscriptions do
    not delay the answers). ``calls`` lists ``[sent, answered or None]`` (monotonic s)."""

    def __init__(self, domain_id, node_name, namespace='', period=0.05, names=('use_sim_time',),
                 max_outstanding=200):
        from rcl_interfaces.srv import GetParameters
        from .rosgraph import Probe
        self.probe = Probe(domain_id, name=f'flood_parameter_probe_{next(_PINGERS)}',
                           namespace=namespace)
        self.service = f'{node_name}/get_parameters'
        self.client = self.probe.client(GetParameters, self.service)
        self._request = GetParameters.Request(names=list(names))
        self.period = period
        self.max_outstanding = max_outstanding
        self.calls = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None

    def wait_ready(self, timeout=20.0):
        """Wait for the service and one answer."""
        if not self.client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f'service {self.service} not available')
        from .rosgraph import wait_for
        future = self.client.call_async(self._request)
        wait_for(future.done, timeout, f'an answer of {self.service}')

    def start(self):
        """Start sending requests (a thread)."""
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            with self._lock:
                outstanding = sum(1 for c in self.calls if c[1] is None)
            if outstanding < self.max_outstanding:
                call = [time.monotonic(), None]
                with self._lock:
                    self.calls.append(call)
                future = self.client.call_async(self._request)
                future.add_done_callback(lambda _f, c=call: c.__setitem__(1, time.monotonic()))
            self._stop.wait(self.period)

    def stop(self):
        """Stop sending requests (the answers to those out are still recorded)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)

    def close(self, timeout=3.0):
        """Stop pinging, give the requests still out ``timeout`` s to be answered (a probe
        destroyed under a pending call trips over it in its executor thread), close the
        probe."""
        self.stop()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if all(c[1] is not None for c in self.calls):
                    break
            time.sleep(0.02)
        self.probe.close()

    def latencies(self, t0, t1, now=None):
        """Latencies (s) of the requests sent in [t0, t1): unanswered ones count as the time
        they have waited until ``now`` (default: now); and how many were unanswered."""
        now = time.monotonic() if now is None else now
        with self._lock:
            calls = [list(c) for c in self.calls if t0 <= c[0] < t1]
        values = [(done if done is not None else now) - sent for sent, done in calls]
        return values, sum(1 for _, done in calls if done is None)

    def slowest(self, t0, t1, now=None):
        """``(sent, latency)`` (monotonic s, s) of the slowest request sent in [t0, t1), or
        None."""
        now = time.monotonic() if now is None else now
        with self._lock:
            calls = [(c[0], (c[1] if c[1] is not None else now) - c[0])
                     for c in self.calls if t0 <= c[0] < t1]
        return max(calls, key=lambda c: c[1], default=None)

    def recovery(self, t_end):
        """s from ``t_end`` until the first request sent at or after it was answered, or None
        if none was answered."""
        with self._lock:
            done = [c[1] for c in self.calls if c[0] >= t_end and c[1] is not None]
        return min(done) - t_end if done else None


#: One line of the rcutils console format ``[SEVERITY] [wall s] [logger]: message``.
_LOG_LINE = re.compile(r'^\[(DEBUG|INFO|WARN|ERROR|FATAL)\] \[(\d+(?:\.\d+)?)\] '
                       r'\[([^\]]*)\]: (.*)$')
_QUOTED = re.compile(r"'[^']*'|\"[^\"]*\"")
_NUMBER = re.compile(r'[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|\b(?:nan|inf)\b')
_LISTED = re.compile(r'#(?:\s*[,x]\s*#)+')


def log_kind(logger, message):
    """The kind of a log line: its logger and its text with quoted names, numbers and lists of
    them made alike (``'goal dropped: frame_id # is not #'``), so that a flood whose values,
    frames or names vary is one kind, as the nodes' throttles see it."""
    text = _QUOTED.sub('#', message)
    text = _NUMBER.sub('#', text)
    text = _LISTED.sub('#', text)
    return f'{logger}: {text}'


@dataclass
class LogLine:
    severity: str
    wall: float
    logger: str
    message: str

    @property
    def kind(self):
        return log_kind(self.logger, self.message)


def parse_log(text):
    """The rcutils lines of a node's output (:class:`LogLine`); other lines are left out."""
    lines = []
    for raw in text.splitlines():
        m = _LOG_LINE.match(raw.strip())
        if m:
            lines.append(LogLine(m.group(1), float(m.group(2)), m.group(3), m.group(4)))
    return lines


def lines_per_kind(lines, t0, t1):
    """``{kind: [wall s, ...]}`` of the lines stamped in [t0, t1] (wall s)."""
    kinds = {}
    for line in lines:
        if t0 <= line.wall <= t1:
            kinds.setdefault(line.kind, []).append(line.wall)
    return kinds


def max_in_window(times, window=1.0, slack=0.1):
    """The most of ``times`` (s) within any interval of ``window`` s. Lines up to ``slack`` s
    short of a window apart count as a window apart: the log stamps a line when it writes it,
    the throttle reads its clock before, and on a loaded machine the two can be tens of ms
    apart."""
    times = sorted(times)
    best = 0
    j = 0
    for i, t in enumerate(times):
        while times[j] <= t - (window - slack):
            j += 1
        best = max(best, i - j + 1)
    return best


def log_excess(kinds, span, period=1.0):
    """Kinds with more lines than the first one plus one per ``period`` over ``span`` s:
    ``{kind: (lines, allowed)}``."""
    allowed = 1 + math.floor(span / period)
    return {k: (len(v), allowed) for k, v in kinds.items() if len(v) > allowed}


def latency_stats_ms(values):
    """``{'n', 'p50', 'max'}`` of latencies ``values`` (s) in ms (NaN for none)."""
    if not values:
        return {'n': 0, 'p50': math.nan, 'max': math.nan}
    ordered = sorted(values)
    return {'n': len(ordered), 'p50': 1e3 * ordered[len(ordered) // 2],
            'max': 1e3 * ordered[-1]}


@dataclass
class FloodReport:
    """What one flood did to the node (times: monotonic s; memory: MB; latency: ms)."""

    topics: list
    seconds: float
    sent: int
    counts: dict
    rss_before: float
    rss_peak: float
    rss_after: float
    anon_before: float
    anon_peak: float
    latency_before: dict
    latency_during: dict
    latency_after: dict
    unanswered_during: int
    unanswered_after: int
    #: s from the flood's start to the sending of its slowest request (None: no request)
    slowest_at: object
    recovery_s: object
    log_kinds: dict = field(default_factory=dict)
    log_max_per_second: int = 0
    log_worst_kind: str = ''
    log_span: float = 0.0
    alive: bool = True
    start: float = 0.0
    end: float = 0.0
    wall_start: float = 0.0
    wall_end: float = 0.0

    @property
    def rate_hz(self):
        """Messages per second the flood reached (all its topics together)."""
        return self.sent / self.seconds if self.seconds > 0 else math.nan

    def topic_rate_hz(self, topic):
        return sum(self.counts.get(topic, {}).values()) / self.seconds

    @property
    def rss_growth(self):
        """Peak minus before (MB)."""
        return self.rss_peak - self.rss_before

    def log_excess(self, period=1.0):
        return log_excess(self.log_kinds, self.log_span, period)

    def summary(self):
        """A few lines for an assertion message."""
        worst = sorted(self.log_kinds.items(), key=lambda kv: -len(kv[1]))[:5]
        kinds = '\n'.join(f'    {len(v):4d} x {k[:150]}' for k, v in worst)
        return (f'{"+".join(self.topics)}: {self.sent} messages in {self.seconds:.2f} s '
                f'({self.rate_hz:.0f} Hz); RSS {self.rss_before:.1f} -> peak '
                f'{self.rss_peak:.1f} -> {self.rss_after:.1f} MB (anonymous '
                f'{self.anon_before:.1f} -> peak {self.anon_peak:.1f}); get_parameters ms during '
                f'p50 {self.latency_during["p50"]:.0f} max {self.latency_during["max"]:.0f} '
                f'({self.unanswered_during} unanswered), after p50 '
                f'{self.latency_after["p50"]:.0f} max {self.latency_after["max"]:.0f}, '
                f'recovery {self.recovery_s} s; log: at most {self.log_max_per_second} line(s) '
                f'of one kind in a second; the most frequent kinds:\n{kinds}')


class FloodRun:
    """Measures ``node`` (a running :class:`~support.rosgraph.NodeProcess`) while
    :class:`Flooder` floods ``floods``; :meth:`run` returns a :class:`FloodReport`.

    The pinger and the memory sampler start first; the flood starts once its publishers are
    matched; after it, the measurement goes on for ``after`` s (recovery, memory after)."""

    def __init__(self, node, domain_id, namespace='', ping_period=0.05):
        self.node = node
        self.domain_id = domain_id
        self.namespace = namespace
        self.pinger = ParameterPinger(domain_id, node.name, namespace, period=ping_period)
        self.pinger.wait_ready()
        self.pinger.start()

    def close(self):
        self.pinger.close()

    def run(self, floods=None, duration=5.0, after=2.0, clock_offset=0.0, max_rate=None,
            raw=False, start_timeout=60.0, flooder=None):
        """Flood ``floods`` (:class:`TopicFlood`) for ``duration`` s (stamps: the wall clock
        plus ``clock_offset`` s; ``max_rate`` messages/s at most; ``raw``: pre-serialized
        bytes), or go with ``flooder``, a :class:`Flooder` started ahead (it is closed here);
        measure until ``after`` s past the flood's end."""
        if flooder is None:
            flooder = Flooder(self.domain_id, floods, self.namespace, clock_offset, max_rate,
                              raw)
        sampler = None
        try:
            flooder.wait_event('matched', start_timeout)
            sampler = RssSampler(self.node.proc.pid)
            from .rosgraph import wait_for
            wait_for(lambda: len(sampler.samples) >= 2, 10.0, 'the memory before the flood')
            flooder.go(duration)
            start = flooder.wait_event('start', start_timeout)
            end = flooder.wait_event('end', duration + start_timeout)
            t0, t1 = start['monotonic'], end['monotonic']
            t_done = t1 + after
            while time.monotonic() < t_done:
                time.sleep(0.05)
        finally:
            if sampler is not None:
                sampler.stop()
            flooder.close()
        now = time.monotonic()
        before, _ = self.pinger.latencies(t0 - 1.0, t0, now)
        during, lost_during = self.pinger.latencies(t0, t1, now)
        later, lost_after = self.pinger.latencies(t1, t_done, now)
        slowest = self.pinger.slowest(t0, t1, now)
        w0, w1 = start['wall'], end['wall'] + after
        kinds = lines_per_kind(parse_log(self.node.output()), w0, w1)
        worst = max(kinds.items(), key=lambda kv: max_in_window(kv[1]), default=('', []))
        return FloodReport(
            topics=flooder.topics, seconds=t1 - t0, sent=end['sent'],
            counts=end['counts'], rss_before=sampler.before(t0),
            rss_peak=sampler.peak(t0, t_done), rss_after=sampler.last(),
            anon_before=sampler.before(t0, 'anon'), anon_peak=sampler.peak(t0, t_done, 'anon'),
            latency_before=latency_stats_ms(before), latency_during=latency_stats_ms(during),
            latency_after=latency_stats_ms(later), unanswered_during=lost_during,
            unanswered_after=lost_after, recovery_s=self.pinger.recovery(t1),
            slowest_at=slowest[0] - t0 if slowest else None,
            log_kinds=kinds, log_max_per_second=max_in_window(worst[1]),
            log_worst_kind=worst[0], log_span=w1 - w0, alive=self.node.alive(),
            start=t0, end=t1, wall_start=w0, wall_end=end['wall'])


if __name__ == '__main__':
    sys.exit(flooder_main(sys.argv[1]))
