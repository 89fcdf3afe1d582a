"""Command line of the launcher: ``python ros_ws/launcher [NODE ...] [options]``.

Examples::

    python ros_ws/launcher                                   # the whole suite
    python ros_ws/launcher sim_bridge head_state_publisher   # a subset
    python ros_ws/launcher -p sim_bridge:scenario:=approach -p use_sim_time:=true
    python ros_ws/launcher -r gaze_controller:target/point:=target/filtered --restart
    python ros_ws/launcher --namespace /robot1               # every topic under /robot1

Exit status: 0 after Ctrl-C (or when every node ended cleanly), 1 when a node crashed and was
not (or could no longer be) restarted, 2 for a usage error.
"""

import argparse
import os
import signal
import sys

from .suite import load_suite, node_specs, parse_assignment
from .supervisor import Supervisor

__all__ = ['build_parser', 'main']


def build_parser():
    """The argparse parser of the launcher."""
    p = argparse.ArgumentParser(
        prog='python ros_ws/launcher',
        description='Start nodes of the suite as separate processes and supervise them.')
    p.add_argument('nodes', nargs='*', metavar='NODE',
                   help='nodes to start (default: all of config/suite.yaml)')
    p.add_argument('-p', '--param', action='append', default=[], metavar='[NODE:]NAME:=VALUE',
                   help='parameter override (for every node unless prefixed with a node name)')
    p.add_argument('-r', '--remap', action='append', default=[], metavar='[NODE:]FROM:=TO',
                   help='topic / service remap (for every node unless prefixed)')
    p.add_argument('--params-file', action='append', default=[], metavar='NODE:=PATH',
                   help="replace a node's config/<node>.yaml")
    p.add_argument('--restart', action='store_true',
                   help='restart a crashed node instead of stopping the others')
    p.add_argument('--max-restarts', type=int, default=3, metavar='N',
                   help='restarts allowed per node with --restart (default 3)')
    p.add_argument('--restart-delay', type=float, default=1.0, metavar='S',
                   help='seconds before a restart (default 1.0)')
    p.add_argument('--sigint-timeout', type=float, default=5.0, metavar='S',
                   help='seconds to wait after SIGINT before SIGTERM (default 5)')
    p.add_argument('--domain-id', type=int, default=None, metavar='N',
                   help='ROS_DOMAIN_ID of the nodes (default: inherited)')
    p.add_argument('--namespace', default='', metavar='NS',
                   help='ROS namespace of every node (-r __ns:=NS), for example /robot1: '
                        'the topics and services follow it, the sim clock stays /clock '
                        '(default: the root namespace)')
    p.add_argument('--log-dir', default=None, metavar='DIR',
                   help="also write each node's output to DIR/<node>.log")
    p.add_argument('--config', default=None, metavar='PATH',
                   help='the suite file (default config/suite.yaml)')
    p.add_argument('--list', action='store_true',
                   help='print the command of each node and exit')
    return p


def _collect(assignments, names, what):
    out = {}
    for text in assignments:
        node, key, value = parse_assignment(text, names)
        out.setdefault(node or '*', {})[key] = value
    return out


def main(argv=None):
    """Run the launcher; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        suite = load_suite(args.config)
        names = list(suite)
        params = _collect(args.param, names, 'parameter')
        remaps = _collect(args.remap, names, 'remap')
        params_files = {}
        for text in args.params_file:
            node, _, path = text.partition(':=')
            if node not in suite or not path:
                raise ValueError(f'--params-file {text!r}: expected NODE:=PATH, NODE one of '
                                 f'{names}')
            params_files[node] = os.path.abspath(path)
        env = {'RCUTILS_COLORIZED_OUTPUT': os.environ.get('RCUTILS_COLORIZED_OUTPUT', '0')}
        if args.domain_id is not None:
            env['ROS_DOMAIN_ID'] = str(args.domain_id)
        specs = node_specs(args.nodes or None, params=params, remaps=remaps,
                           params_files=params_files, env=env, suite=suite,
                           namespace=args.namespace)
    except (ValueError, FileNotFoundError) as exc:
        parser.print_usage(sys.stderr)
        print(f'launcher: error: {exc}', file=sys.stderr)
        return 2
    if args.list:
        for spec in specs:
            print(f'{spec.name}: {" ".join(spec.cmd)}')
        return 0

    sup = Supervisor(specs, restart=args.restart, max_restarts=args.max_restarts,
                     restart_delay=args.restart_delay, sigint_timeout=args.sigint_timeout,
                     log_dir=args.log_dir)

    def on_signal(signum, frame):
        sup.request_stop()

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, on_signal)
    return sup.run()
