"""The gaze strategy interface: one desired eye / head / base pose per target point.

A strategy turns a 3D target (base_link, m) and the measured head joints (rad) into a
:class:`GazeCommand`. The controller around it (target timeout, one-camera servoing, mode,
clamping, latency) is strategy independent, so a strategy only solves geometry and its own
dynamics. Pure Python (numpy): no rclpy here.

Adding a strategy takes three steps:

1. subclass :class:`GazeStrategy`, list its parameters in ``PARAMETERS`` (a tuple of
   :class:`ParameterSpec`; name them ``<strategy>.<name>`` so they nest in the YAML file under
   the strategy's name) and read them from ``params`` in ``__init__``;
2. call ``register_strategy('<strategy>', TheClass)`` at the bottom of its module;
3. list the module in :data:`STRATEGY_MODULES` (the node imports each entry once).

The node declares every registered strategy's parameters, picks one by its ``strategy``
parameter and, when that parameter changes at run time, builds the new strategy and calls
``reset(q_measured)`` so that the commands continue from the measured pose without a jump.

Conventions: joint vectors are in ``HEAD_JOINTS`` order with URDF signs (pan positive turns
left, tilt positive looks down), radians. Base motions are relative to base_link at the instant
the target was measured (``base_driver/goal`` semantics): ``base_yaw`` about z (positive left),
``base_forward`` along x (m), rotate first, then drive; zero and zero means hold.
"""

from dataclasses import dataclass, field
import importlib
import math

import numpy as np

__all__ = [
    'LEVELS',
    'ParameterSpec',
    'BaseState',
    'GazeCommand',
    'GazeStrategy',
    'ApproachPhases',
    'approach_parameters',
    'STRATEGIES',
    'STRATEGY_MODULES',
    'register_strategy',
    'load_strategies',
    'make_strategy',
]

#: Acting levels of a command, cheapest first (paper 002's minimal-resource order).
LEVELS = ('eyes', 'head', 'base')

#: Modules that register strategies; the node imports each once (``load_strategies``).
STRATEGY_MODULES = (
    'gaze_controller.hierarchy',
    'gaze_controller.virtual_mechanism',
)


@dataclass(frozen=True)
class ParameterSpec:
    """A node parameter a strategy needs: default, description, unit and validation rule.

    The node declares it with ``head_kinematics.ros_utils.declare_parameter`` (which refuses a
    value outside ``[min_value, max_value]`` or ``choices``), so a strategy receives only
    validated values. ``default``'s Python type (float, int, bool, str) is the parameter type.
    """

    name: str
    default: object
    description: str
    unit: str = ''
    min_value: float = None
    max_value: float = None
    choices: tuple = None


@dataclass(frozen=True)
class BaseState:
    """What the base may do this cycle and how it moves now (from the wheel joint states).

    ``mode`` is ``'track'`` (in-situ: the base may only rotate) or ``'approach'`` (rotate to
    face the target, then drive straight). ``yaw_rate`` (rad/s, positive left) and
    ``forward_velocity`` (m/s) are the measured base motion, zero when unknown.
    ``head_velocity`` holds the measured head joint velocities (6,) (rad/s, HEAD_JOINTS order)
    from ``joint_states``, or None when unknown. ``target_velocity`` is the controller's
    estimate of the target's own velocity (3,) (m/s, base_link axes at the instant solved
    for, the base's motion removed), or None when unknown. ``lead`` (s) is how far the instant
    solved for lies after the newest joint state: the base turns by about ``yaw_rate * lead``
    meanwhile (a goal meant relative to the base *now* subtracts it). ``heading`` (rad) is the
    base's yaw in the odometry frame at the newest joint state, continuous (not wrapped), or
    None when unknown.
    """

    mode: str = 'track'
    yaw_rate: float = 0.0
    forward_velocity: float = 0.0
    head_velocity: tuple = None
    target_velocity: tuple = None
    lead: float = 0.0
    heading: float = None


