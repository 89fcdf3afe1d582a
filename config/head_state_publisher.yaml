head_state_publisher:
  ros__parameters:
    use_sim_time: true
