"""Launch ``head_state_publisher`` alone: camera poses and fixation point.

``ros2 launch head_kinematics head_state_publisher.launch.py``

The node gets its parameter file (installed from the repository's
``config/head_state_publisher.yaml``).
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
    """The launch description: one ``head_state_publisher`` node."""
    share = get_package_share_directory('head_kinematics')
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file',
            default_value=os.path.join(share, 'config', 'head_state_publisher.yaml'),
            description='parameter file of the node'),
        DeclareLaunchArgument('namespace', default_value='', description='ROS namespace'),
        DeclareLaunchArgument('log_level', default_value='info',
                              description='debug, info, warn, error or fatal'),
        DeclareLaunchArgument('respawn', default_value='false',
                              description='restart the node when it dies'),
        Node(
            package='head_kinematics', executable='head_state_publisher',
            name='head_state_publisher',
            namespace=LaunchConfiguration('namespace'),
            parameters=[LaunchConfiguration('params_file')],
            arguments=['--ros-args', '--log-level', LaunchConfiguration('log_level')],
            respawn=LaunchConfiguration('respawn'), respawn_delay=1.0,
            output='screen', emulate_tty=True),
    ])
