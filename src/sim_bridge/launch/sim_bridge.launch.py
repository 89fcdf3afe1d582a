"""Launch ``sim_bridge`` alone: the PyBullet stand-in for the robot.

``ros2 launch sim_bridge sim_bridge.launch.py scenario:=...``

The node gets its parameter file (installed from the repository's ``config/sim_bridge.yaml``).
Arguments:

* ``params_file``: another parameter file;
* ``namespace`` (default empty: the root namespace): the node and all its topics and
  services, which are relative, go under it (the simulator's clock stays ``/clock``);
  the parameter files in ``config/`` are keyed ``/**/<node>:``, so they apply in any namespace;
* ``log_level``;
* ``respawn`` (``false``): restart the node when it dies.
* ``scenario`` (default ``static``): static, orbit, approach or step (docs/robot.md); overrides
  the file.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """The launch description: one ``sim_bridge`` node."""
    share = get_package_share_directory('sim_bridge')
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
                              description='static, orbit, approach or step (docs/robot.md)'),
        Node(
            package='sim_bridge', executable='sim_bridge', name='sim_bridge',
            namespace=LaunchConfiguration('namespace'),
            parameters=[
                LaunchConfiguration('params_file'),
                {'scenario': LaunchConfiguration('scenario')}],
            arguments=['--ros-args', '--log-level', LaunchConfiguration('log_level')],
            respawn=LaunchConfiguration('respawn'), respawn_delay=1.0,
            output='screen', emulate_tty=True),
    ])