@dataclass
class GazeCommand:
    """One solved desired pose.

    Attributes
    ----------
    head : ndarray, shape (6,)
        Desired head joint positions (rad, HEAD_JOINTS order, URDF signs), inside the joint
        ranges (the controller clamps again and reports if a strategy does not).
    base_yaw : float
        Desired base rotation (rad, positive left) relative to base_link at the instant the
        target was given for (``solve``'s ``target_base``); the controller re-expresses it
        relative to base_link at the goal's stamp. Zero together with ``base_forward``: stop.
    base_forward : float
        Desired straight run (m) after the rotation, relative to the same base_link.
    level : str
        The most expensive level acting: ``'eyes'``, ``'head'`` or ``'base'``.
    diagnostics : dict
        Free-form ``{name: float or str}`` values the node copies into ``gaze/status``.
    """

    head: np.ndarray
    base_yaw: float = 0.0
    base_forward: float = 0.0
    level: str = 'eyes'
    diagnostics: dict = field(default_factory=dict)


class GazeStrategy:
    """Base class of a gaze strategy (see the module docstring for how to add one).

    Parameters
    ----------
    model : head_kinematics.robot_model.HeadModel
        The robot's kinematic model (joint ranges, camera poses, intrinsics).
    params : dict
        Validated values of every node parameter by name (the shared ones such as
        ``eye_policy`` and this strategy's own ``PARAMETERS``). Raise ``ValueError`` naming the
        parameter for a combination that cannot work; the node then refuses it.
    """

    #: Parameters the node declares for this strategy (tuple of ParameterSpec).
    PARAMETERS = ()

    def __init__(self, model, params):
        self.model = model
        self.params = dict(params)

    def check_mode(self, mode):
        """Raise ``ValueError`` saying why if this strategy, as configured, cannot run ``mode``
        (``track``, ``approach`` or ``idle``); the node then refuses the mode."""

    def reset(self, q_measured):
        """Forget any internal state and continue from the measured head joints (6,) (rad)."""

    def solve(self, target_base, q_measured, base_state, dt, t):
        """Desired pose for a target.

        Parameters
        ----------
        target_base : ndarray, shape (3,)
            Target position (m) in base_link, predicted for the instant the commands act
            (``base_state.lead`` after the newest joint state).
        q_measured : ndarray, shape (6,)
            Measured head joints (rad) at that instant.
        base_state : BaseState
            Mode and measured base motion.
        dt : float
            Time (s) since the previous call (0 on the first call after ``reset``).
        t : float
            The stamp (s) of the newest target point.

        Returns
        -------
        GazeCommand
        """
        raise NotImplementedError


def approach_parameters(prefix):
    """The parameters of :class:`ApproachPhases`, named ``<prefix><name>`` for a strategy."""
    return (
        ParameterSpec(prefix + 'face_tolerance', math.radians(1.0), 'approach: bearing of the '
                      'target (and whatever else the strategy requires, such as the neck pan) '
                      'below which the robot counts as facing it and starts driving', 'rad',
                      0.001, 0.2),
        ParameterSpec(prefix + 'approach_max_yaw', math.radians(20.0), 'approach: largest '
                      'base rotation per goal, so the base turns no faster than the eyes can '
                      'follow (0: no limit)', 'rad', 0.0, 3.2),
        ParameterSpec(prefix + 'approach_stop_tolerance', 0.01, 'approach: remaining distance '
                      'below which the robot counts as arrived and holds', 'm', 0.0, 0.2),
        ParameterSpec(prefix + 'approach_max_forward', 2.0, 'approach: longest drive per goal '
                      "(within base_driver's max_goal_distance); a farther target is approached "
                      'in goals of this length, renewed every cycle as the robot drives, so the '
                      'base cruises on', 'm', 0.1, 5.0),
    )


