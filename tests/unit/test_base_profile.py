"""Motion profiles: limits hold on every sample, goals end exactly, newer goals stay smooth."""

import math

from base_driver.diff_drive import DiffDrive, limits_from_base, MotionLimits
from base_driver.profile import (clamp_twist, plan_trapezoid, ramp, rotate_then_drive_step,
                                 stop_step, velocity_step)
from head_kinematics.description import load_description
import numpy as np
import pytest

BASE = load_description().base
DRIVE = DiffDrive.from_base(BASE)
LIMITS = MotionLimits(linear_velocity=limits_from_base(BASE)['linear_velocity'][0],
                      linear_acceleration=1.0, yaw_rate=1.5, yaw_acceleration=2.5,
                      stop_deceleration=limits_from_base(BASE)['stop_deceleration'][0])
DT = 0.02
# Rounding slack on sampled limits: accelerations come from differences of floats.
EPS = 1e-9


def sample(plan, dt=0.001):
    t = np.arange(0.0, plan.duration + 2 * dt, dt)
    xs, vs = zip(*(plan.sample(ti) for ti in t))
    return t, np.array(xs), np.array(vs)


@pytest.mark.parametrize('distance, v0', [
    (1.0, 0.0), (0.05, 0.0), (3.0, 0.0), (-2.0, 0.0),   # from rest, short and long
    (1.0, 0.8), (0.2, 1.0),                             # moving toward, overshooting
    (1.0, -0.7), (-1.0, 0.9),                           # moving away
    (2.0, 1.4), (0.0, 0.5)])                            # too fast, stop goal
def test_trapezoid_never_exceeds_its_limits_and_ends_on_target(distance, v0):
    vmax, amax = 1.0, 1.5
    plan = plan_trapezoid(distance, v0, vmax, amax)
    t, x, v = sample(plan)
    assert x[-1] == distance and v[-1] == 0.0
    assert x[0] == 0.0 and v[0] == pytest.approx(v0)
    accel = np.diff(v) / np.diff(t)
    assert np.all(np.abs(accel) <= amax + 1e-6)
    # Once within the limit the speed stays there.
    within = np.abs(v) <= vmax + EPS
    assert np.all(within[np.argmax(within):])
    # Position is the integral of velocity (no jumps); the trapezoidal rule is exact but for
    # the samples that straddle a change of acceleration.
    dt = np.diff(t)
    assert np.allclose(np.diff(x), 0.5 * (v[1:] + v[:-1]) * dt, rtol=0.0, atol=amax * dt[0] ** 2)


def test_rest_to_rest_trapezoid_is_time_optimal():
    vmax, amax = 1.0, 1.0
    # 3 m: 1 s up, 2 s cruise, 1 s down.
    assert plan_trapezoid(3.0, 0.0, vmax, amax).duration == pytest.approx(4.0)
    # 0.25 m: triangle, peak 0.5 m/s, 0.5 s each way.
    plan = plan_trapezoid(0.25, 0.0, vmax, amax)
    assert plan.duration == pytest.approx(1.0)
    assert plan.peak_speed() == pytest.approx(0.5)


def test_trapezoid_refuses_bad_limits():
    with pytest.raises(ValueError, match='max_acceleration'):
        plan_trapezoid(1.0, 0.0, 1.0, 0.0)
    with pytest.raises(ValueError, match='finite'):
        plan_trapezoid(float('nan'), 0.0, 1.0, 1.0)


def test_ramp_is_exact():
    v, dx = ramp(0.0, 1.0, 2.0, 0.1)
    assert (v, dx) == pytest.approx((0.2, 0.01))
    v, dx = ramp(0.9, 1.0, 2.0, 0.1)    # reaches 1.0 after 0.05 s
    assert (v, dx) == pytest.approx((1.0, 0.5 * 1.9 * 0.05 + 0.05))


class Base:
    """Commanded base state driven by the profile functions, with its sampled history."""

    def __init__(self):
        self.s = 0.0
        self.theta = 0.0
        self.linear = 0.0
        self.angular = 0.0
        self.log = [(0.0, 0.0)]

    def apply(self, step):
        self.s += step.ds
        self.theta += step.dtheta
        self.linear, self.angular = step.linear, step.angular
        self.log.append((step.linear, step.angular))
        return step

    def goal(self, heading, s_goal, n):
        done = False
        for _ in range(n):
            step = self.apply(rotate_then_drive_step(
                heading - self.theta, s_goal - self.s, self.linear, self.angular, LIMITS, DT))
            if step.done:
                done = True
                break
        return done


def check_limits(log, limits=LIMITS, dt=DT):
    v = np.array(log)
    assert np.all(np.abs(v[:, 0]) <= limits.linear_velocity + EPS)
    assert np.all(np.abs(v[:, 1]) <= limits.yaw_rate + EPS)
    dv = np.abs(np.diff(v, axis=0))
    assert np.all(dv[:, 0] <= limits.linear_acceleration * dt + EPS)
    assert np.all(dv[:, 1] <= limits.yaw_acceleration * dt + EPS)
    # Rotate, then drive: never both at once.
    assert not np.any((np.abs(v[:, 0]) > EPS) & (np.abs(v[:, 1]) > EPS))


