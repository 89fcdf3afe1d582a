"""``joint_states`` as ros2_control's joint_state_broadcaster publishes it: parse and track.

Pure Python (no rclpy). A real robot's ``joint_states`` differs from one message with all eight
joints of the suite:

* a joint without a velocity or effort interface carries NaN there (open-loop steppers report
  positions only): NaN means *not reported*, not a bad message;
* several broadcasters may publish on the topic, each with a subset of the joints at its own
  rate (the head at 100 Hz, the wheels at 50 Hz), so a joint's newest reading comes from
  whichever message carried it, with that message's stamp;
* extra joints (casters, a torso) appear and are ignored;
* the joints are named as in the robot's URDF (``head_neck_pan``): a :class:`JointNameMap`
  gives the robot's name of each of the suite's joints.

:func:`parse_joint_state_fields` (and :class:`JointStateReader`, which also keeps a bounded
record of the unknown names seen) turns a message's plain fields into readings of the suite's
joints (:data:`~head_kinematics.description.ALL_JOINTS`, the *canonical* names). A message is
bad as a whole (``ValueError`` with the reason) when its names are duplicated, an array's
length does not fit the names (positions: one per name; velocities, efforts: none or one per
name), a known joint's position is not finite, or a known joint's velocity or effort is
infinite.

:class:`JointTracker` keeps each joint's recent readings, each with its own stamp. It gives a
joint's newest reading, its velocity (the reported one, else estimated from the positions, see
:data:`VELOCITY_WINDOW`), which joints are missing (never heard, or not heard for a timeout),
and a group of joints at one instant (:meth:`JointTracker.sample`: two wheels from separate
messages, one interpolated at the other's stamp).

Angles in rad (metres for a prismatic joint), velocities per second, stamps and durations in s.
"""

from collections import deque
from dataclasses import dataclass
import math

import numpy as np

from .description import ALL_JOINTS

__all__ = [
    'VELOCITY_WINDOW',
    'VELOCITY_MAX_GAP',
    'PAIR_MAX_GAP',
    'MAX_UNKNOWN_NAMES',
    'check_joint_names',
    'JointNameMap',
    'JointStateReadings',
    'parse_joint_state_fields',
    'UnknownJoints',
    'JointStateReader',
    'JointReading',
    'JointSample',
    'JointTracker',
]

#: Span (s) of the readings a velocity is estimated over where none is reported: the slope
#: between a joint's newest reading and its oldest reading at most this much older. A stepper
#: reports positions in whole steps (0.00126 rad here), so a slope between two readings is off
#: by up to one step over their interval: between consecutive readings at 100-120 Hz that is
#: 0.13-0.15 rad/s (a still-moving joint reads 0 or twice its speed); over 0.05 s (5-6
#: intervals) at most 0.025 rad/s, 3 % of the neck's top speed. The price is lag: the estimate
#: is the mean velocity over the window, that of about 25 ms ago.
VELOCITY_WINDOW = 0.05
#: Longest interval (s) between two readings a velocity is still estimated from when the
#: window holds only the newest one (a slow publisher); beyond it the velocity is unknown.
VELOCITY_MAX_GAP = 0.25
#: Largest interval (s) between the two readings of a joint that :meth:`JointTracker.sample`
#: interpolates between to put it at another joint's instant (wheels in separate messages):
#: two periods of a 20 Hz broadcaster, or a 50 Hz one that skipped up to four readings. A
#: wheel accelerating at ``a`` is interpolated within ``a gap^2 / 8`` (12 mrad at 10 rad/s^2).
PAIR_MAX_GAP = 0.1
#: How many distinct unknown joint names :class:`UnknownJoints` remembers.
MAX_UNKNOWN_NAMES = 32


def check_joint_names(names, canonical=ALL_JOINTS):
    """The robot's joint names (one per ``canonical`` joint, in its order) as a tuple.

    ``ValueError`` (naming the offending entries) unless there are as many as ``canonical``,
    each a non-empty string, all distinct.
    """
    names = list(names)
    canonical = tuple(canonical)
    if len(names) != len(canonical):
        raise ValueError(f'{len(names)} names given, expected {len(canonical)}: one per joint, '
                         f'in the order {", ".join(canonical)}')
    empty = [i for i, n in enumerate(names) if not isinstance(n, str) or not n.strip()]
    if empty:
        raise ValueError(f'entries {empty} ({", ".join(canonical[i] for i in empty)}) are empty '
                         'or not strings')
    duplicated = sorted({n for n in names if names.count(n) > 1})
    if duplicated:
        raise ValueError(f'duplicated names {duplicated}')
    return tuple(names)


