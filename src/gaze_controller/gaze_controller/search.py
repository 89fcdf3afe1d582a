"""The search for a lost target, stage by stage (no rclpy).

While the target is lost the search escalates through the minimal-resource hierarchy, each
stage using one more (and costlier) part of the robot than the one before:

``eyes``
    The neck holds where the loss left it; the eyes alone sweep conjugately (equal pans, equal
    tilts) through :func:`search_pattern`: the centre, then the four corners of the
    ``eye_pan_amplitude`` x ``eye_tilt_amplitude`` box.
``head``
    The neck joins: :func:`head_pattern` turns the neck to each side and up and down, the eyes
    turned the same way by their amplitudes, so the views extend the eyes' sweep outward.
``base``
    The head holds its leading pose (neck and eyes toward the turn's side, level) and the base
    turns on the spot in steps of ``base_step`` toward that side (one goal per step, at the
    base driver's own speed; the cameras look on while it turns), resting ``dwell`` after each,
    for one full turn. In the next cycles the leading pose is tilted by the head stage's
    tilts, first toward the first tilt side, then the other, then level again, so that a
    target above or below behind the robot is found too.

Each stage runs its pattern once, then the next one starts; after the highest stage
(``max_stage``) the search starts over at ``eyes`` from where the robot now is (the target may
have come back). Every stage visits first the side (left / right, then down / up) the target
was last seen on. The search itself never decides that it is over: the caller drops it as soon
as either camera sees the target.

Angles are rad with URDF signs (pan + left, tilt + down; base yaw + left, counter-clockwise
seen from above); times s; speeds rad/s. A head pose of the search is the 4-vector
(neck_pan, neck_tilt, eye_pan, eye_tilt), both eyes at the same angles.
"""

from dataclasses import dataclass
import math

import numpy as np

__all__ = [
    'STAGES',
    'SearchConfig',
    'check_search_config',
    'search_pattern',
    'head_pattern',
    'leading_pose',
    'Sweep',
    'BaseTurn',
    'SearchCommand',
    'Search',
]

#: The search's stages, cheapest first.
STAGES = ('eyes', 'head', 'base')


@dataclass(frozen=True)
class SearchConfig:
    """The search's pattern and speeds (see the module docstring; rad, rad/s, s)."""

    eye_pan_amplitude: float = 0.6
    eye_tilt_amplitude: float = 0.35
    eye_speed: float = 2.5
    head_pan_amplitude: float = 0.5235987755982988
    head_tilt_amplitude: float = 0.5235987755982988
    head_speed: float = 0.7
    dwell: float = 0.2
    base_step: float = 2.967
    max_stage: str = 'base'

    @property
    def stages(self):
        """The stages this search escalates through, in order."""
        return STAGES[:STAGES.index(self.max_stage) + 1]


def check_search_config(cfg, joints):
    """Raise ``ValueError`` naming the fault if ``cfg`` (:class:`SearchConfig`) does not fit
    the robot; ``joints``: ``{name: JointSpec}`` of the description (``lower``, ``upper``
    rad, ``max_velocity`` rad/s).

    Every amplitude must lie inside both sides' range of its joint (a clamped vertex would make
    the pattern lopsided), each speed at most its slowest joint's max speed (a set-point running
    ahead of the stepper would make it lag and skip the dwell), and the base step below half a
    turn (a goal of half a turn or more would not say which way to turn).
    """
    if cfg.max_stage not in STAGES:
        raise ValueError(f'max_stage: {cfg.max_stage!r} not one of {list(STAGES)}')
    groups = (
        ('eye', 'eye', ('left_eye_pan', 'right_eye_pan'), ('left_eye_tilt', 'right_eye_tilt')),
        ('head', 'neck', ('neck_pan',), ('neck_tilt',)),
    )
    for prefix, part, pans, tilts in groups:
        for axis, names in (('pan', pans), ('tilt', tilts)):
            value = getattr(cfg, f'{prefix}_{axis}_amplitude')
            for name in names:
                spec = joints[name]
                if not 0.0 <= value <= min(-spec.lower, spec.upper):
                    raise ValueError(f'{prefix}_{axis}_amplitude: {value!r} rad lies beyond the '
                                     f'{name} range [{spec.lower!r}, {spec.upper!r}]')
        slowest = min(joints[n].max_velocity for n in pans + tilts)
        speed = getattr(cfg, f'{prefix}_speed')
        if not 0.0 < speed <= slowest:
            raise ValueError(f"{prefix}_speed: {speed!r} rad/s is not within (0, {slowest!r}], "
                             f"the {part} joints' max speed")
    if not 0.0 < cfg.base_step < math.pi:
        raise ValueError(f'base_step: {cfg.base_step!r} rad is not within (0, pi)')
    if not cfg.dwell >= 0.0:
        raise ValueError(f'dwell: {cfg.dwell!r} s is negative')


