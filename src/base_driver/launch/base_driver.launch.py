"""Launch ``base_driver`` alone: base goals and cmd_vel to the wheels.

``ros2 launch base_driver base_driver.launch.py``

The node gets its parameter file (installed from the repository's ``config/base_driver.yaml``).
Arguments:

* ``params_file``: another parameter file;
* ``namespace`` (default empty: the root namespace): the node and all its topics and
  services, which are relative, go under it (the simulator's clock stays ``/clock``);
  the parameter files in ``config/`` are keyed ``/**/<node>:``, so they apply in any namespace;
* ``log_level``;
* ``respawn`` (``false``): restart the node when it dies.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """The launch description: one ``base_driver`` node."""
    share = get_package_share_directory('base_driver')
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file', default_value=os.path.join(share, 'config', 'base_driver.yaml'),
            description='parameter file of the node'),
        DeclareLaunchArgument('namespace', default_value='', description='ROS namespace'),
        DeclareLaunchArgument('log_level', default_value='info',
                              description='debug, info, warn, error or fatal'),
        DeclareLaunchArgument('respawn', default_value='false',
                              description='restart the node when it dies'),
        Node(
            package='base_driver', executable='base_driver', name='base_driver',
            namespace=LaunchConfiguration('namespace'),
            parameters=[LaunchConfiguration('params_file')],
            arguments=['--ros-args', '--log-level', LaunchConfiguration('log_level')],
            respawn=LaunchConfiguration('respawn'), respawn_delay=1.0,
            output='screen', emulate_tty=True),
    ])
