# sim_bridge: the PyBullet stand-in for the robot. It IS the clock (publishes `/clock`, stamps
# everything with simulated time), so it does not itself run on simulated time. Its command
# topics act as Jazzy joint_trajectory_controllers (head_controller, wheel_controller) and its
# joint_states as joint_state_broadcasters publish them.
/**/sim_bridge:
  ros__parameters:
    use_sim_time: false
    scenario: static            # static | orbit | approach | step (settable at run time)
    target_type: sphere         # sphere | checkerboard
    physics_rate: 240.0         # Hz of simulated time
    camera_rate: 30.0           # Hz, stereo pairs
    # Joint states as a real robot publishes them: one broadcaster for every joint (single) or
    # one for the head and one for the wheels (split); steppers report no velocity (NaN),
    # no joint reports effort (NaN). extra_joints adds joints the suite does not use.
    joint_state_layout: single  # single | split
    joint_state_rate: 120.0     # Hz, all joints or the head (a multiple of camera_rate)
    wheel_joint_state_rate: 50.0  # Hz, the wheels' broadcaster with split
    report_stepper_velocity: false
    joint_names: [neck_pan, neck_tilt, left_eye_pan, left_eye_tilt, right_eye_pan,
                  right_eye_tilt, left_wheel, right_wheel]
    controller_rate: 120.0      # Hz, the controller manager's update rate
    # The two joint_trajectory_controllers, with Jazzy's defaults.
    head_controller:
      allow_partial_joints_goal: false
      allow_nonzero_velocity_at_trajectory_end: false
      interpolate_from_desired_state: false
      allow_integration_in_goal_trajectories: false
      cmd_timeout: 0.0   # s, 0: off
    wheel_controller:
      allow_partial_joints_goal: false
      allow_nonzero_velocity_at_trajectory_end: false
      interpolate_from_desired_state: false
      allow_integration_in_goal_trajectories: false
      cmd_timeout: 0.0  # s, 0: off
    clock_rate: 120.0           # Hz
    real_time_factor: 1.0
    stats_period: 5.0           # s (wall) between stats logs / sim/stats
    wheel_target_window: 100.0  # rad; wheel points further from the wheel angle are refused
    orbit_lead_in: 2.0          # s the orbit target waits at its start point
    step_distance: 1.5          # m
    step_jump_min: 0.2617993877991494   # 15 deg
    step_jump_max: 0.6981317007977318   # 40 deg
    step_period: 3.0            # s
    step_max_angle: 0.6981317007977318  # 40 deg from straight ahead
    step_seed: 0
