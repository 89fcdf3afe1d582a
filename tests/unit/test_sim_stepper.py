"""Stepper emulation of the head joints: speed, ramp, whole steps, clamping, partial commands."""

import math

import numpy as np
import pytest

from head_kinematics.description import HEAD_JOINTS, load_description
from sim_bridge.stepper import move_duration, plan_move, StepperBank

DESC = load_description()
EYE = DESC.joint('left_eye_pan')
NECK = DESC.joint('neck_pan')
STEP = EYE.step


def bank():
    return StepperBank.from_description(DESC, HEAD_JOINTS)


def sample(b, t_end, dt=1e-3):
    ts = np.arange(0.0, t_end + dt / 2, dt)
    states = [b.state(t) for t in ts]
    return ts, np.array([s[0] for s in states]), np.array([s[1] for s in states])


def test_ramp_values_are_the_documented_ones():
    assert math.degrees(EYE.max_velocity) == pytest.approx(200.0)
    assert math.degrees(EYE.max_acceleration) == pytest.approx(2000.0)
    assert math.degrees(NECK.max_velocity) == pytest.approx(43.2)
    assert math.degrees(NECK.max_acceleration) == pytest.approx(200.0)
    assert math.degrees(STEP) == pytest.approx(0.072)


def test_20_deg_saccade_takes_the_trapezoid_time_and_ends_on_a_step():
    b = bank()
    b.command({'left_eye_pan': math.radians(20.0)}, 0.0)
    final = b.targets()[2]
    # 20 deg = 277.8 steps: the driver goes to the nearest whole step.
    assert final / STEP == pytest.approx(round(final / STEP), abs=1e-9)
    assert abs(final - math.radians(20.0)) <= STEP / 2
    expected = move_duration(final, EYE.max_velocity, EYE.max_acceleration)
    assert expected == pytest.approx(2.0 * math.sqrt(math.degrees(final) / 2000.0))
    assert b.moving(expected - 1e-3)[2] and not b.moving(expected + 1e-6)[2]
    ts, q, v = sample(b, 0.3)
    # Reported positions are whole steps all the way.
    np.testing.assert_allclose(q / STEP, np.round(q / STEP), atol=1e-9)
    assert q[-1, 2] == pytest.approx(final, abs=1e-12)
    # It reaches the final step no earlier than the time of the last half step of braking.
    t_arrive = ts[np.argmax(np.isclose(q[:, 2], final, atol=1e-12))]
    half_step = math.sqrt(STEP / EYE.max_acceleration)
    assert expected - half_step - 2e-3 <= t_arrive <= expected + 1e-3


def test_speed_and_acceleration_never_exceed_the_limits():
    b = bank()
    targets = np.array([0.5, -0.5, -0.7, 0.6, 0.7, -0.2])
    b.command(targets, 0.0)
    b.command({'left_eye_pan': 0.4, 'neck_tilt': 0.3}, 0.15)  # replan mid-move, reversing
    ts, q, v = sample(b, 3.0, dt=5e-4)
    vmax = np.array([DESC.joint(n).max_velocity for n in HEAD_JOINTS])
    amax = np.array([DESC.joint(n).max_acceleration for n in HEAD_JOINTS])
    assert np.all(np.abs(v) <= vmax + 1e-9)
    acc = np.abs(np.diff(v, axis=0)) / 5e-4
    assert np.all(acc <= amax * (1 + 1e-6))
    # Implied speed between samples: at most the limit plus one step of quantisation.
    for lag in (1, 20, 200):
        dq = np.abs(q[lag:] - q[:-lag])
        assert np.all(dq <= vmax * lag * 5e-4 + STEP + 1e-9)
    np.testing.assert_allclose(q[-1], b.targets(), atol=1e-12)


def test_partial_command_moves_only_the_named_joints():
    b = bank()
    b.command(np.full(6, 0.1), 0.0)
    _, q0, _ = sample(b, 1.0)
    b.command({'right_eye_tilt': -0.3}, 1.0)
    ts = np.linspace(1.0, 2.0, 200)
    q = np.array([b.state(t)[0] for t in ts])
    moved = np.any(np.abs(q - q[0]) > 0, axis=0)
    assert list(np.array(HEAD_JOINTS)[moved]) == ['right_eye_tilt']
    np.testing.assert_allclose(q[:, :5], np.tile(q0[-1, :5], (len(ts), 1)))


def test_out_of_range_target_is_clamped_to_the_last_step_inside_and_reported():
    b = bank()
    clamped = b.command({'neck_pan': 1.0, 'left_eye_tilt': -2.0, 'right_eye_pan': 0.2}, 0.0)
    assert sorted(clamped) == ['left_eye_tilt', 'neck_pan']
    _, q, _ = sample(b, 3.0)
    # 30 deg is 416.7 steps: the driver stops at step 416, inside the range.
    assert q[-1, 0] == pytest.approx(416 * STEP) and q[-1, 0] <= NECK.upper
    assert q[-1, 3] == pytest.approx(-625 * STEP) and q[-1, 3] >= EYE.lower
    assert np.all(q <= DESC.upper_limits + 1e-12) and np.all(q >= DESC.lower_limits - 1e-12)


def test_reversal_brakes_first():
    b = bank()
    b.command({'left_eye_pan': 0.6}, 0.0)
    x_mid, v_mid = b.state(0.1)
    assert v_mid[2] == pytest.approx(EYE.max_velocity)
    b.command({'left_eye_pan': -0.2}, 0.1)
    # Still moving forward just after the new command; stops at most v^2 / (2 a) further.
    x_peak = max(b.state(0.1 + k * 1e-3)[0][2] for k in range(200))
    brake = EYE.max_velocity ** 2 / (2 * EYE.max_acceleration)
    assert x_peak == pytest.approx(x_mid[2] + brake, abs=STEP)
    assert b.state(2.0)[0][2] == pytest.approx(round(-0.2 / STEP) * STEP)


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
        b.command({'neck_pan': math.nan}, 0.0)
    with pytest.raises(KeyError):
        b.command({'elbow': 0.1}, 0.0)
    with pytest.raises(ValueError, match='need 6'):
        b.command([0.1, 0.2], 0.0)
