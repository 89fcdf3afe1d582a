"""Launch ``sim_bridge`` alone: the PyBullet stand-in for the robot.

``ros2 launch sim_bridge sim_bridge.launch.py scenario:=...``

The node gets its parameter file (installed from the repository's ``config/sim_bridge.yaml``).
Arguments:

* ``params_file``: another parameter file;
* ``namespace`` (default empty: the root namespace): the node and all its topics and
  services, which are relative, go under it (the simulator's clock stays ``/clock``);
  the parameter file applies in any namespace (:class:`ParamsForAnyNamespace`);
* ``log_level``;
* ``respawn`` (``false``): restart the node when it dies.
* ``scenario`` (default ``static``): static, orbit, approach or step (robot.md); overrides
  the file.
"""

import os
from pathlib import Path
import re
import tempfile

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitution import Substitution
from launch.substitutions import LaunchConfiguration
from launch.utilities import normalize_to_list_of_substitutions, perform_substitutions
from launch_ros.actions import Node


class ParamsForAnyNamespace(Substitution):
    """The parameter file with the node's section keyed ``/**/<node>:`` (a temporary copy).

    ROS matches a parameter file's keys against the node's full name: ``<node>:`` applies to
    ``/<node>`` only, so under ``namespace:=/robot1`` the node would start without its file.
    ``/**/<node>:`` matches the node in any namespace, the root included.
    """

    def __init__(self, params_file, node):
        super().__init__()
        self._params_file = normalize_to_list_of_substitutions(params_file)
        self._node = node

    def describe(self):
        return f'ParamsForAnyNamespace({self._node!r})'

    def perform(self, context):
        path = perform_substitutions(context, self._params_file)
        text = Path(path).read_text(encoding='utf-8')
        keyed = re.sub(rf'^{self._node}([ \t]*):', rf'/**/{self._node}\1:', text, flags=re.M)
        if keyed == text:
            return path
        with tempfile.NamedTemporaryFile('w', prefix=f'{self._node}_params_', suffix='.yaml',
                                         delete=False) as out:
            out.write(keyed)
        return out.name


def generate_launch_description():
    """The launch description: one ``sim_bridge`` node."""
    share = get_package_share_directory('sim_bridge')
    params_file = ParamsForAnyNamespace(LaunchConfiguration('params_file'), 'sim_bridge')
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file', default_value=os.path.join(share, 'config', 'sim_bridge.yaml'),
            description='parameter file of the node'),
        DeclareLaunchArgument('namespace', default_value='', description='ROS namespace'),
        DeclareLaunchArgument('log_level', default_value='info',
                              description='debug, info, warn, error or fatal'),
        DeclareLaunchArgument('respawn', default_value='false',
                              description='restart the node when it dies'),
        DeclareLaunchArgument('scenario', default_value='static',
                              description='static, orbit, approach or step (robot.md)'),
        Node(
            package='sim_bridge', executable='sim_bridge', name='sim_bridge',
            namespace=LaunchConfiguration('namespace'),
            parameters=[
                params_file,
                {'scenario': LaunchConfiguration('scenario')}],
            arguments=['--ros-args', '--log-level', LaunchConfiguration('log_level')],
            respawn=LaunchConfiguration('respawn'), respawn_delay=1.0,
            output='screen', emulate_tty=True),
    ])
