gaze_controller:
  ros__parameters:
    use_sim_time: true
