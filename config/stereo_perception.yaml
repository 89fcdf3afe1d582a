stereo_perception:
  ros__parameters:
    use_sim_time: true
