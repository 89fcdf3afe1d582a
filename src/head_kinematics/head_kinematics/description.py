"""The single robot description: load ``robot.yaml`` and generate the URDF from it.

Everything that knows a number about the robot (the simulator, the kinematics, the drivers)
reads it through :func:`load_description`, so the simulated robot and the model the controllers
use cannot drift apart. ``python3 -m head_kinematics.description [out.urdf]`` writes the URDF.

The URDF ends with a ``<ros2_control>`` block (:func:`ros2_control_xml`) for ros2_control's
controller manager on a real robot: one ``system`` with the eight joints, position commands,
position states (and velocity states for the wheels). Its hardware plugin is ros2_control's
mock (``mock_components/GenericSystem``, commands mirrored to states) unless another is chosen
(``--hardware-plugin``). PyBullet ignores the tag.
"""

from dataclasses import dataclass, field
import argparse
import math
import os
from pathlib import Path
import sys
from xml.sax.saxutils import escape, quoteattr

import numpy as np
import yaml

__all__ = [
    'HEAD_JOINTS',
    'WHEEL_JOINTS',
    'ALL_JOINTS',
    'JointSpec',
    'CameraSpec',
    'BaseSpec',
    'RobotDescription',
    'default_description_path',
    'load_description',
    'MOCK_HARDWARE',
    'MOCK_HARDWARE_PARAMS',
    'ros2_control_xml',
    'urdf_from_description',
]

#: The six stepper-driven head joints, in the order the kinematics uses.
HEAD_JOINTS = ('neck_pan', 'neck_tilt', 'left_eye_pan', 'left_eye_tilt',
               'right_eye_pan', 'right_eye_tilt')
#: The two position-servoed wheels.
WHEEL_JOINTS = ('left_wheel', 'right_wheel')
#: All eight joints of ``joint_states``.
ALL_JOINTS = HEAD_JOINTS + WHEEL_JOINTS

_ENV_VAR = 'ACTIVE_VISION_ROBOT_DESCRIPTION'

#: ros2_control's mock hardware, the default plugin of the ``<ros2_control>`` block.
MOCK_HARDWARE = 'mock_components/GenericSystem'
#: Its parameters here: ``calculate_dynamics`` derives the velocity states of the position-
#: commanded wheels by finite differences (without it they would stay 0 while the wheels turn,
#: and the wheel trajectory controller would start every new trajectory from rest).
MOCK_HARDWARE_PARAMS = {'calculate_dynamics': 'true'}


@dataclass(frozen=True)
class JointSpec:
    """One revolute stepper joint: URDF origin, axis, range (rad), speed limits, step size."""

    name: str
    parent: str
    child: str
    xyz: tuple
    axis: tuple
    lower: float
    upper: float
    max_velocity: float
    max_acceleration: float
    step: float
    mass: float = 0.2
    rpy: tuple = (0.0, 0.0, 0.0)

    def clamp(self, angle):
        """Clamp ``angle`` (rad) to the joint's range."""
        return min(max(angle, self.lower), self.upper)


