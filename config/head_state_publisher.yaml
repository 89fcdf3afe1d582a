/**/head_state_publisher:
  ros__parameters:
    use_sim_time: true
    # Frame of the published camera poses and fixation point (the robot base frame).
    frame_id: base_link
    # m; nearly parallel optical axes meeting farther than this give no fixation point
    # (one 0.072 deg vergence step at 0.3 m baseline already puts it ~240 m away).
    max_fixation_distance: 100.0
    # m; skew axes (unequal eye tilts) that miss each other by more give no fixation point.
    max_axis_gap: 0.1
    # s; joint states older than this by the node clock are dropped (0 disables).
    max_stamp_age: 5.0
    # s; joint states stamped further ahead of the node clock are dropped.
    max_stamp_future: 0.5
    # The robot's name of each joint in joint_states (as in its URDF), in this order: neck_pan,
    # neck_tilt, left_eye_pan, left_eye_tilt, right_eye_pan, right_eye_tilt, left_wheel,
    # right_wheel (8 distinct names; read only).
    # Other joints are ignored (logged once per name).
    joint_names: [neck_pan, neck_tilt, left_eye_pan, left_eye_tilt, right_eye_pan,
                  right_eye_tilt, left_wheel, right_wheel]
