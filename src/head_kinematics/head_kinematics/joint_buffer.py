"""A time-indexed buffer of joint states: the joint angles at any stamp, by interpolation.

Cameras and encoders are sampled at different instants (paper 002 names the mismatch as an
error source of the stereo measurement). A consumer that pairs a measurement stamped ``t``
with joint angles asks the buffer for the angles *at* ``t`` instead of taking the newest
message. Pure Python and numpy; no rclpy.

A lookup either succeeds (positions interpolated linearly between the two samples around the
stamp) or fails with an explicit reason:

* ``EMPTY``: nothing stored yet;
* ``TOO_OLD``: the stamp lies before the oldest stored sample (the buffer forgot it);
* ``TOO_NEW``: the stamp lies after the newest sample by more than ``max_extrapolation``
  seconds (the joint states are stale relative to the measurement);
* ``GAP``: the two samples around the stamp are more than ``max_gap`` seconds apart (joint
  states were lost there, so a straight line between them says little).

A stamp after the newest sample but within ``max_extrapolation`` is answered by extrapolating
with the newest sample's velocity where it is known (finite), else by holding its position.

A sample may carry a subset of the joints (a mapping naming some of them): each joint keeps its
own stamps, so joints published by different joint_state_broadcasters, each at its own rate
and instants, are each interpolated between their own samples. A lookup then succeeds only
when it succeeds for every joint; otherwise the reason is that of the joints that fail (in the
order above: a joint never heard, then too old, a gap, too new) and the message names them.
"""

from bisect import bisect_left
from dataclasses import dataclass
import math

import numpy as np

__all__ = ['JointBuffer', 'JointLookup', 'EMPTY', 'TOO_OLD', 'TOO_NEW', 'GAP']

EMPTY = 'empty'
TOO_OLD = 'too_old'
TOO_NEW = 'too_new'
GAP = 'gap'


@dataclass(frozen=True)
class JointLookup:
    """Result of :meth:`JointBuffer.lookup`.

    ``positions`` (rad, in the buffer's joint order) is None when the lookup failed; then
    ``reason`` is one of ``EMPTY``, ``TOO_OLD``, ``TOO_NEW``, ``GAP`` and ``message`` explains
    it with numbers and names the joints concerned. ``gap`` is the time (s) between the two
    samples used (0 for an exact hit or an extrapolation; the largest over the joints), a
    measure of how good the interpolation can be.
    """

    positions: np.ndarray | None
    reason: str | None = None
    message: str = ''
    gap: float = 0.0

    @property
    def ok(self):
        """True when ``positions`` is available."""
        return self.positions is not None


