# gaze_controller: desired eye / head / base pose per target point and the commands realising
# it. Units in brackets; the node refuses values outside the ranges of each parameter's
# description (`ros2 param describe`). mode, strategy, eye_policy and the thresholds can be
# changed at run time.
/**/gaze_controller:
  ros__parameters:
    use_sim_time: true
    mode: track                      # track | approach | idle
    strategy: hierarchy              # hierarchy (paper 002) | virtual_mechanism (paper 001)
    eye_policy: symmetric            # symmetric (optimal observation pose) | verge
    base_frame: base_link            # frame of target/point (read only)
    status_rate: 10.0                # [Hz] loss check and status while no target arrives
    search_rate: 30.0                # [Hz] search set-points of the eyes (read only)
    # The robot's name of each joint in joint_states (as in its URDF), in this order: neck_pan,
    # neck_tilt, left_eye_pan, left_eye_tilt, right_eye_pan, right_eye_tilt, left_wheel,
    # right_wheel (8 distinct names; read only).
    # Other joints are ignored (counted in gaze/status).
    joint_names: [neck_pan, neck_tilt, left_eye_pan, left_eye_tilt, right_eye_pan,
                  right_eye_tilt, left_wheel, right_wheel]
    # Strategy independent.
    target_timeout: 1.0              # [s] no target point: base stops, head holds
    approach_distance: 0.6           # [m] approach stops with the target this far ahead
    actuation_lead: 0.05             # [s] commands solved for the target this long after now
    head_command_min_time: 0.02      # [s] shortest time_from_start of a head command
    velocity_window: 0.3             # [s] target velocity fit
    velocity_deadband: 0.03          # [m/s] slower targets count as still
    max_target_speed: 2.0            # [m/s] velocity estimate clamp
    jump_distance: 0.15              # [m] a point this far from its prediction restarts the fit
    single_camera_delay: 0.2         # [s] pixels of one camera steer the eyes after this
    single_camera_gain: 0.8          # [-] look-and-move fraction per pixel
    prediction_gap: 0.06             # [s] late points: cycles on the predicted target
    max_stamp_age: 1.0               # [s] older points / pixels / joint states are dropped
    max_stamp_future: 0.1            # [s] points / pixels / joint states further ahead dropped
    # Search while the target is lost, escalating eyes -> head -> base (each stage runs its
    # pattern once, then the next; after search_max_stage it starts over), every stage toward
    # where the target was last seen first (left / right, down / up; left and down at start-up).
    # eyes: the neck and the base hold, the eyes visit the centre, then the corners (+-a pan,
    #   +-t tilt) around it; the five views tile +-(a + 29.7 deg) x +-(t + 23.2 deg) when
    #   a < 59 deg and t < 46 deg.
    # head: the neck to each side (+-P, eyes +-a) and up and down (+-T, eyes +-t): the views
    #   reach +-(P + a + 29.7 deg) and +-(T + t + 23.2 deg).
    # base: neck and eyes toward the turn's side, level; the base turns on the spot in steps
    #   (one base_driver/goal each, at its max_yaw_rate), resting search_dwell after each, for
    #   one full turn (in the next rounds with the head tilted as at the head stage's upper
    #   and lower points, first toward where the target was last seen, then the other way).
    # The first pixel of either camera ends the search (a turning base gets a stop goal).
    search: true                     # false: the head and the base hold
    search_max_stage: base           # eyes | head | base: the highest stage
    search_delay: 0.5                # [s] after the loss, and this long without point or pixel
    search_pan_amplitude: 0.6        # [rad] a: 34 deg (eye pan range 45 deg; view +-29.7 deg)
    search_tilt_amplitude: 0.35      # [rad] t: 20 deg (eye tilt range 45 deg; view +-23.2 deg)
    search_dwell: 0.2                # [s] rest at each point and after each base step
    search_speed: 2.5                # [rad/s] 143 deg/s eye set-point speed (eye max 200 deg/s)
    search_head_pan_amplitude: 0.5235987755982988    # [rad] P: 30 deg (neck pan range)
    search_head_tilt_amplitude: 0.5235987755982988   # [rad] T: 30 deg (neck tilt range)
    search_head_speed: 0.7           # [rad/s] 40 deg/s neck set-point speed (neck max 43 deg/s)
    search_base_step: 2.967          # [rad] 170 deg per step: 170, 170, 20 deg a full turn
    # Strategy hierarchy (paper 002, docs/gaze_math.md A). Each working limit must not exceed its
    # trigger (refused at start-up and at run time: the head would turn away from the target).
    hierarchy:
      gamma_p_max: 0.5235987755982988          # [rad] 30 deg head-to-target pan trigger
      gamma_t_max: 0.3490658503988659          # [rad] 20 deg head-to-target tilt trigger
      eye_pan_working_limit: 0.4363323129985824   # [rad] 25 deg
      eye_tilt_working_limit: 0.2617993877991494  # [rad] 15 deg
      level_hysteresis: 0.05235987755982988    # [rad] 3 deg
      head_pan_max: 0.5235987755982988         # [rad] 30 deg (neck pan range)
      head_tilt_max: 0.5235987755982988        # [rad] 30 deg (neck tilt range)
      base_turn_gate: 0.008726646259971648     # [rad] 0.5 deg: base turns only at the pan limit
      base_deadband: 0.008726646259971648      # [rad] 0.5 deg excess before the base starts
      base_release: 0.03490658503988659        # [rad] 2 deg: base eases off before stopping
      base_gain: 1.5                           # [1/s] base yaw rate per rad of excess
      base_max_rate: 1.5                       # [rad/s] <= base_driver max_yaw_rate
      base_acceleration: 2.5                   # [rad/s^2] base_driver yaw_acceleration
      base_goal_horizon: 0.02                  # [s] a base goal cruises this long
      base_max_lead: 0.2                       # [rad] turning reference at most this far ahead
      face_tolerance: 0.017453292519943295     # [rad] 1 deg: approach drives once facing
      approach_max_yaw: 0.3490658503988659     # [rad] 20 deg per goal while turning (0: none)
      approach_stop_tolerance: 0.01            # [m]
      approach_max_forward: 2.0                # [m] per goal; a farther target: goals renewed
      eye_head_lead: 0.05                      # [s] eyes solved for the neck this far ahead
    # Strategy virtual_mechanism (paper 001, docs/gaze_math.md B): both eyes' virtual links on the
    # target, weighted pseudo-inverse over the branching tree, a secondary task in the null
    # space. Target prediction and velocity come from the shared parameters above.
    virtual_mechanism:
      include_base: true               # base yaw is a (costly) joint of the tree
      # W diagonal: [base_yaw, neck_pan, neck_tilt, left_eye_pan, left_eye_tilt, left_length,
      #              right_eye_pan, right_eye_tilt, right_length]; larger moves less.
      weights: [10.0, 0.5, 0.5, 0.05, 0.05, 1.0e-05, 0.05, 0.05, 1.0e-05]
      gain: 5.0                        # [1/s] K_p of the tip error
      null_space: posture              # posture | joint_limits | nod | none
      null_gain: 1.0                   # [1/s] K_n
      posture: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # [rad] q_0, HEAD_JOINTS order
      limit_margin: 0.2                # [-] joint_limits: end zone, fraction of the range
      nod_amplitude: 0.1               # [rad] nod: neck tilt A sin(2 pi f t)
      nod_frequency: 0.25              # [Hz]
      base_follow_gain: 1.0            # [1/s] posture / joint_limits: base turns to face target
      base_follow_deadzone: 0.2617993877991494  # [rad] 15 deg of azimuth left to the head
      project_null_space: true         # false: null-space rates unprojected (disturb gaze)
      singular_threshold: 0.05         # [-] damping below this fraction of the nominal sigma
      max_damping: 0.05                # [-] lambda at a singularity, fraction of nominal sigma
      min_length: 0.1                  # [m] virtual link bounds
      max_length: 20.0                 # [m]
      velocity_scale: 0.95             # [-] fraction of each joint's max speed commanded
      max_base_rate: 1.0               # [rad/s]
      max_base_lead: 0.5               # [rad] base goal ahead of the measured heading
      base_yaw_acceleration: 2.5       # [rad/s^2] base_driver's yaw_acceleration
      base_min_rate: 0.01              # [rad/s] slower: the base holds, the eyes take its share
      face_tolerance: 0.017453292519943295   # [rad] 1 deg: approach drives once facing
      approach_max_yaw: 0.3490658503988659   # [rad] 20 deg per goal while turning (0: none)
      approach_stop_tolerance: 0.01          # [m]
      approach_max_forward: 2.0              # [m] per goal; a farther target: goals renewed
      resync_threshold: 0.15           # [rad] command lead over the measured joints
      joint_offsets: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # [rad] deliberate model error (control)
