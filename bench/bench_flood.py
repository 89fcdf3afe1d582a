"""Every node under a flood of each of its subscribed topics, then of all of them at once.

Per node (started alone, with only what it needs; ``tests/support/flood_cases.py`` says what
and lists the topics and the messages), per topic: ``DURATION`` s of one publisher in a process
of its own publishing as fast as it can, valid and invalid messages in turn; then the same on
every topic of the node at once (a node with one topic has that row only). Per flood:

* ``rate_hz``: messages per second the publisher reached;
* ``rss_mb``: the node's resident size (VmRSS) before, at its peak and at the end of the watch
  after the flood; ``anon_growth_mb``: the growth of its private memory (RssAnon; VmRSS also
  counts the pages of the flooder's shared-memory segment the node reads);
* ``get_parameters_ms``: latency of the service ``ros2 param get`` calls, a request every
  50 ms whether or not the previous one was answered: p50 and max of those sent during the
  flood and in the ``AFTER`` s after it (unanswered ones count as the time they waited), and
  when the slowest one was sent (s into the flood: ``during_max_sent_at_s``);
  ``recovery_s``: from the end of the flood until a request sent after it was answered (the
  target is 1 s for both);
* ``control_during_p50`` / ``_max``: the same of an idle node of the suite (head_state_publisher
  in a namespace of its own, out of the flood's way) asked at the same time: the part of the
  latencies the machine, not the flooded node, is to blame for;
* ``log_max_per_s``: the most lines of one kind (the text with its numbers and names made
  alike) in any second of the flood and the watch after it (the target is 1);
* ``moved``: whatever moved that should not (the case's outputs), ``[]`` when nothing did;
  then the case's own figures: the longest gap (s) in the simulator's joint_states and the
  simulated seconds they spanned (it must keep stepping), the longest gap in the base driver's
  wheel set-points (50 Hz), the head commands or camera poses published.

``python bench/bench_flood.py [--nodes a,b] [--duration S] [--executor events|single]
[--raw]`` prints the table and one JSON line; :func:`run` returns the same figures (``bench/
run_all``). ``--executor`` starts the nodes with ``ACTIVE_VISION_EXECUTOR`` set; ``--raw``
publishes pre-serialized bytes (several times the rate of message objects). The machine may be
shared: the load average is printed with every row, and latencies drop under load.
"""

import argparse
import json
import math
import os
from pathlib import Path
import sys

REPO = Path(__file__).resolve().parents[1]
for _path in (REPO / 'tests', REPO / 'src' / 'head_kinematics'):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

DURATION = 5.0      # s per flood
AFTER = 2.0         # s watched after each flood
SETTLE = 30.0       # s at most to wait for the node to answer again before the next flood
TARGET_MS = 1000.0  # get_parameters answered within 1 s during the flood and after it
GROWTH_MB = 20.0
ALL = '(all topics)'
CONTROL_NAMESPACE = '/flood_control'


def _row(node, topic, outcome, control):
    r = outcome.report
    return {
        'node': node, 'topic': topic, 'rate_hz': r.rate_hz, 'messages': r.sent,
        'rss_mb': {'before': r.rss_before, 'peak': r.rss_peak, 'after': r.rss_after},
        'anon_growth_mb': r.anon_peak - r.anon_before,
        'get_parameters_ms': {
            'before_p50': r.latency_before['p50'],
            'during_p50': r.latency_during['p50'], 'during_max': r.latency_during['max'],
            'after_p50': r.latency_after['p50'], 'after_max': r.latency_after['max'],
            'unanswered_during': r.unanswered_during, 'during_max_sent_at_s': r.slowest_at,
            'control_during_p50': control['p50'], 'control_during_max': control['max']},
        'recovery_s': r.recovery_s if r.recovery_s is not None else math.inf,
        'log_max_per_s': r.log_max_per_second, 'log_worst_kind': r.log_worst_kind,
        'log_kinds': len(r.log_kinds), 'moved': outcome.moved, 'alive': r.alive,
        'case': {k: float(v) for k, v in outcome.figures.items()},
        'load_average_1min': os.getloadavg()[0]}


