"""Launch the whole simulated suite: the five nodes, each as its own process.

``ros2 launch sim_bridge sim_suite.launch.py [scenario:=orbit] [strategy:=hierarchy]
[mode:=track] [restart:=false] [namespace:=/robot1] [with_<node>:=true|false]``

The same as the suite's own launcher (``python ros_ws/launcher``), on a ROS 2 Jazzy install:

* every node with its parameter file (``share/<package>/config/<node>.yaml``, installed from
  the repository's ``config/``), its output prefixed with its name (``ros2 launch`` does that);
* ``with_sim_bridge``, ``with_stereo_perception``, ``with_gaze_controller``,
  ``with_base_driver``, ``with_head_state_publisher`` (all ``true``): start any subset, for
  example ``with_sim_bridge:=false`` on the real robot;
* ``namespace`` (default empty: the root namespace): every node runs under it, and so do all
  the suite's topics and services, which are relative; the simulator's clock stays ``/clock``;
  the parameter files in ``config/`` are keyed ``/**/<node>:``, so they apply there too;
* a node that dies is reported with its exit code; with ``restart:=true`` it is restarted,
  otherwise the launch stops everything (Ctrl-C stops everything too: SIGINT, then SIGTERM,
  then SIGKILL).

``scenario`` goes to sim_bridge; ``strategy`` and ``mode`` to gaze_controller (both override
the files; their defaults are the files' defaults).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, RegisterEventHandler
from launch.conditions import IfCondition, UnlessCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

# node name -> (package, executable, parameter overrides from launch arguments)
NODES = {
    'sim_bridge': ('sim_bridge', 'sim_bridge', ['scenario']),
    'stereo_perception': ('stereo_perception', 'stereo_perception', []),
    'gaze_controller': ('gaze_controller', 'gaze_controller', ['strategy', 'mode']),
    'base_driver': ('base_driver', 'base_driver', []),
    'head_state_publisher': ('head_kinematics', 'head_state_publisher', []),
}


def _stop_on_crash(name):
    """An exit handler: a node that died (non-zero exit) stops the whole launch."""
    def handler(event, context):
        if event.returncode == 0:
            return None
        return [LogInfo(msg=f'{name} died (exit code {event.returncode}): stopping the suite'),
                EmitEvent(event=Shutdown(reason=f'{name} died'))]
    return handler


def generate_launch_description():
    """The launch description: the five nodes, crash handling by the ``restart`` argument."""
    actions = [
        DeclareLaunchArgument('scenario', default_value='static',
                              description='sim_bridge scenario: static, orbit, approach, step'),
        DeclareLaunchArgument('strategy', default_value='hierarchy',
                              description='gaze_controller strategy: hierarchy or '
                                          'virtual_mechanism'),
        DeclareLaunchArgument('mode', default_value='track',
                              description='gaze_controller mode: track, approach or idle'),
        DeclareLaunchArgument('restart', default_value='false',
                              description='restart a node that dies instead of stopping all'),
        DeclareLaunchArgument('log_level', default_value='info',
                              description='debug, info, warn, error or fatal'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='ROS namespace of every node (for example /robot1)'),
    ]
    restart = LaunchConfiguration('restart')
    for name, (package, executable, overrides) in NODES.items():
        enabled = f'with_{name}'
        actions.append(DeclareLaunchArgument(enabled, default_value='true',
                                             description=f'start {name}'))
        params_file = os.path.join(get_package_share_directory(package), 'config',
                                   f'{name}.yaml')
        parameters = [params_file]
        if overrides:
            parameters.append({key: LaunchConfiguration(key) for key in overrides})
        node = Node(
            package=package, executable=executable, name=name,
            namespace=LaunchConfiguration('namespace'), parameters=parameters,
            arguments=['--ros-args', '--log-level', LaunchConfiguration('log_level')],
            respawn=restart, respawn_delay=1.0, output='screen', emulate_tty=True,
            condition=IfCondition(LaunchConfiguration(enabled)))
        actions.append(node)
        actions.append(RegisterEventHandler(
            OnProcessExit(target_action=node, on_exit=_stop_on_crash(name)),
            condition=UnlessCondition(restart)))
    return LaunchDescription(actions)
