"""The ``ros2 launch`` files: one per node plus the whole suite. ``launch`` is not installed
here, so they are checked as source (they compile and name the right executables, parameter
files and arguments) rather than run."""

import ast
from pathlib import Path
import py_compile
import re

import pytest

REPO = Path(__file__).resolve().parents[2]
NODES = {  # node -> (package, executable)
    'sim_bridge': ('sim_bridge', 'sim_bridge'),
    'stereo_perception': ('stereo_perception', 'stereo_perception'),
    'gaze_controller': ('gaze_controller', 'gaze_controller'),
    'base_driver': ('base_driver', 'base_driver'),
    'head_state_publisher': ('head_kinematics', 'head_state_publisher'),
}
SUITE = REPO / 'src' / 'sim_bridge' / 'launch' / 'sim_suite.launch.py'


def strings(tree):
    return {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
            and isinstance(n.value, str)}


def calls(tree, name):
    """Keyword arguments of every call to ``name`` in the tree, as ``{kw: ast node}``."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            func = node.func
            called = func.id if isinstance(func, ast.Name) else getattr(func, 'attr', None)
            if called == name:
                out.append({kw.arg: kw.value for kw in node.keywords})
    return out


def declared_arguments(tree):
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', '') == 'DeclareLaunchArgument':
            first = node.args[0]
            names.append(first.value if isinstance(first, ast.Constant) else ast.unparse(first))
    return names


@pytest.mark.parametrize('node', sorted(NODES))
def test_each_node_has_a_launch_file(node, tmp_path):
    package, executable = NODES[node]
    path = REPO / 'src' / package / 'launch' / f'{node}.launch.py'
    assert path.is_file()
    py_compile.compile(str(path), cfile=str(tmp_path / 'x.pyc'), doraise=True)
    tree = ast.parse(path.read_text())
    assert any(isinstance(n, ast.FunctionDef) and n.name == 'generate_launch_description'
               for n in tree.body)
    (node_call,) = calls(tree, 'Node')
    assert node_call['package'].value == package
    assert node_call['executable'].value == executable
    assert node_call['name'].value == node
    # the installed copy of config/<node>.yaml is the default parameter file
    assert f'{node}.yaml' in strings(tree)
    assert {'params_file', 'namespace', 'log_level', 'respawn'} <= set(declared_arguments(tree))
    # setup.py installs the launch folder and the parameter file next to it
    setup_py = (REPO / 'src' / package / 'setup.py').read_text()
    assert "glob('launch/*.py')" in setup_py
    assert f'../../config/{node}.yaml' in setup_py


def test_launch_arguments_match_real_parameters():
    """Arguments passed on as parameters are parameters the nodes declare."""
    for node, args in (('sim_bridge', ['scenario']), ('gaze_controller', ['strategy', 'mode'])):
        package = NODES[node][0]
        tree = ast.parse((REPO / 'src' / package / 'launch' / f'{node}.launch.py').read_text())
        assert set(args) <= set(declared_arguments(tree))
        sources = ' '.join(p.read_text() for p in (REPO / 'src' / package / package).glob('*.py'))
        for arg in args:
            assert re.search(rf"['\"]{arg}['\"]", sources), f'{node} has no parameter {arg}'


def test_suite_launch_starts_all_five_with_crash_handling(tmp_path):
    py_compile.compile(str(SUITE), cfile=str(tmp_path / 'x.pyc'), doraise=True)
    tree = ast.parse(SUITE.read_text())
    table = next(n for n in tree.body if isinstance(n, ast.Assign)
                 and getattr(n.targets[0], 'id', '') == 'NODES')
    nodes = ast.literal_eval(table.value)
    assert {name: (pkg, exe) for name, (pkg, exe, _) in nodes.items()} == NODES
    assert {'scenario', 'strategy', 'mode', 'restart'} <= set(declared_arguments(tree))
    (node_call,) = calls(tree, 'Node')
    assert ast.unparse(node_call['respawn']) == 'restart'
    assert 'IfCondition' in ast.unparse(node_call['condition'])
    (handler,) = calls(tree, 'RegisterEventHandler')
    assert 'UnlessCondition(restart)' in ast.unparse(handler['condition'])
    assert 'Shutdown' in SUITE.read_text() and 'OnProcessExit' in SUITE.read_text()