def test_rotate_then_drive_reaches_the_goal_within_limits():
    base = Base()
    assert base.goal(math.radians(120.0), 2.5, 1000)
    assert base.theta == pytest.approx(math.radians(120.0), abs=1e-12)
    assert base.s == pytest.approx(2.5, abs=1e-12)
    check_limits(base.log)
    v = np.array(base.log)
    turning = np.nonzero(np.abs(v[:, 1]) > 0)[0]
    driving = np.nonzero(np.abs(v[:, 0]) > 0)[0]
    assert turning.max() < driving.min()
    # It used the limits (a profile that crawls would also "stay within" them).
    assert np.max(np.abs(v[:, 0])) == pytest.approx(LIMITS.linear_velocity)
    assert np.max(np.abs(v[:, 1])) == pytest.approx(LIMITS.yaw_rate)


def test_newer_goal_mid_drive_keeps_the_velocity_continuous():
    base = Base()
    assert not base.goal(0.0, 3.0, 80)          # cruising at full speed
    assert base.linear == pytest.approx(LIMITS.linear_velocity)
    speed_before = base.linear
    # The goal is now 0.3 m shorter: no jump to zero, the base brakes from where it is.
    assert base.goal(0.0, 2.7, 1000)
    check_limits(base.log)
    v = np.array(base.log)[:, 0]
    k = 81
    assert v[k] >= speed_before - LIMITS.linear_acceleration * DT - EPS
    assert base.s == pytest.approx(2.7, abs=1e-12)


def test_newer_goal_mid_turn_reverses_smoothly():
    base = Base()
    assert not base.goal(math.radians(90.0), 0.0, 30)
    omega_before = base.angular
    assert omega_before > 0.5
    assert base.goal(math.radians(-30.0), 0.0, 1000)
    check_limits(base.log)
    assert base.theta == pytest.approx(math.radians(-30.0), abs=1e-12)
    w = np.array(base.log)[:, 1]
    assert w[31] == pytest.approx(omega_before - LIMITS.yaw_acceleration * DT)


def test_heading_change_while_driving_brakes_then_turns_then_drives():
    base = Base()
    base.goal(0.0, 3.0, 60)
    s_at_change = base.s
    assert base.goal(math.radians(45.0), s_at_change + 1.0, 2000)
    check_limits(base.log)
    assert base.theta == pytest.approx(math.radians(45.0), abs=1e-12)


def test_resending_the_same_goal_changes_nothing():
    once, resent = Base(), Base()
    once.goal(math.radians(60.0), 1.0, 2000)
    for _ in range(2000):
        step = resent.apply(rotate_then_drive_step(
            math.radians(60.0) - resent.theta, 1.0 - resent.s, resent.linear, resent.angular,
            LIMITS, DT))
        if step.done:
            break
    assert np.allclose(once.log, resent.log)


def test_velocity_mode_ramps_within_limits():
    base = Base()
    for _ in range(100):
        base.apply(velocity_step(base.linear, base.angular, 0.5, 0.8, LIMITS, DT))
    assert (base.linear, base.angular) == pytest.approx((0.5, 0.8))
    for _ in range(100):
        base.apply(velocity_step(base.linear, base.angular, -0.5, 0.0, LIMITS, DT))
    v = np.array(base.log)
    dv = np.abs(np.diff(v, axis=0))
    assert np.all(dv[:, 0] <= LIMITS.linear_acceleration * DT + EPS)
    assert np.all(dv[:, 1] <= LIMITS.yaw_acceleration * DT + EPS)
    assert base.linear == pytest.approx(-0.5)


def test_stop_brakes_both_wheels_in_proportion_at_the_limit():
    linear, angular = 0.5, 0.6
    rim = DRIVE.max_wheel_rate(linear, angular) * DRIVE.wheel_radius
    t, distance, heading = 0.0, 0.0, 0.0
    while True:
        step = stop_step(linear, angular, DRIVE, LIMITS.stop_deceleration, DT)
        if step.linear:
            assert step.angular / step.linear == pytest.approx(angular / linear)  # same arc
        distance += step.ds
        heading += step.dtheta
        t += DT
        linear, angular = step.linear, step.angular
        if step.done:
            break
    assert (linear, angular) == (0.0, 0.0)
    stop_time = rim / LIMITS.stop_deceleration
    assert t == pytest.approx(stop_time, abs=DT)
    assert distance == pytest.approx(0.5 * 0.5 * stop_time, rel=1e-9)
    assert heading == pytest.approx(0.5 * 0.6 * stop_time, rel=1e-9)