class ApproachPhases:
    """The phases of ``approach`` mode (gaze_math A.7) and their base goals, for any strategy.

    ``turn`` until the robot faces the target (``facing``: its bearing, and whatever else the
    strategy requires, within ``face_tolerance``) and the base has stopped turning: the goal
    is the bearing, at most ``max_yaw`` per goal. Then ``drive`` straight the remaining
    distance, at most ``max_forward`` per goal (a goal the base driver accepts; renewed every
    cycle, it moves ahead with the robot), back to ``turn`` if the bearing grows past
    ``REFACE_FACTOR`` times the tolerance. ``arrived`` once the remaining distance is within
    ``stop_tolerance``: a zero goal, kept until :meth:`reset` (a new approach).
    """

    #: Base yaw rate (rad/s) below which the base counts as no longer turning.
    TURNED_RATE = 0.05
    #: A driving robot turns again when the bearing exceeds this many face tolerances.
    REFACE_FACTOR = 3.0

    def __init__(self, face_tolerance, stop_tolerance, max_yaw=0.0, max_forward=math.inf):
        self.face_tolerance = float(face_tolerance)
        self.stop_tolerance = float(stop_tolerance)
        self.max_yaw = float(max_yaw)
        self.max_forward = float(max_forward)
        self.phase = 'turn'

    @classmethod
    def from_params(cls, params, prefix):
        """From the values of :func:`approach_parameters` ``(prefix)`` in ``params``."""
        value = {spec.name[len(prefix):]: float(params.get(spec.name, spec.default))
                 for spec in approach_parameters(prefix)}
        return cls(value['face_tolerance'], value['approach_stop_tolerance'],
                   value['approach_max_yaw'], value['approach_max_forward'])

    def reset(self):
        """Start over: turn first."""
        self.phase = 'turn'

    def update(self, bearing, remaining, yaw_rate, facing=None):
        """This cycle's ``(phase, base_yaw, base_forward)``.

        ``bearing`` (rad, positive left) of the target from the base, ``remaining`` (m) the
        distance still to drive, ``yaw_rate`` (rad/s) the measured base rate; ``facing``
        overrides the bearing test (None: ``|bearing| <= face_tolerance``). The goal is
        relative to the base at the target's instant (``GazeCommand`` semantics).
        """
        if self.phase == 'arrived':
            return self.phase, 0.0, 0.0
        if facing is None:
            facing = abs(bearing) <= self.face_tolerance
        if self.phase == 'drive' and abs(bearing) > self.REFACE_FACTOR * self.face_tolerance:
            self.phase = 'turn'
        if self.phase == 'turn' and facing and abs(yaw_rate) < self.TURNED_RATE:
            self.phase = 'drive'
        if self.phase == 'drive' and remaining <= self.stop_tolerance:
            self.phase = 'arrived'
        if self.phase == 'turn':
            yaw = bearing
            if self.max_yaw > 0.0:
                yaw = max(-self.max_yaw, min(self.max_yaw, yaw))
            return self.phase, yaw, 0.0
        if self.phase == 'drive':
            return self.phase, 0.0, min(remaining, self.max_forward)
        return self.phase, 0.0, 0.0


#: Registered strategies by name.
STRATEGIES = {}


def register_strategy(name, cls):
    """Register a GazeStrategy subclass under the ``strategy`` parameter value ``name``."""
    if not (isinstance(cls, type) and issubclass(cls, GazeStrategy)):
        raise TypeError(f'{cls!r} is not a GazeStrategy subclass')
    STRATEGIES[name] = cls
    return cls


def load_strategies():
    """Import every module of STRATEGY_MODULES that exists; return the registry (name -> class)."""
    for module in STRATEGY_MODULES:
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as exc:
            # A strategy module not written yet is simply absent from the registry.
            if exc.name != module:
                raise
    return STRATEGIES


def make_strategy(name, model, params):
    """A new strategy instance by registered name; ValueError names the known ones."""
    registry = load_strategies()
    if name not in registry:
        raise ValueError(f'unknown strategy {name!r}; registered: {sorted(registry)}')
    return registry[name](model, params)
