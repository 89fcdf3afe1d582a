"""The suite's node table (``config/suite.yaml``) and each node's command line.

A node's command is what ``ros2 run <package> <executable> --ros-args ...`` would execute: the
executable found through the ament index (``<prefix>/lib/<package>/<executable>``), the node's
parameter file ``config/<node>.yaml``, then ``-p`` overrides, ``-r`` remaps and, with a
namespace, ``-r __ns:=/<namespace>``. In a namespace the parameter file given to the node is a
copy whose ``<node>:`` section is keyed ``/**/<node>:`` (ROS matches the key against the node's
full name, so ``<node>:`` would be ignored under ``/robot1``).
"""

import os
from pathlib import Path

import yaml

from .names import namespace_args
from .supervisor import ProcessSpec

__all__ = ['REPO', 'CONFIG', 'NodeEntry', 'load_suite', 'executable_path', 'format_value',
           'parse_assignment', 'node_command', 'node_specs']

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / 'config'
SUITE_FILE = CONFIG / 'suite.yaml'

# Used when config/suite.yaml is absent: the five executables of the README.
DEFAULT_NODES = {
    'sim_bridge': ('sim_bridge', 'sim_bridge'),
    'stereo_perception': ('stereo_perception', 'stereo_perception'),
    'gaze_controller': ('gaze_controller', 'gaze_controller'),
    'base_driver': ('base_driver', 'base_driver'),
    'head_state_publisher': ('head_kinematics', 'head_state_publisher'),
}


class NodeEntry:
    """One node of the suite: package, executable, parameter file, params and remaps."""

    def __init__(self, name, package, executable, params_file=None, params=None, remaps=None):
        self.name = name
        self.package = package
        self.executable = executable
        self.params_file = params_file
        self.params = dict(params or {})
        self.remaps = dict(remaps or {})

    def __repr__(self):
        return f'NodeEntry({self.name!r}, {self.package!r}, {self.executable!r})'


def load_suite(path=None):
    """``{name: NodeEntry}`` in start order, from ``config/suite.yaml`` (or the defaults)."""
    path = Path(path) if path else SUITE_FILE
    if not path.exists():
        return {n: NodeEntry(n, p, e, _default_params_file(n))
                for n, (p, e) in DEFAULT_NODES.items()}
    data = yaml.safe_load(path.read_text()) or {}
    nodes = data.get('nodes')
    if not isinstance(nodes, dict) or not nodes:
        raise ValueError(f'{path}: expected a non-empty mapping "nodes"')
    out = {}
    for name, entry in nodes.items():
        entry = entry or {}
        unknown = set(entry) - {'package', 'executable', 'params_file', 'params', 'remaps'}
        if unknown:
            raise ValueError(f'{path}: node {name!r}: unknown keys {sorted(unknown)}')
        package = entry.get('package', name)
        executable = entry.get('executable', name)
        params_file = entry.get('params_file', 'default')
        if params_file == 'default':
            params_file = _default_params_file(name)
        elif params_file:
            params_file = (path.parent / params_file).resolve()
        out[name] = NodeEntry(name, package, executable, params_file,
                              entry.get('params'), entry.get('remaps'))
    return out


def _default_params_file(name):
    path = CONFIG / f'{name}.yaml'
    return path if path.exists() else None


def executable_path(package, executable):
    """``<prefix>/lib/<package>/<executable>`` as ``ros2 run`` finds it via the ament index."""
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        raise FileNotFoundError(
            f'package {package!r} is not in the ament index (AMENT_PREFIX_PATH); '
            'run ros_ws/bootstrap and source ros_ws/env.sh') from None
    path = Path(prefix) / 'lib' / package / executable
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{path} is not an executable')
    return path


def format_value(value):
    """A parameter value as ``--ros-args -p`` wants it (YAML: true, 1.0, [a,b])."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(format_value(v) for v in value) + ']'
    return str(value)


def parse_assignment(text, node_names):
    """Split ``[node:]name:=value`` into ``(node or None, name, value)``.

    ``node`` is recognised only if it names a node of ``node_names``, so ``use_sim_time:=false``
    applies to every node and ``gaze_controller:mode:=approach`` to one.
    """
    if ':=' not in text:
        raise ValueError(f'{text!r}: expected [node:]name:=value')
    left, value = text.split(':=', 1)
    node = None
    if ':' in left:
        head, rest = left.split(':', 1)
        if head in node_names:
            node, left = head, rest
    if not left:
        raise ValueError(f'{text!r}: empty name')
    return node, left, value


def node_command(entry, params=None, remaps=None, params_file='entry', namespace=''):
    """The argv list of one node: executable, ``--ros-args``, params file, ``-p``, ``-r``, and
    ``-r __ns:=<namespace>`` unless ``namespace`` is the root (``''`` or ``'/'``; see
    :func:`launcher.names.normalize_namespace`, which raises ``ValueError`` for an invalid one).

    The parameter files of ``config/`` are keyed ``/**/<node>:``, so they apply in any
    namespace; a file keyed ``<node>:`` applies only in the root namespace, as ROS matches it.
    """
    ns_args = namespace_args(namespace)
    cmd = [str(executable_path(entry.package, entry.executable)), '--ros-args']
    params_file = entry.params_file if params_file == 'entry' else params_file
    if params_file:
        cmd += ['--params-file', str(params_file)]
    merged = dict(entry.params)
    merged.update(params or {})
    for key, value in merged.items():
        cmd += ['-p', f'{key}:={format_value(value)}']
    merged_remaps = dict(entry.remaps)
    merged_remaps.update(remaps or {})
    for src, dst in merged_remaps.items():
        cmd += ['-r', f'{src}:={dst}']
    return cmd + ns_args


def node_specs(names=None, *, params=None, remaps=None, params_files=None, env=None,
               suite=None, namespace=''):
    """:class:`ProcessSpec` list for ``names`` (default: every node of the suite, in order).

    ``params`` and ``remaps`` are ``{node: {key: value}}``; the key ``'*'`` applies to all.
    ``params_files`` is ``{node: path}`` replacing ``config/<node>.yaml``. ``namespace`` puts
    every node under it (``'/robot1'``; ``''`` is the root namespace; see :func:`node_command`).
    """
    # checked first, so that an invalid namespace fails before any executable is looked up
    namespace_args(namespace)
    suite = suite or load_suite()
    names = list(names) if names else list(suite)
    unknown = [n for n in names if n not in suite]
    if unknown:
        raise ValueError(f'unknown node(s) {unknown}; the suite has {list(suite)}')
    params = params or {}
    remaps = remaps or {}
    specs = []
    for name in names:
        entry = suite[name]
        p = dict(params.get('*', {}))
        p.update(params.get(name, {}))
        r = dict(remaps.get('*', {}))
        r.update(remaps.get(name, {}))
        pf = (params_files or {}).get(name, 'entry')
        specs.append(ProcessSpec(name, node_command(entry, p, r, pf, namespace),
                                 dict(env or {})))
    return specs