def test_clamp_twist_keeps_the_curvature_and_reports():
    lin, ang, clamped = clamp_twist(3.0, 1.0, LIMITS, DRIVE, BASE.wheel_max_velocity)
    assert clamped
    assert abs(lin) <= LIMITS.linear_velocity + EPS
    assert DRIVE.max_wheel_rate(lin, ang) <= BASE.wheel_max_velocity + EPS
    assert ang / lin == pytest.approx(1.0 / 3.0)
    assert clamp_twist(0.2, -0.3, LIMITS, DRIVE, BASE.wheel_max_velocity) == (0.2, -0.3, False)
    lin, ang, clamped = clamp_twist(0.0, -9.0, LIMITS, DRIVE, BASE.wheel_max_velocity)
    assert clamped and (lin, ang) == (0.0, -LIMITS.yaw_rate)


def test_turn_settles_onto_a_moving_heading_at_its_rate():
    rate = 0.3
    base = Base()
    heading0 = 0.4
    for k in range(200):
        t = k * DT
        base.apply(rotate_then_drive_step(heading0 + rate * t - base.theta, 0.0, base.linear,
                                          base.angular, LIMITS, DT, heading_rate=rate))
    check_limits(base.log)
    assert base.theta == pytest.approx(heading0 + rate * 200 * DT, abs=1e-9)
    w = np.array(base.log)[-50:, 1]
    assert np.all(w == pytest.approx(rate, abs=1e-12))     # on the line: no more corrections
    with pytest.raises(ValueError, match='heading_rate'):
        rotate_then_drive_step(0.1, 0.0, 0.0, 0.0, LIMITS, DT, heading_rate=LIMITS.yaw_rate)


def estimator():
    from base_driver.profile import RateEstimator
    return RateEstimator(window=0.3, timeout=0.15, tolerance=0.005, min_rate=0.01,
                         max_rate=0.75)


def test_rate_estimator_finds_a_steady_stream():
    est = estimator()
    rng = np.random.default_rng(3)
    latency = 0.1     # the samples arrive 0.1 s after their stamps
    for k in range(20):
        est.add(10.0 + k / 30.0, 1.0 + 0.2 * k / 30.0 + rng.normal(0.0, 0.001),
                10.0 + k / 30.0 + latency)
    last = 10.0 + 19 / 30.0
    rate, value = est.line(last + latency)
    assert rate == pytest.approx(0.2, abs=0.02)
    assert value == pytest.approx(1.0 + 0.2 * (19 / 30.0 + latency), abs=0.003)
    assert not est.ended(last + latency + 0.1)
    assert est.line(last + latency + 0.2) is None and est.ended(last + latency + 0.2)


def test_rate_estimator_confirms_a_known_line_with_too_few_samples_for_its_own():
    est = estimator()
    assert not est.agrees(0.2, 1.0, 10.0)                    # no samples: nothing confirmed
    for t in (10.0, 10.3):                                   # a gap: two samples in 0.3 s
        est.add(t, 1.0 + 0.2 * (t - 10.0), t)
    assert est.line(10.3) is None
    assert est.agrees(0.2, 1.0, 10.0) and est.agrees(0.2, 1.06, 10.3)
    assert not est.agrees(0.0, 1.0, 10.0)                    # at rest: 0.06 rad off
    est.add(10.33, 1.5, 10.33)                               # a jump
    assert not est.agrees(0.2, 1.0, 10.0)


@pytest.mark.parametrize('kind', ['step', 'at rest', 'too few', 'too fast', 'scattered'])
def test_rate_estimator_sees_no_motion_where_there_is_none(kind):
    est = estimator()
    rng = np.random.default_rng(4)
    n = 3 if kind == 'too few' else 12
    for k in range(n):
        t = k / 30.0
        value = {'step': 0.5 * (k > 6), 'at rest': 1.0 + rng.normal(0.0, 0.0005),
                 'too few': 0.2 * t, 'too fast': 1.0 * t,
                 'scattered': 0.2 * t + rng.normal(0.0, 0.02)}[kind]
        est.add(t, value, t)
    assert est.line(n / 30.0) is None


@pytest.mark.parametrize('behind, speed', [(0.01, 0.3), (0.3, 0.0), (0.3, 0.8)],
                         ids=['a little, at its rate', 'far, at rest', 'far, fast'])
def test_a_base_ahead_of_a_moving_heading_waits_for_it_and_never_turns_back(behind, speed):
    # The heading moves at 0.3 rad/s and starts `behind` rad behind the base: the base slows
    # down (to rest at most) and lets it come, then settles on it at its rate.
    rate = 0.3
    base = Base()
    base.angular = speed
    base.log = [(0.0, speed)]
    for k in range(300):
        t = k * DT
        base.apply(rotate_then_drive_step(-behind + rate * t - base.theta, 0.0, base.linear,
                                          base.angular, LIMITS, DT, heading_rate=rate))
    check_limits(base.log)
    w = np.array(base.log)[:, 1]
    assert np.all(w >= 0.0)                                   # never against the heading
    assert base.theta == pytest.approx(-behind + rate * 300 * DT, abs=1e-9)