class JointNameMap:
    """The robot's name of each of the suite's joints, and back.

    Parameters
    ----------
    robot_names : sequence of str, optional
        The robot's names in the order of ``canonical`` (default: the canonical names);
        checked by :func:`check_joint_names`.
    canonical : sequence of str
        The suite's joint names (default :data:`~head_kinematics.description.ALL_JOINTS`).
    """

    def __init__(self, robot_names=None, canonical=ALL_JOINTS):
        self.canonical_names = tuple(canonical)
        self.robot_names = (self.canonical_names if robot_names is None
                            else check_joint_names(robot_names, self.canonical_names))
        self._to_canonical = dict(zip(self.robot_names, self.canonical_names))
        self._to_robot = dict(zip(self.canonical_names, self.robot_names))

    @property
    def is_identity(self):
        """True when the robot uses the canonical names."""
        return self.robot_names == self.canonical_names

    def canonical(self, robot_name):
        """The canonical name of a robot joint name, or None for a joint not in the map."""
        return self._to_canonical.get(robot_name)

    def robot(self, canonical_name):
        """The robot's name of a canonical joint (``KeyError`` for an unknown one)."""
        return self._to_robot[canonical_name]

    def __repr__(self):
        return f'JointNameMap({list(self.robot_names)!r})'


@dataclass(frozen=True)
class JointStateReadings:
    """One message's readings of the suite's joints, keyed by canonical name (message order).

    ``velocities`` and ``efforts`` hold NaN where the message reports none (an empty array, or
    NaN for a joint without that interface). ``unknown``: the names (the robot's spelling) of
    the message's other joints, which were ignored.
    """

    positions: dict
    velocities: dict
    efforts: dict
    unknown: tuple = ()

    @property
    def names(self):
        """Canonical names of the joints read, in message order."""
        return tuple(self.positions)

    def __contains__(self, name):
        return name in self.positions

    def __len__(self):
        return len(self.positions)

    def pairs(self, names=None):
        """``{name: (position, velocity)}`` of the joints read (only ``names`` if given)."""
        keys = self.positions if names is None else [n for n in names if n in self.positions]
        return {n: (self.positions[n], self.velocities[n]) for n in keys}


def parse_joint_state_fields(names, positions, velocities=(), efforts=(), name_map=None):
    """Readings of the suite's joints from a JointState's ``name``, ``position``, ``velocity``
    and ``effort`` fields, as a :class:`JointStateReadings`.

    ``name_map`` (a :class:`JointNameMap`; default: the canonical names) says which names are
    the suite's joints; other names are ignored (listed in ``unknown``) whatever their values.
    Raises ``ValueError`` saying why the message is bad: no names, a duplicated name, a
    position array not one per name, a velocity or effort array neither empty nor one per name,
    a non-finite position, an infinite velocity or effort of one of the suite's joints.
    """
    name_map = _DEFAULT_MAP if name_map is None else name_map
    names = list(names)
    n = len(names)
    if not n:
        raise ValueError('no joint names')
    if len(set(names)) != n:
        duplicated = sorted({x for x in names if names.count(x) > 1})
        raise ValueError(f'duplicated joint names {duplicated}')
    if len(positions) != n:
        raise ValueError(f'{len(positions)} positions for {n} names')
    for field_name, values in (('velocities', velocities), ('efforts', efforts)):
        if len(values) not in (0, n):
            raise ValueError(f'{len(values)} {field_name} for {n} names')
    has_vel, has_eff = len(velocities) == n, len(efforts) == n
    pos, vel, eff, unknown = {}, {}, {}, []
    for i, name in enumerate(names):
        key = name_map.canonical(name)
        if key is None:
            unknown.append(name)
            continue
        p = float(positions[i])
        if not math.isfinite(p):
            raise ValueError(f'non-finite position of {name} ({p})')
        v = float(velocities[i]) if has_vel else math.nan
        if math.isinf(v):
            raise ValueError(f'infinite velocity of {name} ({v})')
        e = float(efforts[i]) if has_eff else math.nan
        if math.isinf(e):
            raise ValueError(f'infinite effort of {name} ({e})')
        pos[key], vel[key], eff[key] = p, v, e
    return JointStateReadings(pos, vel, eff, tuple(unknown))


