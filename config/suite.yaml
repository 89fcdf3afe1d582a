# The nodes of the suite, in start order, as the launcher (python ros_ws/launcher) and the demo
# start them. Each node runs `<prefix>/lib/<package>/<executable>` (the ament index, as
# `ros2 run` does) with config/<node>.yaml as its parameter file unless `params_file` says
# otherwise. Optional per node: `params` ({name: value}, like -p) and `remaps` ({from: to}).
nodes:
  sim_bridge:
    package: sim_bridge
    executable: sim_bridge
  stereo_perception:
    package: stereo_perception
    executable: stereo_perception
  gaze_controller:
    package: gaze_controller
    executable: gaze_controller
  base_driver:
    package: base_driver
    executable: base_driver
  head_state_publisher:
    package: head_kinematics
    executable: head_state_publisher