@dataclass(frozen=True)
class CameraSpec:
    """A pinhole camera fixed to an eye's tilt link (the hand-eye transform) and its intrinsics."""

    name: str
    parent: str
    frame: str
    xyz: tuple
    rpy: tuple
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    rate: float

    @property
    def K(self):
        """Intrinsic matrix (3 x 3), px."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class BaseSpec:
    """The differential-drive base: wheel geometry (m), servo limits, chassis."""

    wheel_separation: float
    wheel_diameter: float
    wheel_max_velocity: float
    wheel_max_acceleration: float
    max_linear_velocity: float
    body_size: tuple
    body_height: float
    body_mass: float
    wheel_mass: float
    wheel_width: float
    caster_radius: float
    caster_offset: float
    column_radius: float

    @property
    def wheel_radius(self):
        """Wheel radius, m."""
        return 0.5 * self.wheel_diameter


@dataclass(frozen=True)
class RobotDescription:
    """The whole robot: base, the six head joints and the two cameras."""

    name: str
    base: BaseSpec
    joints: dict
    cameras: dict
    source: str = field(default='', compare=False)

    def joint(self, name):
        """The :class:`JointSpec` of a head joint, by name."""
        try:
            return self.joints[name]
        except KeyError:
            raise KeyError(f'unknown head joint {name!r}; known: {sorted(self.joints)}') from None

    @property
    def lower_limits(self):
        """Lower limits (rad) of the head joints, in :data:`HEAD_JOINTS` order."""
        return np.array([self.joints[n].lower for n in HEAD_JOINTS])

    @property
    def upper_limits(self):
        """Upper limits (rad) of the head joints, in :data:`HEAD_JOINTS` order."""
        return np.array([self.joints[n].upper for n in HEAD_JOINTS])

    @property
    def max_velocities(self):
        """Max speeds (rad/s) of the head joints, in :data:`HEAD_JOINTS` order."""
        return np.array([self.joints[n].max_velocity for n in HEAD_JOINTS])


def default_description_path():
    """Path of ``robot.yaml``: ``$ACTIVE_VISION_ROBOT_DESCRIPTION``, the install, or the repo."""
    env = os.environ.get(_ENV_VAR)
    if env:
        return Path(env)
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory('head_kinematics')) / 'config')
    except Exception:  # not installed through colcon, or no ament index: use the source tree
        pass
    here = Path(__file__).resolve()
    candidates += [parent / 'config' for parent in here.parents]
    for folder in candidates:
        path = folder / 'robot.yaml'
        if path.is_file():
            return path
    raise FileNotFoundError(
        f'robot.yaml not found; set {_ENV_VAR} or install the head_kinematics package')


def _vec(value, n, what):
    arr = tuple(float(v) for v in value)
    if len(arr) != n or not all(math.isfinite(v) for v in arr):
        raise ValueError(f'{what} must be {n} finite numbers, got {value!r}')
    return arr


def _positive(value, what):
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{what} must be > 0, got {value!r}')
    return value


def load_description(path=None):
    """Load and validate the robot description (``robot.yaml``); see ``config/robot.yaml``."""
    path = Path(path) if path else default_description_path()
    with open(path, encoding='utf-8') as stream:
        raw = yaml.safe_load(stream)
    base_raw = raw['base']
    base = BaseSpec(
        **{k: _positive(base_raw[k], f'base.{k}') for k in (
            'wheel_separation', 'wheel_diameter', 'wheel_max_velocity',
            'wheel_max_acceleration', 'max_linear_velocity', 'body_height', 'body_mass',
            'wheel_mass', 'wheel_width', 'caster_radius', 'caster_offset', 'column_radius')},
        body_size=_vec(base_raw['body_size'], 3, 'base.body_size'))
    joints = {}
    for name in HEAD_JOINTS:
        if name not in raw['joints']:
            raise ValueError(f'{path}: joint {name!r} missing')
        j = raw['joints'][name]
        spec = JointSpec(
            name=name, parent=str(j['parent']), child=str(j['child']),
            xyz=_vec(j['xyz'], 3, f'{name}.xyz'), rpy=_vec(j.get('rpy', (0, 0, 0)), 3, name),
            axis=_vec(j['axis'], 3, f'{name}.axis'),
            lower=float(j['lower']), upper=float(j['upper']),
            max_velocity=_positive(j['max_velocity'], f'{name}.max_velocity'),
            max_acceleration=_positive(j['max_acceleration'], f'{name}.max_acceleration'),
            step=_positive(j['step'], f'{name}.step'),
            mass=_positive(j.get('mass', 0.2), f'{name}.mass'))
        if not spec.lower < 0.0 < spec.upper:
            raise ValueError(f'{name}: range [{spec.lower}, {spec.upper}] must contain 0')
        joints[name] = spec
    unknown = set(raw['joints']) - set(HEAD_JOINTS)
    if unknown:
        raise ValueError(f'{path}: unknown joints {sorted(unknown)}')
    cameras = {}
    for side in ('left', 'right'):
        c = raw['cameras'][side]
        cameras[side] = CameraSpec(
            name=side, parent=str(c['parent']), frame=str(c['frame']),
            xyz=_vec(c['xyz'], 3, f'{side}.xyz'), rpy=_vec(c['rpy'], 3, f'{side}.rpy'),
            width=int(c['width']), height=int(c['height']),
            fx=_positive(c['fx'], 'fx'), fy=_positive(c['fy'], 'fy'),
            cx=float(c['cx']), cy=float(c['cy']), rate=_positive(c['rate'], 'rate'))
    return RobotDescription(name=str(raw['name']), base=base, joints=joints, cameras=cameras,
                            source=str(path))


def _fmt(values):
    return ' '.join(repr(round(float(v), 12)) for v in values)


def _inertial(mass, sx, sy, sz):
    ixx = mass * (sy * sy + sz * sz) / 12.0
    iyy = mass * (sx * sx + sz * sz) / 12.0
    izz = mass * (sx * sx + sy * sy) / 12.0
    return (f'    <inertial><mass value="{mass}"/>'
            f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>'
            '</inertial>\n')


def _box_link(name, size, xyz, mass, rgba, collide=True):
    geom = f'<box size="{_fmt(size)}"/>'
    out = f'  <link name="{name}">\n'
    out += (f'    <visual><origin xyz="{_fmt(xyz)}"/><geometry>{geom}</geometry>'
            f'<material name="{name}_mat"><color rgba="{_fmt(rgba)}"/></material></visual>\n')
    if collide:
        out += (f'    <collision><origin xyz="{_fmt(xyz)}"/><geometry>{geom}</geometry>'
                '</collision>\n')
    out += _inertial(mass, *size)
    return out + '  </link>\n'


def ros2_control_xml(desc, hardware_plugin=MOCK_HARDWARE, hardware_params=None):
    """The ``<ros2_control>`` block of the URDF: one ``system`` with the robot's eight joints.

    Parameters
    ----------
    desc : RobotDescription
    hardware_plugin : str
        The hardware plugin (``pluginlib`` class name) that drives the joints; default
        ros2_control's mock, which mirrors commands to states.
    hardware_params : dict, optional
        ``<param>`` elements of ``<hardware>`` (name -> text). Default: for the mock,
        :data:`MOCK_HARDWARE_PARAMS`; for any other plugin, none.

    Returns
    -------
    str
        XML text, indented to sit in ``<robot>``. Head joints (steppers): command ``position``
        with the joint's range as ``min`` / ``max`` (rad), state ``position`` only (open-loop
        steppers report no velocity). Wheels (continuous joints): command ``position``, states
        ``position`` (rad) and ``velocity`` (rad/s). Every state starts at 0 (``initial_value``):
        the home pose, at rest.
    """
    if hardware_params is None:
        hardware_params = MOCK_HARDWARE_PARAMS if hardware_plugin == MOCK_HARDWARE else {}
    lines = [f'  <ros2_control name={quoteattr(desc.name)} type="system">',
             '    <hardware>', f'      <plugin>{escape(hardware_plugin)}</plugin>']
    lines += [f'      <param name={quoteattr(str(k))}>{escape(str(v))}</param>'
              for k, v in hardware_params.items()]
    lines.append('    </hardware>')

    def state(interface):
        return [f'      <state_interface name="{interface}">',
                '        <param name="initial_value">0.0</param>', '      </state_interface>']

    for name in ALL_JOINTS:
        lines.append(f'    <joint name="{name}">')
        if name in desc.joints:
            j = desc.joints[name]
            lines += ['      <command_interface name="position">',
                      f'        <param name="min">{j.lower!r}</param>',
                      f'        <param name="max">{j.upper!r}</param>',
                      '      </command_interface>']
            lines += state('position')
        else:  # a wheel: continuous, no position limits
            lines.append('      <command_interface name="position"/>')
            lines += state('position') + state('velocity')
        lines.append('    </joint>')
    lines.append('  </ros2_control>')
    return '\n'.join(lines) + '\n'


def urdf_from_description(desc, hardware_plugin=MOCK_HARDWARE, hardware_params=None):
    """The URDF (XML text) of the robot; links and joints follow ``docs/robot.md``'s frame tree.

    The ``<ros2_control>`` block (:func:`ros2_control_xml`, with ``hardware_plugin`` and
    ``hardware_params``) closes it; ``hardware_plugin=None`` leaves the block out.
    """
    b = desc.base
    r = b.wheel_radius
    lines = [f'<?xml version="1.0"?>\n<!-- Generated from {Path(desc.source).name or "robot.yaml"}'
             ' by head_kinematics.description: edit the YAML, not this file. -->\n'
             f'<robot name="{desc.name}">\n']
    # base_link sits on the floor between the wheels; the chassis is a box above it.
    sx, sy, sz = b.body_size
    body_z = b.body_height + 0.5 * sz
    lines.append('  <link name="base_link">\n'
                 f'    <visual><origin xyz="0 0 {body_z}"/><geometry>'
                 f'<box size="{_fmt(b.body_size)}"/></geometry>'
                 '<material name="chassis"><color rgba="0.25 0.25 0.3 1"/></material>'
                 '</visual>\n'
                 f'    <collision><origin xyz="0 0 {body_z}"/><geometry>'
                 f'<box size="{_fmt(b.body_size)}"/></geometry></collision>\n'
                 f'    <visual><origin xyz="0 0 {0.5 * (body_z + 1.05)}"/><geometry>'
                 f'<cylinder radius="{b.column_radius}" length="{1.05 - body_z}"/></geometry>'
                 '<material name="column"><color rgba="0.6 0.6 0.6 1"/></material></visual>\n'
                 f'    <inertial><origin xyz="0 0 {body_z}"/><mass value="{b.body_mass}"/>'
                 f'<inertia ixx="{b.body_mass * (sy * sy + sz * sz) / 12:.6g}" ixy="0" ixz="0" '
                 f'iyy="{b.body_mass * (sx * sx + sz * sz) / 12:.6g}" iyz="0" '
                 f'izz="{b.body_mass * (sx * sx + sy * sy) / 12:.6g}"/></inertial>\n'
                 '  </link>\n')
    for side, sign in (('left', 1.0), ('right', -1.0)):
        lines.append(
            f'  <link name="{side}_wheel_link">\n'
            f'    <visual><origin rpy="1.5707963268 0 0"/><geometry><cylinder radius="{r}" '
            f'length="{b.wheel_width}"/></geometry><material name="tyre"><color '
            'rgba="0.05 0.05 0.05 1"/></material></visual>\n'
            f'    <collision><origin rpy="1.5707963268 0 0"/><geometry><cylinder radius="{r}" '
            f'length="{b.wheel_width}"/></geometry></collision>\n'
            + _inertial(b.wheel_mass, 2 * r, b.wheel_width, 2 * r) + '  </link>\n'
            f'  <joint name="{side}_wheel" type="continuous">\n'
            '    <parent link="base_link"/>\n'
            f'    <child link="{side}_wheel_link"/>\n'
            f'    <origin xyz="0 {sign * 0.5 * b.wheel_separation} {r}"/>\n'
            '    <axis xyz="0 1 0"/>\n'
            f'    <limit effort="20" velocity="{b.wheel_max_velocity}"/>\n'
            '  </joint>\n')
    for name, x in (('front_caster', b.caster_offset), ('rear_caster', -b.caster_offset)):
        cr = b.caster_radius
        lines.append(
            f'  <link name="{name}_link">\n'
            f'    <collision><geometry><sphere radius="{cr}"/></geometry></collision>\n'
            f'    <visual><geometry><sphere radius="{cr}"/></geometry></visual>\n'
            + _inertial(0.1, 2 * cr, 2 * cr, 2 * cr) + '  </link>\n'
            f'  <joint name="{name}" type="fixed"><parent link="base_link"/>'
            f'<child link="{name}_link"/><origin xyz="{x} 0 {cr}"/></joint>\n')
    colours = {'neck_pan': (0.5, 0.5, 0.55, 1), 'neck_tilt': (0.8, 0.8, 0.8, 1)}
    for name in HEAD_JOINTS:
        j = desc.joints[name]
        if name == 'neck_tilt':
            lines.append(_box_link(j.child, (0.08, 0.42, 0.06), (0.0, 0.0, 0.17), j.mass,
                                   colours[name], collide=False))
        elif name.endswith('pan'):
            lines.append(_box_link(j.child, (0.04, 0.04, 0.04), (0.0, 0.0, -0.03), j.mass,
                                   colours.get(name, (0.4, 0.4, 0.45, 1)), collide=False))
        else:
            lines.append(_box_link(j.child, (0.05, 0.04, 0.04), (0.0, 0.0, 0.0), j.mass,
                                   (0.15, 0.15, 0.2, 1), collide=False))
        lines.append(
            f'  <joint name="{name}" type="revolute">\n'
            f'    <parent link="{j.parent}"/>\n'
            f'    <child link="{j.child}"/>\n'
            f'    <origin xyz="{_fmt(j.xyz)}" rpy="{_fmt(j.rpy)}"/>\n'
            f'    <axis xyz="{_fmt(j.axis)}"/>\n'
            f'    <limit lower="{j.lower!r}" upper="{j.upper!r}" effort="5" '
            f'velocity="{j.max_velocity!r}"/>\n'
            '  </joint>\n')
    for side in ('left', 'right'):
        c = desc.cameras[side]
        lines.append(
            f'  <link name="{c.frame}">\n'
            '    <inertial><mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" '
            'iyz="0" izz="1e-6"/></inertial>\n  </link>\n'
            f'  <joint name="{side}_camera_optical_joint" type="fixed">\n'
            f'    <parent link="{c.parent}"/>\n'
            f'    <child link="{c.frame}"/>\n'
            f'    <origin xyz="{_fmt(c.xyz)}" rpy="{_fmt(c.rpy)}"/>\n'
            '  </joint>\n')
    if hardware_plugin is not None:
        lines.append(ros2_control_xml(desc, hardware_plugin, hardware_params))
    lines.append('</robot>\n')
    return ''.join(lines)


def main(argv=None):
    """Write the URDF generated from the default description (or ``DESCRIPTION``) to ``OUT``
    (standard output without it); ``--hardware-plugin`` and ``--hardware-param`` choose the
    hardware of the ``<ros2_control>`` block."""
    argv = sys.argv[1:] if argv is None else list(argv)
    p = argparse.ArgumentParser(prog='python3 -m head_kinematics.description',
                                description='Generate the URDF from robot.yaml.')
    p.add_argument('out', nargs='?', metavar='OUT',
                   help='URDF file to write (default: standard output)')
    p.add_argument('description', nargs='?', metavar='DESCRIPTION',
                   help='robot.yaml (default: the installed one)')
    p.add_argument('--hardware-plugin', default=MOCK_HARDWARE, metavar='PLUGIN',
                   help=f'hardware plugin of the <ros2_control> block (default {MOCK_HARDWARE})')
    p.add_argument('--hardware-param', action='append', default=None, metavar='NAME=VALUE',
                   help='a <param> of the hardware, repeatable (default for the mock: '
                        + ', '.join(f'{k}={v}' for k, v in MOCK_HARDWARE_PARAMS.items())
                        + '; none for another plugin)')
    args = p.parse_args(argv)
    params = None
    if args.hardware_param is not None:
        params = {}
        for text in args.hardware_param:
            name, sep, value = text.partition('=')
            if not sep or not name:
                p.error(f'--hardware-param {text!r}: expected NAME=VALUE')
            params[name] = value
    desc = load_description(args.description)
    text = urdf_from_description(desc, args.hardware_plugin, params)
    if args.out:
        Path(args.out).write_text(text, encoding='utf-8')
    else:
        sys.stdout.write(text)


if __name__ == '__main__':
    main()