# -- patterns ----------------------------------------------------------------------------------

def _sign(value):
    return -1.0 if value < 0.0 else 1.0


def search_pattern(pan_amplitude, tilt_amplitude, first_side=1.0, first_tilt_side=1.0):
    """Vertices ``[(pan, tilt), ...]`` (rad) of the eyes' sweep.

    The centre, then the four corners of the a x t box, around it:
    (0, 0), (s a, r t), (s a, -r t), (-s a, -r t), (-s a, r t); a = ``pan_amplitude``,
    t = ``tilt_amplitude``, s the sign of ``first_side`` (+1: left first), r that of
    ``first_tilt_side`` (+1: down first). With each amplitude below the camera's view
    (a < 2 x its half view, t likewise) a corner's view overlaps the centre's, so the five
    views tile nearly all of +-(a + half view) x +-(t + half view); edge midpoints would add
    little but time. Toward the diagonals a corner's footprint shrinks (projection): the
    defaults (34 deg, 20 deg) cover +-62 deg x +-38 deg and every direction within 38 deg
    of the head's axis at the dwell points (the moves between them sweep the rest); a t
    above 22 deg opens gaps between the centre's and the corners' views. With a zero
    amplitude the pattern is the line (0, 0), (s a, 0), (-s a, 0) or (0, 0), (0, r t),
    (0, -r t).
    """
    a, t = float(pan_amplitude), float(tilt_amplitude)
    if not (math.isfinite(a) and math.isfinite(t)) or a < 0.0 or t < 0.0:
        raise ValueError(f'amplitudes must be finite and >= 0, got {pan_amplitude!r}, '
                         f'{tilt_amplitude!r}')
    a *= _sign(first_side)
    t *= _sign(first_tilt_side)
    if a == 0.0 and t == 0.0:
        return [(0.0, 0.0)]
    if t == 0.0:
        return [(0.0, 0.0), (a, 0.0), (-a, 0.0)]
    if a == 0.0:
        return [(0.0, 0.0), (0.0, t), (0.0, -t)]
    return [(0.0, 0.0), (a, t), (a, -t), (-a, -t), (-a, t)]


