"""Stepper emulation of the head joints: speed, ramp, whole steps, clamping, partial commands,
following a moving command."""

import math

import numpy as np
import pytest

from head_kinematics.description import HEAD_JOINTS, load_description
from sim_bridge.stepper import move_duration, plan_move, StepperBank

DESC = load_description()
EYE = DESC.joint('left_eye_pan')
NECK = DESC.joint('neck_pan')
STEP = EYE.step


DT = 1.0 / 240.0
VMAX = np.array([DESC.joint(n).max_velocity for n in HEAD_JOINTS])
AMAX = np.array([DESC.joint(n).max_acceleration for n in HEAD_JOINTS])


def bank():
    return StepperBank.from_description(DESC, HEAD_JOINTS, dt=DT)


def run(b, duration, command=None):
    """Advance ``b`` for ``duration`` s; ``command(t)`` -> (positions, velocities) is given at
    every step first, as the head controller does. Returns (t, q, v) arrays."""
    ts, qs, vs = [], [], []
    t = 0.0
    for k in range(int(round(duration / DT))):
        if command is not None:
            b.command(*command(t))
        q, v = b.advance()
        t = (k + 1) * DT
        ts.append(t)
        qs.append(q)
        vs.append(v)
    return np.array(ts), np.array(qs), np.array(vs)


def test_ramp_values_are_the_documented_ones():
    assert math.degrees(EYE.max_velocity) == pytest.approx(200.0)
    assert math.degrees(EYE.max_acceleration) == pytest.approx(2000.0)
    assert math.degrees(NECK.max_velocity) == pytest.approx(43.2)
    assert math.degrees(NECK.max_acceleration) == pytest.approx(200.0)
    assert math.degrees(STEP) == pytest.approx(0.072)


def test_20_deg_saccade_takes_the_trapezoid_time_and_ends_on_a_step():
    b = bank()
    b.command({'left_eye_pan': math.radians(20.0)})
    final = b.targets()[2]
    # 20 deg = 277.8 steps: the driver goes to the nearest whole step.
    assert final / STEP == pytest.approx(round(final / STEP), abs=1e-9)
    assert abs(final - math.radians(20.0)) <= STEP / 2
    expected = move_duration(final, EYE.max_velocity, EYE.max_acceleration)
    assert expected == pytest.approx(2.0 * math.sqrt(math.degrees(final) / 2000.0))
    ts, q, v = run(b, 0.4)
    np.testing.assert_allclose(q / STEP, np.round(q / STEP), atol=1e-9)
    t_arrive = ts[np.argmax(np.isclose(q[:, 2], final, atol=1e-12))]
    # Time-optimal to within the drivers' period: the speed changes once per period (so the
    # ramp runs up to half a period ahead of the continuous one) and the reported position is
    # the nearest step (on it half a step early).
    assert expected - 3 * DT <= t_arrive <= expected + 2 * DT
    assert np.all(np.isclose(q[ts >= t_arrive, 2], final, atol=1e-12))  # and it stays
    assert not b.moving()[2]


def test_speed_and_acceleration_never_exceed_the_limits():
    b = bank()
    targets = np.array([0.5, -0.5, -0.7, 0.6, 0.7, -0.2])
    b.command(targets)
    run(b, 0.15)
    b.command({'left_eye_pan': 0.4, 'neck_tilt': 0.3})  # a new command mid-move, reversing
    ts, q, v = run(b, 3.0)
    assert np.all(np.abs(v) <= VMAX + 1e-9)
    acc = np.abs(np.diff(v, axis=0)) / DT
    assert np.all(acc <= AMAX * (1 + 1e-6))
    for lag in (1, 20, 200):
        dq = np.abs(q[lag:] - q[:-lag])
        assert np.all(dq <= VMAX * lag * DT + STEP + 1e-9)
    np.testing.assert_allclose(q[-1], b.targets(), atol=1e-12)


def test_a_moving_command_is_followed_without_lag():
    b = bank()
    rate = math.radians(50.0)
    ts, q, _ = run(b, 0.8, lambda t: ([0.0, 0.0, rate * t, 0.0, 0.0, 0.0],
                                      [0.0, 0.0, rate, 0.0, 0.0, 0.0]))
    settled = ts > 0.1
    # Within two steps of the command, once past the start (the command is rounded to a step,
    # and so is the reported position).
    assert np.max(np.abs(q[settled, 2] - rate * ts[settled])) <= 2 * STEP


def test_partial_command_moves_only_the_named_joints():
    b = bank()
    b.command(np.full(6, 0.1))
    _, q0, _ = run(b, 1.0)
    b.command({'right_eye_tilt': -0.3})
    _, q, _ = run(b, 1.0)
    moved = np.any(np.abs(q - q[0]) > 0, axis=0)
    assert list(np.array(HEAD_JOINTS)[moved]) == ['right_eye_tilt']
    np.testing.assert_allclose(q[:, :5], np.tile(q0[-1, :5], (len(q), 1)))


def test_out_of_range_target_is_clamped_to_the_last_step_inside_and_reported():
    b = bank()
    clamped = b.command({'neck_pan': 1.0, 'left_eye_tilt': -2.0, 'right_eye_pan': 0.2})
    assert sorted(clamped) == ['left_eye_tilt', 'neck_pan']
    _, q, _ = run(b, 3.0)
    # 30 deg is 416.7 steps: the driver stops at step 416, inside the range.
    assert q[-1, 0] == pytest.approx(416 * STEP) and q[-1, 0] <= NECK.upper
    assert q[-1, 3] == pytest.approx(-625 * STEP) and q[-1, 3] >= EYE.lower
    assert np.all(q <= DESC.upper_limits + 1e-12) and np.all(q >= DESC.lower_limits - 1e-12)


def test_reversal_brakes_first():
    b = bank()
    b.command({'left_eye_pan': 0.6})
    _, q, v = run(b, 0.1)
    x_mid, v_mid = q[-1, 2], v[-1, 2]
    assert v_mid == pytest.approx(EYE.max_velocity)
    b.command({'left_eye_pan': -0.2})
    _, q, _ = run(b, 2.0)
    # Still moving forward just after the new command; stops at most v^2 / (2 a) further.
    brake = EYE.max_velocity ** 2 / (2 * EYE.max_acceleration)
    assert q[:, 2].max() == pytest.approx(x_mid + brake, abs=2 * STEP + EYE.max_velocity * DT)
    assert q[-1, 2] == pytest.approx(round(-0.2 / STEP) * STEP)


def test_plan_move_reaches_the_target_at_rest():
    rng = np.random.default_rng(7)
    for _ in range(200):
        x0, target = rng.uniform(-1, 1, 2)
        v0 = rng.uniform(-3.4, 3.4)
        x, v = x0, v0
        for duration, acc in plan_move(x0, v0, target, 3.49, 34.9):
            x += v * duration + 0.5 * acc * duration ** 2
            v += acc * duration
        assert x == pytest.approx(target, abs=1e-9) and v == pytest.approx(0.0, abs=1e-9)


def test_bad_construction_and_commands_raise():
    with pytest.raises(ValueError, match='same length'):
        StepperBank([0], [1, 2], [1], [1], [1])
    with pytest.raises(ValueError, match='positive'):
        StepperBank([-1], [1], [0.0], [1], [1])
    b = bank()
    with pytest.raises(ValueError, match='not finite'):
        b.command({'neck_pan': math.nan})
    with pytest.raises(KeyError):
        b.command({'elbow': 0.1})
    with pytest.raises(ValueError, match='need 6'):
        b.command([0.1, 0.2])
