# stereo_perception: finds the target in both images and triangulates it with the head joint
# angles interpolated at the images' stamp. Units in brackets; the node refuses values outside
# the ranges given in each parameter's description.
/**/stereo_perception:
  ros__parameters:
    use_sim_time: true
    detector: color_blob            # color_blob (red sphere) | checkerboard
    # color_blob: HSV box; hue_min > hue_max wraps through 0 deg (red).
    hue_min: 340.0                  # [deg]
    hue_max: 20.0                   # [deg]
    saturation_min: 0.5             # [0..1]
    value_min: 0.15                 # [0..1]
    min_area: 6.0                   # [px]
    # checkerboard: inner corners (the printed board has 7 x 5 squares).
    checkerboard_cols: 6
    checkerboard_rows: 4
    checkerboard_subpix_window: 3   # [px] largest cornerSubPix half window
    checkerboard_upscale: 2         # image enlargement before the corner search
    output_frame: base_link
    pair_tolerance: 0.002           # [s] left/right stamps of one pair
    joint_buffer_duration: 2.0      # [s] joint-state history kept
    max_joint_lag: 0.1              # [s] images may wait this long for the joint state after them
    max_joint_gap: 0.1              # [s] largest joint-state interval interpolated across
    max_reprojection_error: 2.0     # [px]
    min_depth: 0.05                 # [m] in front of both cameras
    use_border_detections: false
    joint_offsets: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # [rad] deliberately wrong model when non-zero
    publish_debug_images: false
    reliable_images: false          # true: reliable image subscriptions (reliable publishers only)
    max_stamp_age: 1.0              # [s]
    max_stamp_lead: 0.5             # [s]
    # [px] largest image (width x height) decoded, 1..100000000; larger ones are dropped from
    # their header (image_too_large). 4096 x 3072: above any stereo camera's sensor; the
    # colour blob takes ~70 ms on it, the checkerboard (upscale 2) seconds: lower it for that.
    max_image_pixels: 12582912
    warning_period: 2.0             # [s]
    # The robot's name of each joint in joint_states (as in its URDF), in this order: neck_pan,
    # neck_tilt, left_eye_pan, left_eye_tilt, right_eye_pan, right_eye_tilt, left_wheel,
    # right_wheel (8 distinct names; read only).
    # Other joints are ignored (counted in stereo_perception/status).
    joint_names: [neck_pan, neck_tilt, left_eye_pan, left_eye_tilt, right_eye_pan,
                  right_eye_tilt, left_wheel, right_wheel]
