# The reference robot: the single description that the simulator (sim_bridge, through the URDF
# generated from it) and the kinematics (head_kinematics) both read. SI units and radians
# (REP-103); degrees appear only in the comments. Tune the robot here and nowhere else.
#
# Joint origins are given in the parent link's frame (x forward, y left, z up), as in URDF.
# `config/robot.urdf` is generated from this file (`python3 -m head_kinematics.description`);
# a test keeps the two in step.

name: active_vision_head

base:
  wheel_separation: 0.40        # D_r, m, between the wheel contact points
  wheel_diameter: 0.15          # d_w, m
  wheel_max_velocity: 13.3      # rad/s (1.0 m/s at the rim)
  # Wheel servo ramp: 50 rad/s^2 (3.75 m/s^2 at the rim), a little below what the tyres can
  # transmit. Braking, the front caster takes the pitching moment and the wheels unload: with
  # mu = 1.2 (sim tyre on floor), the centre of mass h = 0.313 m up (25.7 kg) and the casters
  # c = 0.20 m from the axle they skid above mu g / (1 + mu h / c) = 4.09 m/s^2, ~4.0 with
  # the head tilted down (the simulated base skids at 53.3 rad/s^2 then); the base would tip
  # over a caster only at g c / h = 6.3 m/s^2.
  wheel_max_acceleration: 50.0  # rad/s^2
  max_linear_velocity: 1.0      # m/s
  body_size: [0.50, 0.36, 0.20]  # m, box of the chassis (x, y, z)
  body_height: 0.10             # m, bottom of the chassis above the floor
  body_mass: 20.0               # kg
  wheel_mass: 1.0               # kg
  wheel_width: 0.04             # m
  caster_radius: 0.03           # m, passive ball casters front and back
  caster_offset: 0.20           # m, caster distance from the wheel axle along x
  column_radius: 0.03           # m, the neck column (visual and collision)

# Six head joints, all stepper driven. max_acceleration is this project's choice (docs/robot.md
# leaves it open): 2000 deg/s^2 for the eyes, 200 deg/s^2 for the neck.
joints:
  neck_pan:
    parent: base_link
    child: neck_pan_link
    xyz: [0.0, 0.0, 1.05]        # neck centre, 1.05 m above base_link
    axis: [0.0, 0.0, 1.0]        # vertical; positive turns left
    lower: -0.5235987755982988   # -30 deg
    upper: 0.5235987755982988    # +30 deg
    max_velocity: 0.7539822368615503    # 43.2 deg/s (0.6 kpps at 0.072 deg/step)
    max_acceleration: 3.490658503988659  # 200 deg/s^2
    step: 0.0012566370614359172  # 0.072 deg
    mass: 1.5
  neck_tilt:
    parent: neck_pan_link
    child: neck_tilt_link
    xyz: [0.0, 0.0, 0.0]         # tilt axis intersects the pan axis at the neck centre
    axis: [0.0, 1.0, 0.0]        # left-right; positive looks down
    lower: -0.5235987755982988   # -30 deg
    upper: 0.5235987755982988    # +30 deg
    max_velocity: 0.7539822368615503    # 43.2 deg/s
    max_acceleration: 3.490658503988659  # 200 deg/s^2
    step: 0.0012566370614359172  # 0.072 deg
    mass: 1.0
  left_eye_pan:
    parent: neck_tilt_link
    child: left_eye_pan_link
    xyz: [0.0, 0.150, 0.200]     # d_x = 0.150 m to the left, d_y = 0.200 m above the neck centre
    axis: [0.0, 0.0, 1.0]
    lower: -0.7853981633974483   # -45 deg
    upper: 0.7853981633974483    # +45 deg
    max_velocity: 3.490658503988659     # 200 deg/s
    max_acceleration: 34.90658503988659  # 2000 deg/s^2
    step: 0.0012566370614359172  # 0.072 deg
    mass: 0.3
  left_eye_tilt:
    parent: left_eye_pan_link
    child: left_eye_tilt_link
    xyz: [0.0, 0.0, 0.0]         # pan and tilt axes of a module intersect
    axis: [0.0, 1.0, 0.0]        # after pan (pan carries tilt); positive looks down
    lower: -0.7853981633974483   # -45 deg
    upper: 0.7853981633974483    # +45 deg
    max_velocity: 3.490658503988659     # 200 deg/s
    max_acceleration: 34.90658503988659  # 2000 deg/s^2
    step: 0.0012566370614359172  # 0.072 deg
    mass: 0.2
  right_eye_pan:
    parent: neck_tilt_link
    child: right_eye_pan_link
    xyz: [0.0, -0.150, 0.200]
    axis: [0.0, 0.0, 1.0]
    lower: -0.7853981633974483   # -45 deg
    upper: 0.7853981633974483    # +45 deg
    max_velocity: 3.490658503988659     # 200 deg/s
    max_acceleration: 34.90658503988659  # 2000 deg/s^2
    step: 0.0012566370614359172  # 0.072 deg
    mass: 0.3
  right_eye_tilt:
    parent: right_eye_pan_link
    child: right_eye_tilt_link
    xyz: [0.0, 0.0, 0.0]
    axis: [0.0, 1.0, 0.0]
    lower: -0.7853981633974483   # -45 deg
    upper: 0.7853981633974483    # +45 deg
    max_velocity: 3.490658503988659     # 200 deg/s
    max_acceleration: 34.90658503988659  # 2000 deg/s^2
    step: 0.0012566370614359172  # 0.072 deg
    mass: 0.2

# Each camera is fixed to its eye's tilt link: the hand-eye transform. The optical centre sits
# 0.03 m in front of the module's axes; the optical frame is z forward, x right, y down, so
# rpy = (-90 deg, 0, -90 deg) from a link frame that looks along +x.
cameras:
  left:
    parent: left_eye_tilt_link
    frame: left_camera_optical_frame
    xyz: [0.03, 0.0, 0.0]
    rpy: [-1.5707963267948966, 0.0, -1.5707963267948966]
    width: 400                   # px
    height: 300                  # px
    fx: 350.0                    # px
    fy: 350.0                    # px
    cx: 199.5                    # px
    cy: 149.5                    # px
    rate: 30.0                   # Hz
  right:
    parent: right_eye_tilt_link
    frame: right_camera_optical_frame
    xyz: [0.03, 0.0, 0.0]
    rpy: [-1.5707963267948966, 0.0, -1.5707963267948966]
    width: 400
    height: 300
    fx: 350.0
    fy: 350.0
    cx: 199.5
    cy: 149.5
    rate: 30.0