def head_pattern(head_pan, head_tilt, eye_pan, eye_tilt, first_side=1.0, first_tilt_side=1.0):
    """Vertices ``[(neck_pan, neck_tilt, eye_pan, eye_tilt), ...]`` (rad) of the head's sweep.

    Around a diamond: to the first side, over the first tilt side, to the other side, over the
    other tilt side: neck (s P, 0), (0, r T), (-s P, 0), (0, -r T) with the eyes turned the
    same way, (s e, 0), (0, r f), (-s e, 0), (0, -r f); P, T = ``head_pan``, ``head_tilt``
    (neck), e, f = ``eye_pan``, ``eye_tilt`` (the eyes' search amplitudes), s, r the signs of
    ``first_side`` (+1: left first) and ``first_tilt_side`` (+1: down first). At a side
    vertex the cameras look P + e off the head's axis, at a tilt vertex T + f: with the
    defaults (30 + 34 deg, 30 + 20 deg) the views reach 94 deg to either side and 73 deg up
    and down, and the diagonal moves between the vertices sweep the corners between. A zero
    neck amplitude drops its two vertices (both zero: no vertex).
    """
    values = (head_pan, head_tilt, eye_pan, eye_tilt)
    if not all(math.isfinite(v) and v >= 0.0 for v in values):
        raise ValueError(f'amplitudes must be finite and >= 0, got {values!r}')
    s, r = _sign(first_side), _sign(first_tilt_side)
    p, t, e, f = (float(v) for v in values)
    sides = [(s * p, 0.0, s * e, 0.0), (-s * p, 0.0, -s * e, 0.0)] if p > 0.0 else []
    tilts = [(0.0, r * t, 0.0, r * f), (0.0, -r * t, 0.0, -r * f)] if t > 0.0 else []
    if sides and tilts:
        return [sides[0], tilts[0], sides[1], tilts[1]]
    return sides + tilts


def leading_pose(head_pan, eye_pan, side, head_tilt=0.0, eye_tilt=0.0, tilt_side=0.0):
    """The head pose (neck_pan, neck_tilt, eye_pan, eye_tilt) (rad) while the base turns toward
    ``side`` (+1 left): neck and eyes turned that way by their pan amplitudes, so the views run
    ahead of the turn (head_pan + eye_pan + half a view off the base's heading); level with
    ``tilt_side`` 0, else tilted by ``head_tilt`` and ``eye_tilt`` toward its sign (+1 down)."""
    s = _sign(side)
    r = 0.0 if tilt_side == 0.0 else _sign(tilt_side)
    return (s * float(head_pan), r * float(head_tilt), s * float(eye_pan), r * float(eye_tilt))


# -- set-point sweep ---------------------------------------------------------------------------

class Sweep:
    """A set-point (n axes, rad) moving through vertices, resting at each.

    Between vertices the set-point moves in a straight line, each axis at most its ``speed``
    (rad/s; a scalar for every axis or one per axis), all axes arriving together, so the
    steppers follow it at a steady speed instead of slewing at their maximum. At a vertex it
    rests ``dwell`` s, counted once the measured joints got there (within ``ARRIVED`` rad on
    every axis: 1.7 deg, some 10 px in the reference cameras' images, so the cameras see
    nearly what they see from the vertex while the steppers settle the rest), or
    ``SETTLE_MAX`` s after the set-point did if they cannot. After the last vertex it starts
    again at the first; ``laps`` counts the passes completed.
    """

    ARRIVED = 0.03
    SETTLE_MAX = 0.5
    #: A longer gap between updates (a busy machine) moves the set-point by this much time only.
    MAX_STEP = 0.2

    def __init__(self, vertices, speed, dwell, start, now):
        if len(vertices) == 0:
            raise ValueError('a sweep needs at least one vertex')
        self.vertices = [np.array(v, dtype=float) for v in vertices]
        n = len(self.vertices[0])
        if any(v.shape != (n,) for v in self.vertices):
            raise ValueError('every vertex needs the same number of axes')
        speeds = np.broadcast_to(np.asarray(speed, dtype=float), (n,)).copy()
        if not (np.all(speeds > 0.0) and dwell >= 0.0):
            raise ValueError(f'speeds must be > 0 and dwell >= 0, got {speed!r}, {dwell!r}')
        self.speeds = speeds
        self.dwell = float(dwell)
        self.setpoint = np.array(start, dtype=float)
        if self.setpoint.shape != (n,):
            raise ValueError(f'start needs {n} axes, got {start!r}')
        self.index = 0
        self.laps = 0
        self.time = float(now)
        self._reached_at = None   # time the set-point reached the vertex
        self._rest_from = None    # time the dwell started

    @property
    def target(self):
        """The vertex the set-point is heading for or resting at."""
        return self.vertices[self.index]

    def update(self, now, measured=None):
        """The set-point (tuple, rad) at time ``now`` (s); ``measured``: the joints' angles on
        the same axes (rad) or None (unknown)."""
        dt = min(max(float(now) - self.time, 0.0), self.MAX_STEP)
        self.time = float(now)
        d = self.target - self.setpoint
        remaining = float(np.max(np.abs(d) / self.speeds))  # s to the vertex
        if remaining > 0.0:
            if dt < remaining:
                self.setpoint = self.setpoint + d * (dt / remaining)
                return tuple(self.setpoint)
            self.setpoint = self.target.copy()
        if self._reached_at is None:
            self._reached_at = now
        if self._rest_from is None:
            there = measured is not None and np.max(np.abs(
                np.asarray(measured, dtype=float) - self.target)) <= self.ARRIVED
            if there or now - self._reached_at >= self.SETTLE_MAX:
                self._rest_from = now
        if self._rest_from is not None and now - self._rest_from >= self.dwell:
            self.index = (self.index + 1) % len(self.vertices)
            if self.index == 0:
                self.laps += 1
            self._reached_at = self._rest_from = None
        return tuple(self.setpoint)


