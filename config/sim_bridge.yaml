# sim_bridge: the PyBullet stand-in for the robot. It IS the clock (publishes `clock`, stamps
# everything with simulated time), so it does not itself run on simulated time.
sim_bridge:
  ros__parameters:
    use_sim_time: false
    scenario: static            # static | orbit | approach | step (settable at run time)
    target_type: sphere         # sphere | checkerboard
    physics_rate: 240.0         # Hz of simulated time
    camera_rate: 30.0           # Hz, stereo pairs
    joint_state_rate: 120.0     # Hz (a multiple of camera_rate: a joint state at every image)
    clock_rate: 120.0           # Hz
    real_time_factor: 1.0
    stats_period: 5.0           # s (wall) between stats logs / sim/stats
    wheel_target_window: 100.0  # rad; wheel targets further from the wheel angle are refused
    orbit_lead_in: 2.0          # s the orbit target waits at its start point
    step_distance: 1.5          # m
    step_jump_min: 0.2617993877991494   # 15 deg
    step_jump_max: 0.6981317007977318   # 40 deg
    step_period: 3.0            # s
    step_max_angle: 0.6981317007977318  # 40 deg from straight ahead
    step_seed: 0
