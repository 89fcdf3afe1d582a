"""The wheel servo on its own: a moving reference followed without lag, a still one reached on
the servo's profile, a held wheel that does not leap when let go.

The "wheel" here turns exactly as commanded (an ideal motor), so what is checked is the
servo's law, not the physics.
"""

import numpy as np
import pytest
from sim_bridge.servo import WheelServo

DT = 1.0 / 240.0
V_MAX = 13.3
A_MAX = 50.0


def braking_profile(t, cruise=6.67, t_brake=0.5, decel=45.0):
    """Position (rad) and rate (rad/s) of a wheel that ramps up at 20 rad/s^2, cruises and
    brakes at ``decel`` from ``t_brake`` to rest."""
    t_up = cruise / 20.0
    if t < t_up:
        return 10.0 * t * t, 20.0 * t
    if t < t_brake:
        return 10.0 * t_up * t_up + cruise * (t - t_up), cruise
    p_brake = 10.0 * t_up * t_up + cruise * (t_brake - t_up)
    tau = min(t - t_brake, cruise / decel)
    return p_brake + cruise * tau - 0.5 * decel * tau * tau, cruise - decel * tau


def run(servo, duration, reference=None, position=0.0):
    """Step an ideal wheel under ``servo``, handing it ``reference(t)`` -> (p, v) at every
    step as the wheel controller does. Returns rows (t, position, velocity)."""
    t, log = 0.0, []
    while t < duration - 1e-12:
        if reference is not None:
            p, v = reference(t)
            servo.set_reference([p, p], [v, v])
        vel = servo.command([position, position])[0]
        position += vel * DT
        t = round(t + DT, 12)
        log.append((t, position, vel))
    return np.array(log)


def test_a_moving_reference_is_followed_without_lag_and_without_running_past_the_stop():
    servo = WheelServo(V_MAX, A_MAX, DT)
    log = run(servo, 1.2, braking_profile)
    truth = np.array([braking_profile(t)[0] for t in log[:, 0]])
    # One step's worth of rate at most (the reference moves on during each step).
    assert np.max(np.abs(log[:, 1] - truth)) < 6.67 * DT
    # It comes to rest where the reference does, past it by at most 0.01 rad (0.75 mm at the
    # rim: the proportional law closing the last step's error).
    stop = braking_profile(2.0)[0]
    assert np.max(log[:, 1]) <= stop + 0.01
    assert log[-1, 1] == pytest.approx(stop, abs=1e-3)
    assert abs(log[-1, 2]) < 1e-6


def test_a_still_reference_is_reached_on_the_trapezoid_within_the_limits():
    servo = WheelServo(V_MAX, A_MAX, DT)
    servo.set_reference([20.0, -5.0])
    wheel = np.zeros(2)
    speeds = []
    for _ in range(int(3.0 / DT)):
        vel = servo.command(wheel)
        speeds.append(vel.copy())
        wheel = wheel + vel * DT
    speeds = np.array(speeds)
    np.testing.assert_allclose(wheel, [20.0, -5.0], atol=1e-3)
    assert np.max(np.abs(speeds)) <= V_MAX + 1e-9
    assert np.max(np.abs(np.diff(speeds, axis=0))) <= A_MAX * DT + 1e-9
    # Time-optimal to within a few steps: 20 rad at 13.3 rad/s and 50 rad/s^2 takes
    # 20 / 13.3 + 13.3 / 50 = 1.77 s.
    reached = np.argmax(np.abs(np.cumsum(speeds[:, 0]) * DT - 20.0) < 0.01) * DT
    assert reached == pytest.approx(20.0 / V_MAX + V_MAX / A_MAX, abs=0.1)


def test_a_held_wheel_restarts_from_its_measured_speed_when_let_go():
    servo = WheelServo(V_MAX, A_MAX, DT)
    servo.set_reference([0.0, 0.0], [10.0, 10.0])
    for _ in range(100):
        servo.command([0.0, 0.0])       # the wheel is blocked: the command winds up
    assert servo.velocity[0] > 10.0
    # Released at rest: the command starts from the measured speed, one ramp step at a time.
    vel = servo.command([0.0, 0.0], velocity=[0.0, 0.0])
    assert np.all(np.abs(vel) <= A_MAX * DT + 1e-9)


@pytest.mark.parametrize('bad', [
    {'positions': [1.0, float('nan')]},
    {'positions': [1.0]},
    {'positions': [1.0, 2.0], 'velocities': [float('inf'), 0.0]},
])
def test_bad_references_are_refused_and_change_nothing(bad):
    servo = WheelServo(V_MAX, A_MAX, DT)
    servo.set_reference([1.0, 1.0])
    with pytest.raises(ValueError, match='finite'):
        servo.set_reference(**bad)
    np.testing.assert_allclose(servo.target, [1.0, 1.0])


@pytest.mark.parametrize('args', [
    {'max_velocity': 0.0, 'max_acceleration': A_MAX, 'dt': DT},
    {'max_velocity': V_MAX, 'max_acceleration': float('nan'), 'dt': DT},
    {'max_velocity': V_MAX, 'max_acceleration': A_MAX, 'dt': DT, 'gain': 1000.0},
])
def test_bad_limits_are_refused(args):
    with pytest.raises(ValueError):
        WheelServo(**args)
