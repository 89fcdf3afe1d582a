# ros2_control on the real head and base (ROS 2 Jazzy): the controller manager, one
# joint_state_broadcaster and a joint_trajectory_controller per group of joints. The hardware and
# each joint's interfaces are in the <ros2_control> block of config/robot.urdf (generated from
# config/robot.yaml; mock_components/GenericSystem unless generated with --hardware-plugin).
#
# Start it (README, "Driving a real head"; the single quotes make the URDF one YAML string):
#   ros2 run robot_state_publisher robot_state_publisher \
#     --ros-args -p robot_description:="'$(cat config/robot.urdf)'"
#   ros2 run controller_manager ros2_control_node --ros-args --params-file config/controllers.yaml
#   ros2 run controller_manager spawner joint_state_broadcaster head_controller wheel_controller
#
# Which of our nodes talk to which controller. The controllers' topics are relative to the
# controller manager's namespace, as ours are, and the controller names are the first part of
# our command topics, so nothing needs a remap (also under a namespace: -r __ns:=/robot1 for
# all of them):
#   joint_state_broadcaster  publishes   joint_states (all 8 joints) -> stereo_perception,
#                                        gaze_controller, base_driver, head_state_publisher
#   head_controller          subscribes  head_controller/joint_trajectory  <- gaze_controller
#   wheel_controller         subscribes  wheel_controller/joint_trajectory <- base_driver
#
# Every parameter not set here keeps its Jazzy default, and the suite's messages are valid under
# those defaults:
#   * allow_partial_joints_goal false: gaze_controller names all six head joints, base_driver
#     both wheels;
#   * allow_nonzero_velocity_at_trajectory_end false: a head command is one point of positions;
#     a wheel trajectory runs on to a stop, its last point at rest (so if base_driver dies the
#     base stops where the last message ends);
#   * header.stamp: head commands are stamped zero (start at arrival) with a time_from_start the
#     steppers can achieve; a wheel trajectory ends well after it arrives (its braking tail),
#     so none ends in the past;
#   * interpolate_from_desired_state false, cmd_timeout 0, allow_integration_in_goal_trajectories
#     false, open_loop_control false, interpolation_method splines, constraints.* 0 (not
#     checked);
#   * joint_state_broadcaster: every joint with a state interface, frame_id base_link, at
#     update_rate. The steppers report position only, so the head joints' velocities in
#     joint_states are NaN; our subscribers take NaN as "not measured".
# The wheels are continuous joints in the URDF, so the wheel controller wraps their angles
# (shortest way from the measured angle to a trajectory's first point); base_driver's absolute
# wheel angles are within a fraction of a turn of the measured ones, where that changes nothing.
#
# The keys are /**/<node> rather than <node>: ROS matches a parameter file's keys against the
# node's full name, and /**/ also matches the nodes under a namespace.

/**/controller_manager:
  ros__parameters:
    # Hz: the controllers' update rate and so the joint_states rate. This is Jazzy's default,
    # written out because our nodes depend on it: the joint buffers interpolate the angles at
    # each image's stamp and base_driver integrates odometry from these readings (the
    # simulator stands in with 120 Hz).
    update_rate: 100

    joint_state_broadcaster:
      type: joint_state_broadcaster/JointStateBroadcaster

    head_controller:
      type: joint_trajectory_controller/JointTrajectoryController

    wheel_controller:
      type: joint_trajectory_controller/JointTrajectoryController

/**/head_controller:
  ros__parameters:
    # The six steppers (the kinematics' order; a message may name them in any order).
    joints:
      - neck_pan
      - neck_tilt
      - left_eye_pan
      - left_eye_tilt
      - right_eye_pan
      - right_eye_tilt
    # Required (no default): steppers take position set-points and report position only, so
    # each new command is interpolated from the measured angles with zero initial velocity.
    command_interfaces:
      - position
    state_interfaces:
      - position

/**/wheel_controller:
  ros__parameters:
    joints:
      - left_wheel
      - right_wheel
    # Required (no default): the wheel servos take absolute angle set-points (rad) and report
    # angle and rate, so a new trajectory starts from the measured rates (cubic, with
    # base_driver's rates as the points' velocities) instead of from rest.
    command_interfaces:
      - position
    state_interfaces:
      - position
      - velocity