def _flood_node(name, domain, duration, env, raw):
    from support.flood import ParameterPinger
    from support.flood_cases import CASES
    from support.rosgraph import NodeProcess
    case = CASES[name]
    rows = []
    # The control: an idle node of the suite, out of the flood's way (its own namespace), asked
    # the same way at the same time. Its latencies are the machine's share of the figures.
    control = NodeProcess('head_kinematics', 'head_state_publisher', domain,
                          params={'use_sim_time': False}, params_file=None,
                          name='flood_control', namespace=CONTROL_NAMESPACE, env=env)
    pinger = None
    try:
        pinger = ParameterPinger(domain, f'{CONTROL_NAMESPACE[1:]}/head_state_publisher')
        pinger.wait_ready(timeout=60.0)
        pinger.start()
        rows = _flood_case(case, domain, duration, env, raw, pinger)
    finally:
        if pinger is not None:
            pinger.close()
        control.stop()
    return rows


def _flood_case(case, domain, duration, env, raw, control):
    from support.flood import latency_stats_ms
    from support.flood_cases import CaseRig
    from support.rosgraph import wait_for
    name = case.name
    rows = []
    with CaseRig(case, domain, env=env, prestart=False) as rig:
        floods = case.floods()
        plans = [(f.topic, [f]) for f in floods]
        if len(floods) > 1:
            plans.append((ALL, floods))
        for topic, subset in plans:
            outcome = rig.flood(subset, duration=duration, after=AFTER, raw=raw)
            # A node still catching up answers later: wait (the recovery figure then is
            # the real one, not "beyond the watch"), so the next flood starts on a quiet node.
            try:
                wait_for(lambda: rig.runner.pinger.recovery(outcome.report.end) is not None,
                         SETTLE, f'{name} to answer get_parameters')
            except TimeoutError:
                pass
            outcome.report.recovery_s = rig.runner.pinger.recovery(outcome.report.end)
            values, _ = control.latencies(outcome.report.start, outcome.report.end)
            rows.append(_row(name, topic, outcome, latency_stats_ms(values)))
            print(_format(rows[-1]), flush=True)
            if not outcome.report.alive:
                break
    return rows


def _worst(rows):
    """The figures against the targets, worst over all floods."""
    def most(key, sub=None):
        values = [(r[key][sub] if sub else r[key]) for r in rows]
        values = [v for v in values if isinstance(v, (int, float)) and not math.isnan(v)]
        return max(values, default=math.nan)
    return {
        'get_parameters_during_max_ms': most('get_parameters_ms', 'during_max'),
        'get_parameters_after_max_ms': most('get_parameters_ms', 'after_max'),
        'control_during_max_ms': most('get_parameters_ms', 'control_during_max'),
        'recovery_max_s': most('recovery_s'),
        'rss_growth_max_mb': max((r['rss_mb']['peak'] - r['rss_mb']['before'] for r in rows),
                                 default=math.nan),
        'anon_growth_max_mb': most('anon_growth_mb'),
        'log_max_per_s': most('log_max_per_s'),
        'floods_that_moved_something': sum(1 for r in rows if r['moved']),
        'nodes_died': sorted({r['node'] for r in rows if not r['alive']}),
        'rate_min_hz': min((r['rate_hz'] for r in rows), default=math.nan),
    }


HEADER = (f'{"node":<20} {"topic":<33} {"rate":>5} {"RSS MB":>17} {"anon":>4} '
          f'{"get_parameters ms":>14} {"":>10} {"control":>8} {"recov":>5} {"log":>3} '
          f'{"load":>4} moved\n'
          f'{"":<20} {"":<33} {"Hz":>5} {"before/peak/after":>17} {"+MB":>4} '
          f'{"during p50/max":>14} {"after":>10} {"p50/max":>8} {"s":>5} {"/s":>3} {"":>4}')


