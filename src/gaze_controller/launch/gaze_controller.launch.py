"""Launch ``gaze_controller`` alone: eye / head / base pose and the commands.

``ros2 launch gaze_controller gaze_controller.launch.py strategy:=... mode:=...``

The node gets its parameter file (installed from the repository's ``config/gaze_controller.yaml``).
Arguments:

* ``params_file``: another parameter file;
* ``namespace`` (default empty: the root namespace): the node and all its topics and
  services, which are relative, go under it (the simulator's clock stays ``/clock``);
  the parameter files in ``config/`` are keyed ``/**/<node>:``, so they apply in any namespace;
* ``log_level``;
* ``respawn`` (``false``): restart the node when it dies.
* ``strategy`` (default ``hierarchy``): hierarchy (paper 002) or virtual_mechanism
  (overrides the file).
* ``mode`` (default ``track``): track, approach or idle (overrides the file).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """The launch description: one ``gaze_controller`` node."""
    share = get_package_share_directory('gaze_controller')
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file', default_value=os.path.join(share, 'config', 'gaze_controller.yaml'),
            description='parameter file of the node'),
        DeclareLaunchArgument('namespace', default_value='', description='ROS namespace'),
        DeclareLaunchArgument('log_level', default_value='info',
                              description='debug, info, warn, error or fatal'),
        DeclareLaunchArgument('respawn', default_value='false',
                              description='restart the node when it dies'),
        DeclareLaunchArgument('strategy', default_value='hierarchy',
                              description='hierarchy (paper 002) or virtual_mechanism'),
        DeclareLaunchArgument('mode', default_value='track',
                              description='track, approach or idle'),
        Node(
            package='gaze_controller', executable='gaze_controller', name='gaze_controller',
            namespace=LaunchConfiguration('namespace'),
            parameters=[
                LaunchConfiguration('params_file'),
                {'strategy': LaunchConfiguration('strategy'),
                 'mode': LaunchConfiguration('mode')}],
            arguments=['--ros-args', '--log-level', LaunchConfiguration('log_level')],
            respawn=LaunchConfiguration('respawn'), respawn_delay=1.0,
            output='screen', emulate_tty=True),
    ])
