"""The simulated world: the robot of the description, a textured floor, the target, two cameras.

No rclpy here. :class:`SimWorld` owns one headless PyBullet client (``DIRECT``, TinyRenderer).
The head joints are kinematic (the stepper model decides where they are); the wheels are
velocity-limited position servos (:mod:`sim_bridge.servo`) that move the base through
wheel-ground contact only, and can be blocked (:meth:`SimWorld.hold_wheels`).

Frames: ``world`` is the simulator frame, the robot starts at its origin facing +x.
Quaternions are in ROS / Bullet order (x, y, z, w).
"""

import math
from pathlib import Path
import re
import tempfile

import numpy as np
import pybullet
from pybullet_utils import bullet_client

from head_kinematics.description import (ALL_JOINTS, HEAD_JOINTS, load_description,
                                         urdf_from_description, WHEEL_JOINTS)
from head_kinematics.transforms import (invert_transform, matrix_from_quaternion_xyzw,
                                        quaternion_xyzw_from_matrix, transform_from)

from .render import (checkerboard_texture, depth_from_gl_buffer, FloorLayer,
                     projection_matrix_from_K, view_matrix_from_camera2world)
from .servo import WheelServo

__all__ = [
    'TARGET_RADIUS',
    'TARGET_RGBA',
    'TARGET_TYPES',
    'SimWorld',
    'sim_urdf',
]

#: Radius (m) of the default target, a saturated red sphere (docs/robot.md).
TARGET_RADIUS = 0.04
#: Colour of the sphere target (RGBA, 0..1).
TARGET_RGBA = (1.0, 0.0, 0.0, 1.0)
#: Target types the world can show.
TARGET_TYPES = ('sphere', 'checkerboard')
#: The printed checkerboard: squares per side and square size (m); it faces the robot.
CHECKER_SQUARES = (7, 5)
CHECKER_SQUARE_SIZE = 0.03

# Near / far clip planes (m) of the rendered cameras.
_NEAR = 0.02
_FAR = 30.0
# Floor checker square size (m) and how far (m) the cameras see the floor.
_FLOOR_SQUARE = 0.5
_FLOOR_EXTENT = 25.0


def sim_urdf(description):
    """The robot's URDF as the simulator loads it: the description's, with rounded tyres.

    A flat cylinder touches the floor at one rim edge or the other (Bullet keeps one contact
    point per step), which moves the effective wheel separation by up to a wheel width and
    makes turns in place several percent off. A sphere of the wheel's radius touches it at the
    wheel's mid-plane, as a crowned tyre does; the visual stays the cylinder.
    """
    text = urdf_from_description(description)
    radius = description.base.wheel_radius
    for side in ('left', 'right'):
        pattern = (rf'(<link name="{side}_wheel_link">.*?)<collision>.*?</collision>')
        text, count = re.subn(
            pattern, rf'\1<collision><geometry><sphere radius="{radius!r}"/></geometry>'
            '</collision>', text, count=1, flags=re.S)
        if count != 1:
            raise RuntimeError(f'{side}_wheel_link has no collision element in the URDF')
    return text


def _write_png(path, rgb):
    """Write an RGB image as PNG (PyBullet textures load from files)."""
    import cv2  # only here: the world needs OpenCV just for writing its textures
    if not cv2.imwrite(str(path), np.ascontiguousarray(rgb[:, :, ::-1])):
        raise OSError(f'could not write {path}')