_DEFAULT_MAP = JointNameMap()


class UnknownJoints:
    """A bounded record of the joint names seen that are none of the suite's joints.

    Remembers up to ``max_names`` distinct names with the number of messages that carried each;
    further names are only counted (``other_names``).
    """

    def __init__(self, max_names=MAX_UNKNOWN_NAMES):
        self.max_names = int(max_names)
        #: ``{name: messages that carried it}`` of the remembered names, first seen first.
        self.counts = {}
        #: Messages that carried at least one unknown name.
        self.messages = 0
        #: Occurrences of names beyond the remembered ones.
        self.other_names = 0

    def add(self, names):
        """Count one message's unknown ``names``; return those seen for the first time (the
        ones to log), never more than the record holds."""
        if not names:
            return []
        self.messages += 1
        new = []
        for name in names:
            if name in self.counts:
                self.counts[name] += 1
            elif len(self.counts) < self.max_names:
                self.counts[name] = 1
                new.append(name)
            else:
                self.other_names += 1
        return new

    def __bool__(self):
        return self.messages > 0

    def summary(self):
        """``'caster_wheel (120), torso (120)'``: each remembered name with its message count,
        and how many occurrences of other names there were; '' when none was seen."""
        text = ', '.join(f'{n} ({c})' for n, c in self.counts.items())
        if self.other_names:
            text += f' and {self.other_names} occurrences of other names'
        return text


class JointStateReader:
    """Parses JointState messages for the suite's joints under the robot's names.

    Parameters
    ----------
    robot_names : sequence of str, optional
        The robot's name of each joint, in :data:`~head_kinematics.description.ALL_JOINTS`
        order (default: the canonical names).
    on_new_unknown : callable, optional
        Called with each unknown joint name the first time a valid message carries it (to log
        it once).
    max_unknown : int
        Distinct unknown names remembered (:class:`UnknownJoints`).
    """

    def __init__(self, robot_names=None, on_new_unknown=None, max_unknown=MAX_UNKNOWN_NAMES):
        self.name_map = JointNameMap(robot_names)
        self.unknown = UnknownJoints(max_unknown)
        self._on_new_unknown = on_new_unknown

    def parse(self, names, positions, velocities=(), efforts=()):
        """:func:`parse_joint_state_fields` under this reader's names; the unknown names of a
        valid message are recorded. ``ValueError`` for a bad message."""
        readings = parse_joint_state_fields(names, positions, velocities, efforts,
                                            self.name_map)
        if readings.unknown:
            for name in self.unknown.add(readings.unknown):
                if self._on_new_unknown is not None:
                    self._on_new_unknown(name)
        return readings

    def parse_message(self, msg):
        """:meth:`parse` of an object with a JointState's ``name``, ``position``, ``velocity``
        and ``effort`` attributes (a sensor_msgs/JointState)."""
        return self.parse(msg.name, msg.position, msg.velocity, getattr(msg, 'effort', ()))


@dataclass(frozen=True)
class JointReading:
    """A joint's newest reading: ``stamp`` (s), ``position``; ``velocity`` the reported one,
    else estimated from the positions (``velocity_estimated``), NaN when neither is known;
    ``effort`` NaN when not reported."""

    stamp: float
    position: float
    velocity: float
    velocity_estimated: bool
    effort: float


@dataclass(frozen=True)
class JointSample:
    """Joints at one instant (:meth:`JointTracker.sample`): ``stamp`` (s), ``positions`` and
    ``velocities`` in the requested order; when impossible, ``positions`` is None, ``reason``
    says why and ``cause`` is one of :attr:`NEVER_HEARD` (a joint has no reading),
    :attr:`NOT_YET` (a joint's readings all came after the instant: its first readings) and
    :attr:`GAP` (its readings around the instant are too far apart)."""

    NEVER_HEARD = 'never_heard'
    NOT_YET = 'not_yet'
    GAP = 'gap'

    stamp: float | None
    positions: np.ndarray | None
    velocities: np.ndarray | None = None
    reason: str | None = None
    cause: str | None = None

    @property
    def ok(self):
        """True when the joints could be put at one instant."""
        return self.positions is not None