class JointBuffer:
    """Joint positions (and velocities) of named joints over the last ``duration`` seconds.

    Each joint keeps its own samples (see :meth:`add`); ``duration``, ``max_samples`` and the
    lookups apply per joint.

    Parameters
    ----------
    names : sequence of str
        The joints this buffer tracks, in the order of the returned position vectors.
    duration : float
        Seconds of history kept behind the newest sample of any joint (> 0).
    max_extrapolation : float
        Seconds a lookup may lie after a joint's newest sample (>= 0); later stamps are
        ``TOO_NEW``.
    max_samples : int
        Hard cap on stored samples per joint, whatever their rate (> 1).
    max_gap : float
        Largest time (s) between the two samples of a joint a lookup interpolates between
        (> 0).
    """

    def __init__(self, names, duration=2.0, max_extrapolation=0.02, max_samples=2000,
                 max_gap=math.inf):
        self.names = tuple(names)
        if not self.names:
            raise ValueError('names must not be empty')
        if len(set(self.names)) != len(self.names):
            raise ValueError(f'duplicated joint names {list(self.names)}')
        if not (math.isfinite(duration) and duration > 0.0):
            raise ValueError(f'duration must be a positive number of seconds, got {duration!r}')
        if not (math.isfinite(max_extrapolation) and max_extrapolation >= 0.0):
            raise ValueError('max_extrapolation must be a non-negative number of seconds, got '
                             f'{max_extrapolation!r}')
        if not (max_gap > 0.0):
            raise ValueError(f'max_gap must be a positive number of seconds, got {max_gap!r}')
        if int(max_samples) < 2:
            raise ValueError(f'max_samples must be at least 2, got {max_samples!r}')
        self.duration = float(duration)
        self.max_extrapolation = float(max_extrapolation)
        self.max_samples = int(max_samples)
        self.max_gap = float(max_gap)
        self._index = {name: j for j, name in enumerate(self.names)}
        # Per joint (buffer order): sorted stamps, positions and velocities.
        self._stamps = [[] for _ in self.names]
        self._positions = [[] for _ in self.names]
        self._velocities = [[] for _ in self.names]
        self._newest_any = None

    def __len__(self):
        """Number of distinct sample stamps stored (over all joints)."""
        return len(set().union(*self._stamps))

    @property
    def oldest(self):
        """The oldest stamp (s) every joint has a sample at or before (the latest of the joints'
        oldest stamps), or None while a joint has none."""
        if not all(self._stamps):
            return None
        return max(t[0] for t in self._stamps)

    @property
    def newest(self):
        """The newest stamp (s) every joint has a sample at or after (the oldest of the joints'
        newest stamps), or None while a joint has none. With whole samples: the newest
        sample's stamp."""
        if not all(self._stamps):
            return None
        return min(t[-1] for t in self._stamps)

    def newest_of(self, name):
        """Stamp (s) of the newest sample of joint ``name``, or None."""
        t = self._stamps[self._index[name]]
        return t[-1] if t else None

    def clear(self):
        """Forget every sample."""
        for lists in (self._stamps, self._positions, self._velocities):
            for values in lists:
                values.clear()
        self._newest_any = None

    def add(self, stamp, positions, velocities=None):
        """Store one sample at ``stamp`` (s): positions (rad) and optional velocities (rad/s).

        ``positions`` is a vector in the buffer's joint order (every joint), or a mapping
        ``{name: position}`` or ``{name: (position, velocity)}`` naming some or all of the
        buffer's joints (extra names are ignored; ``ValueError`` when it names none): only the
        joints named get a sample at ``stamp``. Samples may arrive out of order; a joint's
        sample at an already stored stamp replaces it. A stamp more than ``duration`` before
        the newest one of any joint means time jumped back (a simulator reset): the history of
        every joint is cleared first. NaN velocity: unknown.
        """
        stamp = float(stamp)
        if not math.isfinite(stamp):
            raise ValueError(f'stamp must be finite, got {stamp!r}')
        joints, pos, vel = self._vectors(positions, velocities)
        if self._newest_any is not None and stamp < self._newest_any - self.duration:
            self.clear()
        for j, p, v in zip(joints, pos, vel):
            t = self._stamps[j]
            i = bisect_left(t, stamp)
            if i < len(t) and t[i] == stamp:
                self._positions[j][i], self._velocities[j][i] = p, v
            else:
                t.insert(i, stamp)
                self._positions[j].insert(i, p)
                self._velocities[j].insert(i, v)
        if self._newest_any is None or stamp > self._newest_any:
            self._newest_any = stamp
        self._trim()

    def _vectors(self, positions, velocities):
        """(joint indices, positions, velocities) of one sample, checked."""
        n = len(self.names)
        if hasattr(positions, 'keys'):
            if velocities is not None:
                raise ValueError('velocities must be part of the mapping')
            joints = [j for j, name in enumerate(self.names) if name in positions]
            if not joints:
                raise ValueError(f'none of the joints {list(self.names)} in the sample')
            values = [positions[self.names[j]] for j in joints]
            if isinstance(values[0], (tuple, list)):
                pos = np.array([v[0] for v in values], dtype=float)
                vel = np.array([v[1] for v in values], dtype=float)
            else:
                pos = np.array(values, dtype=float)
                vel = np.full(len(joints), np.nan)
        else:
            joints = range(n)
            pos = np.array(positions, dtype=float).reshape(-1)
            vel = (np.full(n, np.nan) if velocities is None
                   else np.array(velocities, dtype=float).reshape(-1))
            if pos.shape != (n,) or vel.shape != (n,):
                raise ValueError(f'expected {n} positions and velocities for '
                                 f'{list(self.names)}, got {pos.shape[0]} and {vel.shape[0]}')
        if not np.all(np.isfinite(pos)):
            raise ValueError('non-finite position')
        if np.any(np.isinf(vel)):
            raise ValueError('infinite velocity')
        return list(joints), [float(p) for p in pos], [float(v) for v in vel]

    def _trim(self):
        horizon = self._newest_any - self.duration
        for t, x, v in zip(self._stamps, self._positions, self._velocities):
            # Keep the last sample before the horizon too, so stamps just inside it still
            # interpolate.
            drop = max(bisect_left(t, horizon) - 1, len(t) - self.max_samples)
            if drop > 0:
                del t[:drop]
                del x[:drop]
                del v[:drop]

    def lookup(self, stamp):
        """Joint positions (rad) at ``stamp`` (s) as a :class:`JointLookup`."""
        stamp = float(stamp)
        if not any(self._stamps):
            return JointLookup(None, EMPTY, 'no joint state received yet')
        out = np.empty(len(self.names))
        gap = 0.0
        # reason -> [(severity, joint, message builder, gap)] of the joints that fail
        failed = {}
        for j, name in enumerate(self.names):
            t = self._stamps[j]
            if not t:
                failed.setdefault(EMPTY, []).append((0.0, name, None, 0.0))
                continue
            first, last = t[0], t[-1]
            if stamp < first:
                failed.setdefault(TOO_OLD, []).append((first - stamp, name, (first,), 0.0))
                continue
            if stamp > last:
                ahead = stamp - last
                if ahead > self.max_extrapolation:
                    failed.setdefault(TOO_NEW, []).append((ahead, name, (last,), 0.0))
                    continue
                v = self._velocities[j][-1]
                out[j] = self._positions[j][-1] + (v * ahead if math.isfinite(v) else 0.0)
                continue
            i = bisect_left(t, stamp)
            if t[i] == stamp:
                out[j] = self._positions[j][i]
                continue
            t0, t1 = t[i - 1], t[i]
            if t1 - t0 > self.max_gap:
                failed.setdefault(GAP, []).append((t1 - t0, name, (t0, t1), t1 - t0))
                continue
            w = (stamp - t0) / (t1 - t0)
            out[j] = (1.0 - w) * self._positions[j][i - 1] + w * self._positions[j][i]
            gap = max(gap, t1 - t0)
        if not failed:
            return JointLookup(out, gap=gap)
        for reason in (EMPTY, TOO_OLD, GAP, TOO_NEW):
            if reason in failed:
                return self._failure(reason, stamp, failed[reason])
        raise AssertionError(failed)  # pragma: no cover

    def _failure(self, reason, stamp, joints):
        """The :class:`JointLookup` of the joints that fail for ``reason``; the numbers are
        those of the worst of them."""
        worst = max(joints, key=lambda f: f[0])
        severity, _, numbers, gap = worst
        which = ', '.join(f[1] for f in joints)
        if len(joints) == len(self.names) and len(self.names) > 1:
            which = 'every joint'
        if reason == EMPTY:
            return JointLookup(None, EMPTY, f'no joint state of {which} received yet')
        if reason == TOO_OLD:
            return JointLookup(None, TOO_OLD, f'stamp {stamp:.3f} s is {severity:.3f} s older '
                               f'than the oldest joint state ({numbers[0]:.3f} s) of {which}')
        if reason == TOO_NEW:
            return JointLookup(None, TOO_NEW, f'stamp {stamp:.3f} s is {severity:.3f} s newer '
                               f'than the last joint state ({numbers[0]:.3f} s; at most '
                               f'{self.max_extrapolation:.3f} s allowed) of {which}')
        t0, t1 = numbers
        return JointLookup(None, GAP, f'no joint state of {which} between {t0:.3f} s and '
                           f'{t1:.3f} s around stamp {stamp:.3f} s (gap {t1 - t0:.3f} s, at '
                           f'most {self.max_gap:.3f} s allowed)', gap=gap)

    def latest(self):
        """``(stamp, positions)``: each joint's newest position, and :attr:`newest` (the oldest
        of their stamps); None while a joint has no sample."""
        if not all(self._stamps):
            return None
        return min(t[-1] for t in self._stamps), np.array([x[-1] for x in self._positions])
