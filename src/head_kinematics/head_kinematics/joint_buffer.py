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
    it with numbers. ``gap`` is the time (s) between the two samples used (0 for an exact hit or an
    extrapolation), a measure of how good the interpolation can be.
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

    Parameters
    ----------
    names : sequence of str
        The joints this buffer tracks, in the order of the returned position vectors.
    duration : float
        Seconds of history kept behind the newest sample (> 0).
    max_extrapolation : float
        Seconds a lookup may lie after the newest sample (>= 0); later stamps are ``TOO_NEW``.
    max_samples : int
        Hard cap on stored samples, whatever their rate (> 1).
    max_gap : float
        Largest time (s) between the two samples a lookup interpolates between (> 0).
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
        self._stamps = []
        self._positions = []
        self._velocities = []

    def __len__(self):
        return len(self._stamps)

    @property
    def oldest(self):
        """Stamp (s) of the oldest sample, or None."""
        return self._stamps[0] if self._stamps else None

    @property
    def newest(self):
        """Stamp (s) of the newest sample, or None."""
        return self._stamps[-1] if self._stamps else None

    def clear(self):
        """Forget every sample."""
        self._stamps.clear()
        self._positions.clear()
        self._velocities.clear()

    def add(self, stamp, positions, velocities=None):
        """Store one sample at ``stamp`` (s): positions (rad) and optional velocities (rad/s).

        ``positions`` is a vector in the buffer's joint order, or a mapping ``{name: position}``
        or ``{name: (position, velocity)}`` (extra names are ignored, missing ones raise
        ``ValueError``). Samples may arrive out of order; a sample at an already stored stamp
        replaces it. A stamp more than ``duration`` before the newest one means time jumped
        back (a simulator reset): the history is cleared first.
        """
        stamp = float(stamp)
        if not math.isfinite(stamp):
            raise ValueError(f'stamp must be finite, got {stamp!r}')
        pos, vel = self._vectors(positions, velocities)
        if self._stamps and stamp < self._stamps[-1] - self.duration:
            self.clear()
        i = bisect_left(self._stamps, stamp)
        if i < len(self._stamps) and self._stamps[i] == stamp:
            self._positions[i], self._velocities[i] = pos, vel
        else:
            self._stamps.insert(i, stamp)
            self._positions.insert(i, pos)
            self._velocities.insert(i, vel)
        self._trim()

    def _vectors(self, positions, velocities):
        n = len(self.names)
        if hasattr(positions, 'keys'):
            missing = [name for name in self.names if name not in positions]
            if missing:
                raise ValueError(f'missing joints {missing}')
            values = [positions[name] for name in self.names]
            if values and isinstance(values[0], (tuple, list)):
                pos = np.array([v[0] for v in values], dtype=float)
                vel = np.array([v[1] for v in values], dtype=float)
            else:
                pos = np.array(values, dtype=float)
                vel = np.full(n, np.nan)
            if velocities is not None:
                raise ValueError('velocities must be part of the mapping')
        else:
            pos = np.array(positions, dtype=float).reshape(-1)
            vel = (np.full(n, np.nan) if velocities is None
                   else np.array(velocities, dtype=float).reshape(-1))
        if pos.shape != (n,) or vel.shape != (n,):
            raise ValueError(f'expected {n} positions and velocities for {list(self.names)}, '
                             f'got {pos.shape[0]} and {vel.shape[0]}')
        if not np.all(np.isfinite(pos)):
            raise ValueError('non-finite position')
        if np.any(np.isinf(vel)):
            raise ValueError('infinite velocity')
        return pos, vel

    def _trim(self):
        horizon = self._stamps[-1] - self.duration
        # Keep the last sample before the horizon too, so stamps just inside it still
        # interpolate.
        drop = max(bisect_left(self._stamps, horizon) - 1, len(self._stamps) - self.max_samples)
        if drop > 0:
            del self._stamps[:drop]
            del self._positions[:drop]
            del self._velocities[:drop]

    def lookup(self, stamp):
        """Joint positions (rad) at ``stamp`` (s) as a :class:`JointLookup`."""
        stamp = float(stamp)
        if not self._stamps:
            return JointLookup(None, EMPTY, 'no joint state received yet')
        first, last = self._stamps[0], self._stamps[-1]
        if stamp < first:
            return JointLookup(None, TOO_OLD, f'stamp {stamp:.3f} s is {first - stamp:.3f} s '
                               f'older than the oldest joint state ({first:.3f} s)')
        if stamp > last:
            ahead = stamp - last
            if ahead > self.max_extrapolation:
                return JointLookup(None, TOO_NEW, f'stamp {stamp:.3f} s is {ahead:.3f} s newer '
                                   f'than the last joint state ({last:.3f} s; at most '
                                   f'{self.max_extrapolation:.3f} s allowed)')
            vel = np.nan_to_num(self._velocities[-1], nan=0.0)
            return JointLookup(self._positions[-1] + vel * ahead)
        i = bisect_left(self._stamps, stamp)
        if self._stamps[i] == stamp:
            return JointLookup(self._positions[i].copy())
        t0, t1 = self._stamps[i - 1], self._stamps[i]
        if t1 - t0 > self.max_gap:
            return JointLookup(None, GAP, f'no joint state between {t0:.3f} s and {t1:.3f} s '
                               f'around stamp {stamp:.3f} s (gap {t1 - t0:.3f} s, at most '
                               f'{self.max_gap:.3f} s allowed)', gap=t1 - t0)
        w = (stamp - t0) / (t1 - t0)
        pos = (1.0 - w) * self._positions[i - 1] + w * self._positions[i]
        return JointLookup(pos, gap=t1 - t0)

    def latest(self):
        """``(stamp, positions)`` of the newest sample, or None when empty."""
        if not self._stamps:
            return None
        return self._stamps[-1], self._positions[-1].copy()
