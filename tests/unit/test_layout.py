"""The repository keeps the project's fixed layout and standard ament_python packages."""

import configparser
from pathlib import Path
import re
import subprocess

from catkin_pkg.package import parse_package
import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGES = {
    'head_kinematics': ['head_state_publisher'],
    'stereo_perception': ['stereo_perception'],
    'gaze_controller': ['gaze_controller'],
    'base_driver': ['base_driver'],
    'sim_bridge': ['sim_bridge'],
}
TOP_LEVEL = {'ros_ws', 'src', 'config', 'tests', 'bench', 'docs', 'README.md', '.ci'}


def tracked_top_level():
    out = subprocess.run(['git', 'ls-files'], cwd=REPO, capture_output=True, text=True)
    if out.returncode != 0 or not out.stdout:
        pytest.skip('not a git checkout')
    return {line.split('/')[0] for line in out.stdout.splitlines()}


def test_top_level_is_exactly_the_fixed_layout():
    names = tracked_top_level() - {'.gitignore'}
    assert names == TOP_LEVEL


def test_workspace_builds_the_packages_in_src():
    # colcon build in ros_ws finds the packages through ros_ws/src -> ../src.
    link = REPO / 'ros_ws' / 'src'
    assert link.is_symlink() and link.resolve() == (REPO / 'src').resolve()


@pytest.mark.parametrize('package', sorted(PACKAGES))
def test_package_is_a_standard_ament_python_package(package):
    root = REPO / 'src' / package
    manifest = parse_package(root / 'package.xml')  # catkin_pkg validates e-mails and format
    assert manifest.package_format == 3
    assert manifest.name == package
    assert manifest.get_build_type() == 'ament_python'
    assert manifest.maintainers and all(m.email for m in manifest.maintainers)
    assert (root / 'resource' / package).is_file()
    assert (root / package / '__init__.py').is_file()
    cfg = configparser.ConfigParser()
    cfg.read(root / 'setup.cfg')
    assert cfg['develop']['script_dir'] == f'$base/lib/{package}'
    assert cfg['install']['install_scripts'] == f'$base/lib/{package}'
    setup_py = (root / 'setup.py').read_text()
    for exe in PACKAGES[package]:
        match = re.search(rf"'{exe} = ([\w.]+):(\w+)'", setup_py)
        assert match, f'console script {exe} missing from {package}/setup.py'
        module = root / (match.group(1).replace('.', '/') + '.py')
        assert module.is_file(), f'{module} missing'
        assert f'def {match.group(2)}(' in module.read_text()
    assert "'share/ament_index/resource_index/packages'" in setup_py


@pytest.mark.parametrize('node', ['head_state_publisher', 'stereo_perception', 'gaze_controller',
                                  'base_driver', 'sim_bridge'])
def test_every_node_has_a_parameter_file(node):
    import yaml
    data = yaml.safe_load((REPO / 'config' / f'{node}.yaml').read_text())
    # Keyed for the node in any namespace (a plain '<node>:' is only the root namespace's).
    assert list(data) == [f'/**/{node}']
    assert 'ros__parameters' in data[f'/**/{node}']