# -- base turn ---------------------------------------------------------------------------------

class BaseTurn:
    """The base turning on the spot in steps toward one side, for one full turn.

    Step k (k = 1 .. n, n = ceil(2 pi / ``step``)) asks for the heading h0 + s min(k ``step``,
    2 pi) (rad, odometry frame, continuous; h0 the heading at the start, s the side, +1 left).
    A step is done once the base is within ``ARRIVED`` rad of it and turns slower than
    ``STILL`` rad/s, or once it has not turned by ``STALL_ANGLE`` over ``STALL_TIME`` s (a
    blocked base, a refused goal); then it rests ``dwell`` s and the next step starts.
    """

    ARRIVED = 0.03
    STILL = 0.05
    STALL_ANGLE = 0.005
    STALL_TIME = 1.0

    def __init__(self, step, side, dwell, heading, now):
        if not 0.0 < step < math.pi:
            raise ValueError(f'step must be within (0, pi) rad, got {step!r}')
        self.step = float(step)
        self.side = _sign(side)
        self.dwell = float(dwell)
        self.start_heading = float(heading)
        self.steps = int(math.ceil(2.0 * math.pi / self.step - 1e-9))
        self.done_steps = 0
        self.goal = None          # heading (rad) of the running step, None while resting
        self._rest_from = float(now) - self.dwell  # the first step starts at once
        self._stall = (float(now), float(heading))

    @property
    def finished(self):
        """True once every step of the full turn was done."""
        return self.done_steps >= self.steps and self.goal is None

    def update(self, now, heading, rate):
        """The heading (rad, odometry frame) to send as a new goal now, or None (nothing new).

        ``heading``: the base's measured heading (rad, continuous), ``rate`` its yaw rate
        (rad/s).
        """
        now, heading = float(now), float(heading)
        if self.goal is None:
            if self.done_steps >= self.steps or now - self._rest_from < self.dwell:
                return None
            k = self.done_steps + 1
            self.goal = self.start_heading + self.side * min(k * self.step, 2.0 * math.pi)
            self._stall = (now, heading)
            return self.goal
        if abs(heading - self.goal) <= self.ARRIVED and abs(rate) <= self.STILL:
            self._end_step(now)
        elif abs(heading - self._stall[1]) > self.STALL_ANGLE:
            self._stall = (now, heading)
        elif now - self._stall[0] >= self.STALL_TIME:
            self._end_step(now)
        return None

    def _end_step(self, now):
        self.done_steps += 1
        self.goal = None
        self._rest_from = now


# -- the search --------------------------------------------------------------------------------

@dataclass
class SearchCommand:
    """One update's output: ``head`` (neck_pan, neck_tilt, eye_pan, eye_tilt) (rad) to command;
    ``base_heading``: a new base goal, the heading (rad, odometry frame) to turn to, or None;
    ``stage``: the running stage; ``started``: the stage began with this update."""

    head: tuple
    base_heading: float = None
    stage: str = 'eyes'
    started: bool = False


