"""Every executable resolves as `ros2 run` resolves it, starts, and exits cleanly on SIGINT.

`ros2 run <pkg> <exe>` looks the package up in the ament index (AMENT_PREFIX_PATH) and runs
`<prefix>/lib/<pkg>/<exe>`; this test does exactly that with ament_index_python.
"""

import os
from pathlib import Path

from ament_index_python.packages import get_package_prefix, get_packages_with_prefixes
import pytest
from support.rosgraph import NodeProcess, new_domain_id, Probe, wait_for

pytestmark = pytest.mark.integration

EXECUTABLES = [
    ('sim_bridge', 'sim_bridge', 'sim_bridge'),
    ('stereo_perception', 'stereo_perception', 'stereo_perception'),
    ('gaze_controller', 'gaze_controller', 'gaze_controller'),
    ('base_driver', 'base_driver', 'base_driver'),
    ('head_kinematics', 'head_state_publisher', 'head_state_publisher'),
]


@pytest.mark.parametrize('package,executable,node_name', EXECUTABLES)
def test_executable_resolves_through_the_ament_index(package, executable, node_name):
    assert package in get_packages_with_prefixes()
    prefix = Path(get_package_prefix(package))
    assert str(prefix) in os.environ['AMENT_PREFIX_PATH'].split(os.pathsep)
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / package
    assert marker.is_file()
    exe = prefix / 'lib' / package / executable
    assert exe.is_file() and os.access(exe, os.X_OK)
    assert (prefix / 'share' / package / 'package.xml').is_file()
    assert (prefix / 'share' / package / 'config' / f'{node_name}.yaml').is_file()


def started(output, node_name):
    """True once ``output`` holds an INFO line of ``node_name``."""
    return any(line.startswith('[INFO]') and f'[{node_name}]:' in line
               for line in output.splitlines())


@pytest.fixture(scope='module')
def probe_domain():
    domain = new_domain_id()
    probe = Probe(domain, name='executables_probe')
    yield probe, domain
    probe.close()


@pytest.mark.parametrize('package,executable,node_name', EXECUTABLES)
def test_executable_starts_and_exits_cleanly_on_sigint(probe_domain, package, executable,
                                                       node_name):
    probe, domain = probe_domain
    proc = NodeProcess(package, executable, domain)
    try:
        wait_for(lambda: node_name in probe.node.get_node_names() or not proc.alive(), 30.0,
                 f'node {node_name} in the graph')
        # In the graph from its first line of __init__ on; started once it logs what it runs
        # (each node's last step of __init__). A SIGINT before that can land in an import,
        # where Python prints 'Exception ignored ... KeyboardInterrupt' by itself.
        wait_for(lambda: started(proc.output(), node_name) or not proc.alive(), 30.0,
                 f'the start-up line of {node_name}')
        assert proc.alive(), proc.output()
    finally:
        code = proc.stop()
    out = proc.output()
    assert code == 0, out
    assert 'Traceback' not in out, out


BAD_PARAMETERS = [
    ('sim_bridge', 'sim_bridge', 'camera_rate', '-5.0'),
    ('stereo_perception', 'stereo_perception', 'max_reprojection_error', '-1.0'),
    ('gaze_controller', 'gaze_controller', 'target_timeout', '-1.0'),
    ('base_driver', 'base_driver', 'cmd_vel_timeout', '-0.5'),
    ('head_kinematics', 'head_state_publisher', 'max_axis_gap', '-1.0'),
]


@pytest.mark.parametrize('package,executable,parameter,value', BAD_PARAMETERS)
def test_invalid_parameter_stops_the_node_with_a_message_naming_it(package, executable,
                                                                   parameter, value):
    proc = NodeProcess(package, executable, new_domain_id(), params={parameter: value})
    try:
        code = proc.proc.wait(timeout=30.0)
    finally:
        proc.stop()
    out = proc.output()
    assert code != 0, out
    assert parameter in out and value in out, out
    assert 'Traceback' not in out, out
