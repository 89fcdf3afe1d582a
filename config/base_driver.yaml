# base_driver: base goals and cmd_vel to wheel trajectories (absolute angles, each message
# running on to a stop); wheel joint_states to odom.
# Wheel geometry and servo limits come from config/robot.yaml (never repeated here); the speed
# and acceleration limits below must fit them (the node refuses to start otherwise).
# max_linear_velocity defaults to what the wheels allow (0.9975 m/s on the reference robot) and
# stop_deceleration to 90 % of their ramp (3.375 of 3.75 m/s^2 at the rim: a stop from 0.5 m/s
# takes 0.15 s, 3.7 cm; the rest is the wheel servo's to correct its tracking with). Set them
# here only to go below that.
/**/base_driver:
  ros__parameters:
    use_sim_time: true
    base_frame: base_link         # goals must be stamped in it; odom's child frame
    odom_frame: odom
    use_stamped_cmd_vel: true     # cmd_vel is geometry_msgs/TwistStamped (as Jazzy's
                                  # diff_drive_controller); false: geometry_msgs/Twist
    command_rate: 50.0            # Hz, wheel_controller/joint_trajectory set-points
    linear_acceleration: 1.0      # m/s^2, goals and cmd_vel
    max_yaw_rate: 1.5             # rad/s (86 deg/s)
    yaw_acceleration: 2.5         # rad/s^2; with linear_acceleration at most the wheel limit
    cmd_vel_timeout: 0.5          # s: the longest a cmd_vel is obeyed
    stop_by_cmd_vel_timeout: true  # at rest by then (braking starts speed/stop_deceleration
                                  # before it); false: braking starts at the timeout
    joint_state_timeout: 0.5      # s; older joint_states: the base stops (watchdog)
    max_goal_distance: 5.0        # m
    goal_max_age: 1.0             # s; older goal stamps are refused
    max_future_stamp: 0.1         # s
    goal_yaw_deadband: 0.002      # rad; smaller goal changes are ignored (no chatter)
    goal_distance_deadband: 0.002  # m
    goal_lateral_tolerance: 0.01  # m; largest |y|, |z| of a goal position
    goal_tilt_tolerance: 0.01     # rad; largest tilt of a goal orientation off z
    quaternion_norm_tolerance: 0.001
    goal_rate_window: 0.3         # s of resent turn goals fitted to follow a moving heading
    goal_rate_tolerance: 0.005    # rad RMS scatter allowed about that line
    goal_stream_timeout: 0.3      # s without a goal: tracking ends, the base brakes
    max_following_error: 0.15     # rad, commanded minus measured wheel angle: beyond it the
                                  # plan restarts from the measured wheels (warned)
    odom_wheel_variance: 0.0001   # m^2 per metre a wheel rolls (1 cm over 1 m)
    odom_wheel_velocity_stddev: 0.05  # rad/s
    # The robot's name of each joint in joint_states (as in its URDF), in this order: neck_pan,
    # neck_tilt, left_eye_pan, left_eye_tilt, right_eye_pan, right_eye_tilt, left_wheel,
    # right_wheel (8 distinct names; read only).
    # Other joints are ignored (logged once per name).
    joint_names: [neck_pan, neck_tilt, left_eye_pan, left_eye_tilt, right_eye_pan,
                  right_eye_tilt, left_wheel, right_wheel]