class JointTracker:
    """Each joint's recent readings, each with its own stamp.

    Parameters
    ----------
    names : sequence of str
        The joints tracked (canonical names); readings of other joints are ignored.
    timeout : float
        A joint whose newest reading is older than this (s) counts as missing
        (:meth:`missing`); inf: only joints never heard are.
    velocity_window : float
        Span (s) of the velocity estimate where none is reported (:data:`VELOCITY_WINDOW`).
    history : float
        Seconds of readings kept per joint behind its newest (at least ``velocity_window``).
    max_readings : int
        Hard cap on the readings kept per joint.
    restart_after : float
        A reading older than its joint's newest by more than this (s) means the clock started
        over (a restarted simulator): that joint's history is cleared first. A reading older by
        less (a late duplicate) is ignored.
    """

    def __init__(self, names=ALL_JOINTS, timeout=math.inf, velocity_window=VELOCITY_WINDOW,
                 history=0.5, max_readings=256, restart_after=1.0):
        self.names = tuple(names)
        if not self.names or len(set(self.names)) != len(self.names):
            raise ValueError(f'names must be distinct and not empty, got {list(self.names)}')
        if not (timeout > 0.0):
            raise ValueError(f'timeout must be a positive number of seconds, got {timeout!r}')
        if not (math.isfinite(velocity_window) and velocity_window > 0.0):
            raise ValueError('velocity_window must be a positive number of seconds, got '
                             f'{velocity_window!r}')
        if not (math.isfinite(history) and history >= velocity_window):
            raise ValueError(f'history must be at least velocity_window, got {history!r}')
        if int(max_readings) < 2:
            raise ValueError(f'max_readings must be at least 2, got {max_readings!r}')
        self.timeout = float(timeout)
        self.velocity_window = float(velocity_window)
        self.history = float(history)
        self.restart_after = float(restart_after)
        # Per joint: (stamp, position, reported velocity, effort), oldest first.
        self._readings = {n: deque(maxlen=int(max_readings)) for n in self.names}

    def clear(self, names=None):
        """Forget the readings of ``names`` (default: every joint)."""
        for name in self.names if names is None else names:
            self._readings[name].clear()

    def update(self, stamp, readings):
        """Store one message's readings measured at ``stamp`` (s); return the joints updated.

        ``readings``: a :class:`JointStateReadings`, or a mapping ``{name: position}``,
        ``{name: (position, velocity)}`` or ``{name: (position, velocity, effort)}`` (NaN
        velocity, effort: not reported). A reading at a joint's newest stamp replaces it; an
        older one is ignored (see ``restart_after``).
        """
        stamp = float(stamp)
        if not math.isfinite(stamp):
            raise ValueError(f'stamp must be finite, got {stamp!r}')
        if isinstance(readings, JointStateReadings):
            items = ((n, (p, readings.velocities[n], readings.efforts[n]))
                     for n, p in readings.positions.items())
        else:
            items = readings.items()
        values = []
        for name, value in items:
            queue = self._readings.get(name)
            if queue is None:
                continue
            if isinstance(value, (tuple, list)):
                position = float(value[0])
                velocity = float(value[1]) if len(value) > 1 else math.nan
                effort = float(value[2]) if len(value) > 2 else math.nan
            else:
                position, velocity, effort = float(value), math.nan, math.nan
            if not math.isfinite(position) or math.isinf(velocity) or math.isinf(effort):
                raise ValueError(f'{name}: non-finite position or infinite velocity / effort')
            values.append((name, queue, position, velocity, effort))
        updated = []
        for name, queue, position, velocity, effort in values:
            if queue:
                newest = queue[-1][0]
                if stamp < newest - self.restart_after:
                    queue.clear()
                elif stamp < newest:
                    continue
                elif stamp == newest:
                    queue.pop()
            queue.append((stamp, position, velocity, effort))
            horizon = stamp - self.history
            while len(queue) > 2 and queue[1][0] <= horizon:
                queue.popleft()
            updated.append(name)
        return tuple(updated)

    # -- one joint -------------------------------------------------------------------------

    def stamp(self, name):
        """Stamp (s) of the joint's newest reading, or None if never heard."""
        queue = self._readings[name]
        return queue[-1][0] if queue else None

    def reading(self, name):
        """The joint's newest :class:`JointReading`, or None if never heard."""
        queue = self._readings[name]
        if not queue:
            return None
        stamp, position, velocity, effort = queue[-1]
        estimated = not math.isfinite(velocity)
        if estimated:
            velocity = self.estimated_velocity(name)
        return JointReading(stamp, position, velocity, estimated, effort)

    def position(self, name):
        """The joint's newest position, or NaN if never heard."""
        queue = self._readings[name]
        return queue[-1][1] if queue else math.nan

    def velocity(self, name):
        """The joint's velocity at its newest reading: the reported one, else
        :meth:`estimated_velocity`; NaN when neither is known."""
        queue = self._readings[name]
        if not queue:
            return math.nan
        reported = queue[-1][2]
        return reported if math.isfinite(reported) else self.estimated_velocity(name)

    def estimated_velocity(self, name):
        """Velocity at the joint's newest reading from its positions alone (NaN if unknown).

        The slope between the newest reading and the oldest one at most ``velocity_window``
        older; with none there, the reading just before it if at most
        :data:`VELOCITY_MAX_GAP` older. A joint at rest gives exactly 0.
        """
        queue = self._readings[name]
        if len(queue) < 2:
            return math.nan
        t1, x1 = queue[-1][0], queue[-1][1]
        start = t1 - self.velocity_window * (1.0 + 1e-9)
        first = None
        for k in range(len(queue) - 2, -1, -1):
            if queue[k][0] < start:
                break
            first = k
        if first is None:
            first = len(queue) - 2
            if t1 - queue[first][0] > VELOCITY_MAX_GAP:
                return math.nan
        t0, x0 = queue[first][0], queue[first][1]
        return (x1 - x0) / (t1 - t0)

    # -- several joints --------------------------------------------------------------------

    def positions(self, names=None):
        """Newest positions of ``names`` (default: every joint) as an array, or None when one
        of them was never heard."""
        names = self.names if names is None else names
        queues = [self._readings[n] for n in names]
        if not all(queues):
            return None
        return np.array([q[-1][1] for q in queues])

    def velocities(self, names=None):
        """:meth:`velocity` of ``names`` (default: every joint) as an array (NaN: unknown)."""
        return np.array([self.velocity(n) for n in (self.names if names is None else names)])

    def missing(self, now=None, names=None, timeout=None):
        """``{name: why}`` of the joints among ``names`` (default: all) that are missing:
        never heard, or (given ``now``, s, in the stamps' time base) whose newest reading is
        older than ``timeout`` (default: the tracker's). Empty when none is."""
        timeout = self.timeout if timeout is None else float(timeout)
        out = {}
        for name in self.names if names is None else names:
            queue = self._readings[name]
            if not queue:
                out[name] = 'never heard'
            elif now is not None and now - queue[-1][0] > timeout:
                out[name] = f'not heard for {now - queue[-1][0]:.3f} s'
        return out

    def sample(self, names, max_gap=PAIR_MAX_GAP):
        """``names`` at one instant as a :class:`JointSample`: the newest instant all of them
        cover, the oldest of their newest stamps.

        The joint(s) read then give their newest reading; any other joint is interpolated
        linearly between its two readings around that instant (velocity: the reported ones
        interpolated, else its newest :meth:`velocity`), provided they are at most ``max_gap``
        (s) apart. Fails (``reason``) when a joint was never heard or has no such readings.
        """
        queues = [self._readings[n] for n in names]
        never = [n for n, q in zip(names, queues) if not q]
        if never:
            return JointSample(None, None, None, f'{", ".join(never)} never heard',
                               JointSample.NEVER_HEARD)
        stamp = min(q[-1][0] for q in queues)
        positions, velocities = [], []
        for name, queue in zip(names, queues):
            if queue[-1][0] == stamp:
                positions.append(queue[-1][1])
                velocities.append(self.velocity(name))
                continue
            k = len(queue) - 1
            while k > 0 and queue[k - 1][0] > stamp:
                k -= 1
            if k == 0:
                return JointSample(stamp, None, None, f'{name}: no reading kept at or before '
                                   f'{stamp:.3f} s (oldest {queue[0][0]:.3f} s)',
                                   JointSample.NOT_YET)
            (t0, x0, v0, _), (t1, x1, v1, _) = queue[k - 1], queue[k]
            if t1 - t0 > max_gap:
                return JointSample(stamp, None, None, f'{name}: readings at {t0:.3f} s and '
                                   f'{t1:.3f} s, {t1 - t0:.3f} s apart around {stamp:.3f} s '
                                   f'(at most {max_gap:.3f} s)', JointSample.GAP)
            w = (stamp - t0) / (t1 - t0)
            positions.append((1.0 - w) * x0 + w * x1)
            velocities.append((1.0 - w) * v0 + w * v1 if math.isfinite(v0) and math.isfinite(v1)
                              else self.velocity(name))
        return JointSample(stamp, np.array(positions), np.array(velocities))