def _format(row):
    rss, lat = row['rss_mb'], row['get_parameters_ms']
    moved = '; '.join(row['moved'])[:60] if row['moved'] else 'no'
    if not row['alive']:
        moved = 'DIED ' + moved
    notes = ', '.join(f'{k} {v:.3g}' for k, v in row['case'].items())
    if notes:
        moved += f' ({notes})'
    during = f'{lat["during_p50"]:.0f}/{lat["during_max"]:.0f}'
    after = f'{lat["after_p50"]:.0f}/{lat["after_max"]:.0f}'
    control = f'{lat["control_during_p50"]:.0f}/{lat["control_during_max"]:.0f}'
    memory = f'{rss["before"]:.1f}/{rss["peak"]:.1f}/{rss["after"]:.1f}'
    return (f'{row["node"]:<20} {row["topic"]:<33} {row["rate_hz"]:>5.0f} {memory:>17} '
            f'{row["anon_growth_mb"]:>4.1f} {during:>14} {after:>10} {control:>8} '
            f'{row["recovery_s"]:>5.2f} {row["log_max_per_s"]:>3d} '
            f'{row["load_average_1min"]:>4.1f} {moved}')


def run(nodes=None, duration=DURATION, executor=None, raw=False):
    """Flood every node (or ``nodes``); returns the figures (the worst first, then per flood)."""
    from support.flood_cases import CASES
    from support.rosgraph import new_domain_id
    names = list(CASES) if not nodes else list(nodes)
    env = {'ACTIVE_VISION_EXECUTOR': executor} if executor else None
    load0 = os.getloadavg()[0]
    print(f'floods of {duration:g} s, {AFTER:g} s watched after each; executor '
          f'{executor or os.environ.get("ACTIVE_VISION_EXECUTOR") or "events (default)"}; '
          f'{"pre-serialized bytes" if raw else "message objects"}; load average '
          f'{load0:.1f} on {os.cpu_count()} cores', flush=True)
    print(HEADER, flush=True)
    rows = []
    for name in names:
        rows += _flood_node(name, new_domain_id(), duration, env, raw)
    worst = _worst(rows)
    return {'worst': worst,
            'targets': {'get_parameters_ms': TARGET_MS, 'recovery_s': TARGET_MS / 1e3,
                        'rss_growth_mb': GROWTH_MB, 'log_lines_per_kind_per_s': 1},
            'executor': executor or os.environ.get('ACTIVE_VISION_EXECUTOR') or 'single',
            'publisher': 'bytes' if raw else 'message objects', 'duration_s': duration,
            'load_average_1min_before': load0, 'load_average_1min_after': os.getloadavg()[0],
            'floods': {f'{r["node"]}:{r["topic"]}': r for r in rows}}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--nodes', default='', help='comma-separated node names (default: all)')
    p.add_argument('--duration', type=float, default=DURATION, help='s per flood')
    p.add_argument('--executor', choices=('events', 'single'), default=None,
                   help='ACTIVE_VISION_EXECUTOR of the nodes (default: theirs)')
    p.add_argument('--raw', action='store_true', help='publish pre-serialized bytes')
    args = p.parse_args(argv)
    figures = run([n for n in args.nodes.split(',') if n], args.duration, args.executor,
                  args.raw)
    w = figures['worst']
    print(f'worst: get_parameters {w["get_parameters_during_max_ms"]:.0f} ms during a flood '
          f'(an idle node meanwhile: {w["control_during_max_ms"]:.0f} ms), '
          f'{w["get_parameters_after_max_ms"]:.0f} ms after, recovery '
          f'{w["recovery_max_s"]:.2f} s (target {TARGET_MS:.0f} ms / 1 s); RSS growth '
          f'{w["rss_growth_max_mb"]:.1f} MB (private {w["anon_growth_max_mb"]:.1f} MB; target '
          f'{GROWTH_MB:g}); log {w["log_max_per_s"]} line(s) of one kind per second (target '
          f'1); {w["floods_that_moved_something"]} flood(s) moved something; died: '
          f'{w["nodes_died"] or "none"}; load average {figures["load_average_1min_after"]:.1f}')
    print(json.dumps({'bench': 'flood', **figures}, default=str))


if __name__ == '__main__':
    main()
