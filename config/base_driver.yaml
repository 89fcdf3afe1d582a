base_driver:
  ros__parameters:
    use_sim_time: true
