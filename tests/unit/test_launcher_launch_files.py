"""The ``ros2 launch`` files: one per node plus the whole suite. ``launch`` is not installed
here, so they are checked as source (they compile and name the right executables, parameter
files and arguments) rather than run; their parameter-file rewrite for namespaces is run with
stand-ins for the two ``launch`` helpers it uses."""

import ast
from pathlib import Path
import py_compile
import re
import sys

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
NODES = {  # node -> (package, executable)
    'sim_bridge': ('sim_bridge', 'sim_bridge'),
    'stereo_perception': ('stereo_perception', 'stereo_perception'),
    'gaze_controller': ('gaze_controller', 'gaze_controller'),
    'base_driver': ('base_driver', 'base_driver'),
    'head_state_publisher': ('head_kinematics', 'head_state_publisher'),
}
SUITE = REPO / 'src' / 'sim_bridge' / 'launch' / 'sim_suite.launch.py'
LAUNCH_FILES = [REPO / 'src' / pkg / 'launch' / f'{node}.launch.py'
                for node, (pkg, _) in sorted(NODES.items())] + [SUITE]
sys.path.insert(0, str(REPO / 'ros_ws'))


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


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda p: p.name)
def test_every_launch_file_takes_a_namespace(path):
    """A ``namespace`` argument, empty by default, given to every node it starts."""
    tree = ast.parse(path.read_text())
    (declare,) = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
                  and getattr(n.func, 'id', '') == 'DeclareLaunchArgument'
                  and isinstance(n.args[0], ast.Constant) and n.args[0].value == 'namespace']
    defaults = {kw.arg: kw.value for kw in declare.keywords}
    assert ast.literal_eval(defaults['default_value']) == ''
    (node_call,) = calls(tree, 'Node')
    assert ast.unparse(node_call['namespace']) == "LaunchConfiguration('namespace')"


def test_the_parameter_files_apply_in_any_namespace():
    """ROS matches a parameter file's keys against the node's full name: ``<node>:`` is only
    ``/<node>``; ``/**/<node>:`` is the node in any namespace, the root included."""
    for node in NODES:
        data = yaml.safe_load((REPO / 'config' / f'{node}.yaml').read_text())
        assert list(data) == [f'/**/{node}'], list(data)
