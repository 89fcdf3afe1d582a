"""The goal-rate estimator: the same answers as a plain fit of its window, at a bounded cost.

The reference below keeps every sample in a list that it sorts and filters on each goal and
fits from scratch on each question: slow (each goal costs more than the one before) but plainly
right. The estimator must give its answers on any stream, and keep no more than its cap.
"""

import math

from base_driver.profile import MAX_RATE_SAMPLES, RateEstimator
import numpy as np
import pytest

SETTINGS = dict(window=0.3, timeout=0.15, tolerance=0.005, min_rate=0.01, max_rate=0.75)


class ReferenceEstimator:
    """Sort everything, keep the window (then the newest ``max_samples``), fit on demand."""

    def __init__(self, window, timeout, tolerance, min_rate, max_rate, min_samples=5,
                 max_samples=MAX_RATE_SAMPLES):
        self.window, self.timeout, self.tolerance = window, timeout, tolerance
        self.min_rate, self.max_rate = min_rate, max_rate
        self.min_samples, self.max_samples = min_samples, max_samples
        self.clear()

    def clear(self):
        self.samples, self.received = [], None

    def add(self, stamp, value, received):
        self.samples = sorted(self.samples + [(float(stamp), float(value))])
        newest = self.samples[-1][0]
        self.samples = [(t, v) for t, v in self.samples if t >= newest - self.window]
        self.samples = self.samples[-self.max_samples:]
        self.received = float(received)

    def ended(self, now):
        return self.received is None or now - self.received > self.timeout

    def residual(self, rate, value, at):
        t = np.array([s[0] for s in self.samples])
        v = np.array([s[1] for s in self.samples])
        return math.sqrt(float(np.mean((v - (value + rate * (t - at))) ** 2)))

    def agrees(self, rate, value, at):
        return bool(self.samples) and self.residual(rate, value, at) <= self.tolerance

    def line(self, now):
        if len(self.samples) < self.min_samples or self.ended(now):
            return None
        t = np.array([s[0] for s in self.samples])
        v = np.array([s[1] for s in self.samples])
        newest = t[-1]
        if newest - t[0] < 0.5 * self.window:
            return None
        design = np.stack([t - newest, np.ones_like(t)], axis=1)
        (rate, offset), *_ = np.linalg.lstsq(design, v, rcond=None)
        rate, offset = float(rate), float(offset)
        if (self.residual(rate, offset, newest) > self.tolerance
                or not self.min_rate <= abs(rate) <= self.max_rate):
            return None
        return rate, offset + rate * (now - newest)


def random_stream(rng, n):
    """``n`` (stamp, value, received) goals, or None for a clear: steady streams at 30 Hz with
    noise, bursts on one stamp, late (reordered) stamps, gaps, jumps and rests."""
    stamp, value, rate = 100.0, 0.5, 0.2
    out = []
    for _ in range(n):
        kind = rng.choice(['steady', 'burst', 'late', 'gap', 'jump', 'rest', 'clear'],
                          p=[0.6, 0.1, 0.08, 0.05, 0.05, 0.1, 0.02])
        if kind == 'clear':
            out.append(None)
            continue
        dt = {'steady': 1.0 / 30.0, 'burst': 0.0, 'late': -rng.uniform(0.0, 0.2),
              'gap': rng.uniform(0.2, 0.6), 'jump': 1.0 / 30.0, 'rest': 1.0 / 30.0}[kind]
        if kind == 'jump':
            value += rng.uniform(-0.3, 0.3)
        if kind == 'rest':
            rate = 0.0 if rate else rng.uniform(-0.6, 0.6)
        t = stamp + dt
        if kind != 'late':
            stamp = t
            value += rate * dt
        noise = rng.normal(0.0, rng.choice([0.0005, 0.002, 0.01]))
        out.append((t, value + noise, stamp + 0.05 + rng.uniform(0.0, 0.1)))
    return out


@pytest.mark.parametrize('max_samples', [6, 9, MAX_RATE_SAMPLES])
@pytest.mark.parametrize('seed', [1, 2])
def test_the_estimator_answers_as_a_plain_fit_of_its_window(seed, max_samples):
    rng = np.random.default_rng(seed)
    est = RateEstimator(**SETTINGS, max_samples=max_samples)
    ref = ReferenceEstimator(**SETTINGS, max_samples=max_samples)
    lines = capped = 0
    for goal in random_stream(rng, 900):
        if goal is None:
            est.clear()
            ref.clear()
            continue
        est.add(*goal)
        ref.add(*goal)
        assert len(est) == len(ref.samples) <= max_samples
        capped += len(est) == max_samples
        for now in (goal[2], goal[2] + 0.1, goal[2] + 0.2):
            assert est.ended(now) == ref.ended(now)
            expected = ref.line(now)
            got = est.line(now)
            assert (got is None) == (expected is None), (now, got, expected)
            if expected is not None:
                lines += 1
                assert got == pytest.approx(expected, rel=1e-12, abs=1e-12)
                assert est.agrees(*expected, now) == ref.agrees(*expected, now)
        probe = (rng.uniform(-0.6, 0.6), goal[1] + rng.normal(0.0, 0.005), goal[0])
        assert est.agrees(*probe) == ref.agrees(*probe)
    # The streams must have exercised both answers (and the cap when it is small).
    assert lines > 100
    assert capped > 0 or max_samples == MAX_RATE_SAMPLES


def test_a_flood_of_goals_keeps_the_store_at_its_cap_and_fits_once_per_goal(monkeypatch):
    # 20,000 goals 1 us apart (a burst, or a sim clock that barely moves): all within one
    # window, so only the cap bounds what each goal costs.
    est = RateEstimator(**SETTINGS)
    fits = []
    lstsq = np.linalg.lstsq
    monkeypatch.setattr(np.linalg, 'lstsq', lambda *a, **k: fits.append(1) or lstsq(*a, **k))
    n = 20_000
    sizes = []
    for k in range(n):
        est.add(10.0 + k * 1e-6, 0.3 + 0.2 * k * 1e-6, 10.0)
        sizes.append(len(est))
        est.line(10.0)
        est.line(10.01)
    assert sizes[:MAX_RATE_SAMPLES] == list(range(1, MAX_RATE_SAMPLES + 1))
    assert set(sizes[MAX_RATE_SAMPLES:]) == {MAX_RATE_SAMPLES}
    # The answer is the one for the newest samples alone. These span 1 ms of a 0.3 s window
    # (no line), so no fit ran: the span is checked first.
    assert est.line(10.0) is None and fits == []


def test_a_line_is_fitted_once_per_change_of_the_samples(monkeypatch):
    est = RateEstimator(**SETTINGS)
    fits = []
    lstsq = np.linalg.lstsq
    monkeypatch.setattr(np.linalg, 'lstsq', lambda *a, **k: fits.append(1) or lstsq(*a, **k))
    for k in range(12):
        t = 10.0 + k / 30.0
        est.add(t, 1.0 + 0.2 * (t - 10.0), t)
        answers = {est.line(t + d) for d in (0.0, 0.01, 0.02, 0.03)}
    assert len(answers) == 4 and None not in answers        # a line, moved on with ``now``
    first = min(k for k in range(12) if 10.0 + k / 30.0 - 10.0 >= 0.15)
    assert len(fits) == 12 - first                            # one fit per goal, not per call
    est.clear()
    assert len(est) == 0 and est.line(t) is None


def test_the_cap_is_checked():
    with pytest.raises(ValueError, match='max_samples'):
        RateEstimator(**SETTINGS, min_samples=5, max_samples=4)