class SimWorld:
    """One headless PyBullet world with the robot, a floor, a target and two cameras.

    Parameters
    ----------
    description : RobotDescription, optional
        Defaults to :func:`head_kinematics.description.load_description`.
    dt : float
        Physics time step, s (fixed).
    target_type : str
        ``'sphere'`` (red, r = 0.04 m) or ``'checkerboard'`` (printed, facing the robot).
    """

    def __init__(self, description=None, dt=1.0 / 240.0, target_type='sphere'):
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 0.0 < dt <= 0.02):
            raise ValueError(f'dt must be in (0, 0.02] s, got {dt!r}')
        if target_type not in TARGET_TYPES:
            raise ValueError(f'target_type must be one of {TARGET_TYPES}, got {target_type!r}')
        self.description = description if description is not None else load_description()
        self.dt = float(dt)
        self.target_type = target_type
        self.time = 0.0
        self._tmp = tempfile.TemporaryDirectory(prefix='sim_bridge_')
        self._client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self._cid = self._client._client
        self._build()

    # -- construction ------------------------------------------------------------------------

    def _build(self):
        c = self._client
        d = self.description
        c.resetSimulation()
        c.setGravity(0.0, 0.0, -9.81)
        c.setPhysicsEngineParameter(fixedTimeStep=self.dt, numSolverIterations=50,
                                    numSubSteps=0, deterministicOverlappingPairs=1)
        tmp = Path(self._tmp.name)
        urdf = tmp / 'robot.urdf'
        urdf.write_text(sim_urdf(d), encoding='utf-8')
        self._floor = self._make_floor()
        self._robot = c.loadURDF(str(urdf), basePosition=(0.0, 0.0, 0.0),
                                 flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        self._joint_index = {}
        self._link_index = {}
        for i in range(c.getNumJoints(self._robot)):
            info = c.getJointInfo(self._robot, i)
            self._joint_index[info[1].decode()] = i
            self._link_index[info[12].decode()] = i
        missing = [n for n in ALL_JOINTS if n not in self._joint_index]
        if missing:
            raise RuntimeError(f'robot URDF lacks joints {missing}')
        self._head_idx = [self._joint_index[n] for n in HEAD_JOINTS]
        self._wheel_idx = [self._joint_index[n] for n in WHEEL_JOINTS]
        self._camera_link = {s: self._link_index[d.cameras[s].frame] for s in ('left', 'right')}
        inertial = c.getDynamicsInfo(self._robot, -1)
        # Bullet places a body by its centre of mass; base_link is the URDF frame.
        self._com_in_base = transform_from(
            matrix_from_quaternion_xyzw(inertial[4]), inertial[3])
        self._tune_contacts()
        self._target_placed = None
        self._make_target(tmp)
        self._K = {s: d.cameras[s].K for s in ('left', 'right')}
        self._size = {s: (d.cameras[s].width, d.cameras[s].height) for s in ('left', 'right')}
        self._projection = {s: projection_matrix_from_K(self._K[s], *self._size[s],
                                                        near=_NEAR, far=_FAR)
                            for s in ('left', 'right')}
        self._floor_layer = {s: FloorLayer(self._K[s], *self._size[s], square=_FLOOR_SQUARE,
                                           extent=_FLOOR_EXTENT) for s in ('left', 'right')}
        self._servo = WheelServo(d.base.wheel_max_velocity, d.base.wheel_max_acceleration,
                                 self.dt)
        self.reset()

    def _make_floor(self):
        c = self._client
        # Collision only: the cameras draw the floor as a plane (render.FloorLayer), which is
        # exact and far cheaper than TinyRenderer shading every floor pixel.
        floor = c.createMultiBody(0.0, c.createCollisionShape(pybullet.GEOM_PLANE), -1)
        c.changeDynamics(floor, -1, lateralFriction=1.0, spinningFriction=0.0,
                         rollingFriction=0.0, restitution=0.0)
        # Without a visual, TinyRenderer would draw the collision plane: hide it.
        c.changeVisualShape(floor, -1, rgbaColor=(1.0, 1.0, 1.0, 0.0))
        return floor

    def _tune_contacts(self):
        c = self._client
        r = self._robot
        # Wheels grip; the ball casters carry part of the load but no friction, so they
        # neither drag nor stop the base from turning in place.
        for name in WHEEL_JOINTS:
            c.changeDynamics(r, self._joint_index[name], lateralFriction=1.2,
                             spinningFriction=0.0, rollingFriction=0.0, restitution=0.0)
        for name in ('front_caster', 'rear_caster'):
            if name in self._joint_index:
                c.changeDynamics(r, self._joint_index[name], lateralFriction=0.0,
                                 spinningFriction=0.0, rollingFriction=0.0, restitution=0.0)
        c.changeDynamics(r, -1, lateralFriction=0.0, linearDamping=0.0, angularDamping=0.0)
        for i in range(c.getNumJoints(r)):
            c.changeDynamics(r, i, linearDamping=0.0, angularDamping=0.0)

    def _make_target(self, tmp):
        c = self._client
        if self.target_type == 'sphere':
            visual = c.createVisualShape(pybullet.GEOM_SPHERE, radius=TARGET_RADIUS,
                                         rgbaColor=TARGET_RGBA, specularColor=(0.0, 0.0, 0.0))
            self._target = c.createMultiBody(0.0, -1, visual, basePosition=(1.5, 0.2, 1.25))
        else:
            nx, ny = CHECKER_SQUARES
            border = 1
            w = (nx + 2 * border) * CHECKER_SQUARE_SIZE
            h = (ny + 2 * border) * CHECKER_SQUARE_SIZE
            # A board in its own y-z plane, printed side toward -x (the board turns to face
            # the robot); UVs so the texture is upright and unmirrored seen from there.
            vertices = [[0.0, 0.5 * w, -0.5 * h], [0.0, -0.5 * w, -0.5 * h],
                        [0.0, -0.5 * w, 0.5 * h], [0.0, 0.5 * w, 0.5 * h]]
            uvs = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]]
            visual = c.createVisualShape(pybullet.GEOM_MESH, vertices=vertices,
                                         indices=[0, 1, 2, 0, 2, 3, 0, 2, 1, 0, 3, 2],
                                         uvs=uvs, normals=[[-1.0, 0.0, 0.0]] * 4)
            self._target = c.createMultiBody(0.0, -1, visual, basePosition=(1.5, 0.2, 1.25))
            tex_path = tmp / 'checkerboard.png'
            _write_png(tex_path, checkerboard_texture(CHECKER_SQUARES, border=border))
            c.changeVisualShape(self._target, -1, textureUniqueId=c.loadTexture(str(tex_path)),
                                rgbaColor=(1.0, 1.0, 1.0, 1.0), specularColor=(0.0, 0.0, 0.0))

    # -- state -------------------------------------------------------------------------------

    def reset(self):
        """Robot at the world origin facing +x, head at home, wheels at 0, time 0."""
        c = self._client
        base2world = np.eye(4)
        com = base2world @ self._com_in_base
        c.resetBasePositionAndOrientation(self._robot, com[:3, 3],
                                          quaternion_xyzw_from_matrix(com[:3, :3]))
        c.resetBaseVelocity(self._robot, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        for i in range(c.getNumJoints(self._robot)):
            c.resetJointState(self._robot, i, 0.0, 0.0)
        for idx in self._wheel_idx:
            c.setJointMotorControl2(self._robot, idx, pybullet.VELOCITY_CONTROL,
                                    targetVelocity=0.0, force=0.0)
        self._head_q = np.zeros(6)
        self._head_qd = np.zeros(6)
        self._servo.reset()
        if getattr(self, '_hold_constraint', None) is not None:
            c.removeConstraint(self._hold_constraint)
        self._hold_constraint = None
        self._wheels_held = False
        self._servo_restart = False
        self._apply_head()
        self.time = 0.0
        self.set_target_position((1.5, 0.2, 1.25))
        # Let the base settle onto its wheels and casters so the first moves start from rest.
        for _ in range(int(round(0.25 / self.dt))):
            self._physics_step()
        self.time = 0.0

    def _apply_head(self, motors=True):
        # Raw pybullet calls with the client id: this runs twice per physics step, and the
        # BulletClient wrapper's per-call lookup would cost more than the calls themselves.
        cid = self._cid
        pybullet.resetJointStatesMultiDof(
            self._robot, self._head_idx, [[v] for v in self._head_q],
            targetVelocities=[[v] for v in self._head_qd], physicsClientId=cid)
        if motors:
            # Holding torque during a step: the steppers do not back-drive.
            pybullet.setJointMotorControlArray(
                self._robot, self._head_idx, pybullet.POSITION_CONTROL,
                targetPositions=list(self._head_q), forces=[200.0] * 6, physicsClientId=cid)

    def _physics_step(self, head=None):
        cid = self._cid
        states = pybullet.getJointStates(self._robot, self._wheel_idx, physicsClientId=cid)
        if self._wheels_held:
            # Blocked: the motors stall against whatever holds the wheels.
            vel, force = [0.0, 0.0], self._hold_torque
            self._servo_restart = True
        else:
            measured = [st[1] for st in states] if self._servo_restart else None
            self._servo_restart = False
            vel, force = self._servo.command([st[0] for st in states], measured), \
                self._wheel_torque
        pybullet.setJointMotorControlArray(
            self._robot, self._wheel_idx, pybullet.VELOCITY_CONTROL,
            targetVelocities=[float(v) for v in vel], forces=[force] * 2,
            physicsClientId=cid)
        pybullet.stepSimulation(physicsClientId=cid)
        # The steppers are kinematic: put the head exactly where the stepper model says, the
        # same place (held against the step's dynamics) or where the steppers went meanwhile.
        if head is None:
            self._apply_head(motors=False)
        else:
            self._head_q = np.array(head[0], dtype=float)
            self._head_qd = np.array(head[1], dtype=float)
            self._apply_head(motors=True)

    #: Max wheel motor torque, N m.
    _wheel_torque = 20.0
    #: Torque (N m) that holds a blocked wheel (far above what the motor can give).
    _hold_torque = 500.0

    def step(self, n=1, head=None):
        """Advance the physics by ``n`` fixed time steps (``n * dt`` s of simulated time).

        ``head`` = ``(q6, qd6)`` (rad, rad/s) puts the head joints there at the end (the
        stepper model's state at the new instant); otherwise they stay where they are.
        """
        for k in range(int(n)):
            self._physics_step(head if k == n - 1 else None)
            self.time += self.dt

    def set_head_joint_positions(self, q6, qd6=None):
        """Put the six head joints (rad, HEAD_JOINTS order) there at once (kinematic)."""
        q = np.asarray(q6, dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ValueError(f'q6 must be 6 finite angles in HEAD_JOINTS order, got {q6!r}')
        qd = np.zeros(6) if qd6 is None else np.asarray(qd6, dtype=float)
        if qd.shape != (6,) or not np.all(np.isfinite(qd)):
            raise ValueError(f'qd6 must be 6 finite velocities, got {qd6!r}')
        self._head_q = q.copy()
        self._head_qd = qd.copy()
        self._apply_head()

    def set_wheel_targets(self, left, right):
        """Absolute position targets (rad) of the wheel servos; reached at the servo's limits."""
        self._servo.set_reference((left, right))

    def set_wheel_reference(self, positions, velocities):
        """The wheel servos' reference from now on: ``positions`` (rad) moving at
        ``velocities`` (rad/s), what the wheel trajectory controller outputs at this update."""
        self._servo.set_reference(positions, velocities)

    def hold_wheels(self, held):
        """Hold the robot (``held`` true) as an obstacle or a hand would: the base cannot move
        and its wheels cannot turn, whatever the motors do; or let it go.

        Locked wheels alone would not stop the base: it would tip onto its frictionless casters
        and glide on.
        """
        held = bool(held)
        if held and self._hold_constraint is None:
            xyz, quat = pybullet.getBasePositionAndOrientation(self._robot,
                                                               physicsClientId=self._cid)
            pybullet.resetBaseVelocity(self._robot, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                                       physicsClientId=self._cid)
            self._hold_constraint = pybullet.createConstraint(
                self._robot, -1, -1, -1, pybullet.JOINT_FIXED, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                xyz, childFrameOrientation=quat, physicsClientId=self._cid)
            pybullet.changeConstraint(self._hold_constraint, maxForce=1.0e5,
                                      physicsClientId=self._cid)
        elif not held and self._hold_constraint is not None:
            pybullet.removeConstraint(self._hold_constraint, physicsClientId=self._cid)
            self._hold_constraint = None
        self._wheels_held = held

    @property
    def wheels_held(self):
        """True while the wheels are blocked (:meth:`hold_wheels`)."""
        return self._wheels_held

    def set_floor_friction(self, mu):
        """Friction coefficient of the floor (1.0 by default); 0 makes the wheels spin freely."""
        if not (math.isfinite(mu) and mu >= 0.0):
            raise ValueError(f'friction must be >= 0, got {mu!r}')
        self._client.changeDynamics(self._floor, -1, lateralFriction=float(mu))

    def wheel_targets(self):
        """The current wheel position targets (rad), (left, right)."""
        return self._servo.target

    def set_target_position(self, xyz):
        """Put the target's centre at ``xyz`` (m, world); a checkerboard faces the robot."""
        p = np.asarray(xyz, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f'target position must be 3 finite numbers, got {xyz!r}')
        quat = (0.0, 0.0, 0.0, 1.0)
        if self.target_type == 'checkerboard':
            base = self.robot_pose()[0]
            yaw = math.atan2(p[1] - base[1], p[0] - base[0])
            quat = (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))
        pose = (tuple(p), quat)
        if pose != self._target_placed:  # scenarios call this every step; most do not move it
            pybullet.resetBasePositionAndOrientation(self._target, p, quat,
                                                     physicsClientId=self._cid)
            self._target_placed = pose

    def joint_positions(self):
        """Positions (rad) of all 8 joints in ALL_JOINTS order (head from the stepper model)."""
        states = pybullet.getJointStates(self._robot, self._wheel_idx, physicsClientId=self._cid)
        return np.concatenate([self._head_q, [st[0] for st in states]])

    def joint_velocities(self):
        """Velocities (rad/s) of all 8 joints in ALL_JOINTS order."""
        states = pybullet.getJointStates(self._robot, self._wheel_idx, physicsClientId=self._cid)
        return np.concatenate([self._head_qd, [st[1] for st in states]])

    def robot_pose(self):
        """``(xyz, quat_xyzw)`` of base_link in ``world`` (m)."""
        T = self.base2world()
        return T[:3, 3].copy(), quaternion_xyzw_from_matrix(T[:3, :3])

    def base2world(self):
        """base_link in ``world`` as a 4 x 4 transform."""
        pos, orn = pybullet.getBasePositionAndOrientation(self._robot, physicsClientId=self._cid)
        com2world = transform_from(matrix_from_quaternion_xyzw(orn), pos)
        return com2world @ invert_transform(self._com_in_base)

    def target_pose(self):
        """``(xyz, quat_xyzw)`` of the target in ``world`` (m)."""
        pos, orn = pybullet.getBasePositionAndOrientation(self._target,
                                                          physicsClientId=self._cid)
        return np.array(pos), np.array(orn)

    def camera_poses_world(self):
        """``(left_camera2world, right_camera2world)``: the optical frames in ``world`` (4 x 4)."""
        out = []
        for side in ('left', 'right'):
            state = self._client.getLinkState(self._robot, self._camera_link[side],
                                              computeForwardKinematics=True)
            out.append(transform_from(matrix_from_quaternion_xyzw(state[5]), state[4]))
        return tuple(out)

    def camera_info(self, side):
        """``(K (3 x 3), width, height)`` of one camera (px)."""
        return self._K[side].copy(), *self._size[side]

    def render(self, side, camera2world=None):
        """RGB image (H, W, 3) uint8 of one camera, from its optical frame pose now."""
        if camera2world is None:
            camera2world = self.camera_poses_world()[0 if side == 'left' else 1]
        w, h = self._size[side]
        # A head lamp along the optical axis lights the sphere symmetrically about its centre
        # as each camera sees it, so shading cannot shift the blob's centroid.
        light = -np.asarray(camera2world)[:3, 2] + np.array([0.0, 0.0, 0.3])
        _, _, rgba, depth_buffer, _ = self._client.getCameraImage(
            w, h, viewMatrix=view_matrix_from_camera2world(camera2world),
            projectionMatrix=self._projection[side], shadow=0,
            lightDirection=(light / np.linalg.norm(light)).tolist(), lightColor=(1.0, 1.0, 1.0),
            lightAmbientCoeff=0.6, lightDiffuseCoeff=0.4, lightSpecularCoeff=0.0,
            renderer=pybullet.ER_TINY_RENDERER,
            flags=pybullet.ER_NO_SEGMENTATION_MASK)
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)
        image, floor_depth = self._floor_layer[side].render(camera2world)
        # Pixels where TinyRenderer drew something (robot, target) in front of the floor: the
        # floor hides only what lies below it.
        drawn = np.flatnonzero(np.asarray(depth_buffer).reshape(-1) < 1.0)
        if drawn.size:
            depth = depth_from_gl_buffer(np.asarray(depth_buffer).reshape(-1)[drawn], _NEAR,
                                         _FAR)
            front = drawn[depth < floor_depth.reshape(-1)[drawn]]
            image.reshape(-1, 3)[front] = rgba.reshape(-1, 4)[front, :3]
        return image

    def render_stereo(self):
        """``(left_rgb, right_rgb)``: both cameras rendered from the poses of this instant."""
        left, right = self.camera_poses_world()
        return self.render('left', left), self.render('right', right)

    def close(self):
        """Disconnect from the physics server and delete the temporary files."""
        if self._client is not None:
            try:
                self._client.disconnect()
            except pybullet.error:
                pass
            self._client = None
        self._tmp.cleanup()

    def __del__(self):
        try:
            self.close()
        except Exception:  # interpreter shutdown: the server is gone already
            pass