class Search:
    """The staged search (module docstring) from the head pose at its start.

    ``neck``: the neck (pan, tilt) (rad) the eyes stage holds; ``eyes``: the eyes' measured
    (pan, tilt) (rad), where the set-point starts; ``side``: (pan side, tilt side) the target
    was last seen on (+1: left, below); ``now``: s.
    """

    def __init__(self, cfg, neck, eyes, side, now):
        self.cfg = cfg
        self.side = (_sign(side[0]), _sign(side[1]))
        self.stage = None
        self.cycles = 0           # times the search went through every stage
        self._sweep = None
        self._turn = None
        self._new_stage = False   # a stage started since the last update
        self._heading = None      # the base's heading at the last update (rad) or None
        self._start_stage('eyes', np.array([*neck, *eyes], dtype=float), now)

    @property
    def speeds(self):
        """Set-point speeds (rad/s) of (neck_pan, neck_tilt, eye_pan, eye_tilt)."""
        c = self.cfg
        return (c.head_speed, c.head_speed, c.eye_speed, c.eye_speed)

    def _start_stage(self, stage, start, now):
        c, (s, r) = self.cfg, self.side
        neck = start[:2]
        self.stage = stage
        self._new_stage = True
        if stage == 'eyes':
            vertices = [(*neck, p, t) for p, t in search_pattern(
                c.eye_pan_amplitude, c.eye_tilt_amplitude, s, r)]
        elif stage == 'head':
            vertices = head_pattern(c.head_pan_amplitude, c.head_tilt_amplitude,
                                    c.eye_pan_amplitude, c.eye_tilt_amplitude, s, r)
            if not vertices:  # no neck amplitude: nothing for the head to add
                self._next_stage(start, now)
                return
        else:
            if self._heading is None:  # the base's heading unknown: it cannot turn in steps
                self._next_stage(start, now)
                return
            # Level in the first cycle, then toward the first tilt side, then the other.
            tilt_side = (0.0, r, -r)[self.cycles % 3]
            vertices = [leading_pose(c.head_pan_amplitude, c.eye_pan_amplitude, s,
                                     c.head_tilt_amplitude, c.eye_tilt_amplitude, tilt_side)]
            self._turn = BaseTurn(c.base_step, s, c.dwell, self._heading, now)
        self._sweep = Sweep(vertices, self.speeds, c.dwell, start, now)

    def _next_stage(self, start, now):
        stages = self.cfg.stages
        i = stages.index(self.stage) + 1 if self.stage in stages else 0
        if i >= len(stages):
            self.cycles += 1
            i = 0
        self._start_stage(stages[i], start, now)

    def update(self, now, head, heading=None, rate=0.0):
        """The :class:`SearchCommand` at time ``now`` (s).

        ``head``: the measured (neck_pan, neck_tilt, eye_pan, eye_tilt) (rad; eyes: the mean
        of both), or None; ``heading``: the base's measured heading (rad, odometry frame,
        continuous) and ``rate`` its yaw rate (rad/s), heading None while unknown (no wheel
        joint states: the base stage is then skipped).
        """
        self._heading = None if heading is None else float(heading)
        if self.stage == 'base' and heading is None:
            self._next_stage(self._sweep.setpoint.copy(), now)
        setpoint = self._sweep.update(now, head)
        goal = None
        if self.stage == 'base':
            goal = self._turn.update(now, heading, rate)
            if self._turn.finished:
                self._next_stage(np.array(setpoint), now)
        elif self._sweep.laps > 0:
            self._next_stage(np.array(setpoint), now)
            setpoint = self._sweep.update(now, head)
        started, self._new_stage = self._new_stage, False
        return SearchCommand(head=tuple(float(v) for v in setpoint), base_heading=goal,
                             stage=self.stage, started=started)
