"""The wheel servo on its own: streamed set-points followed without lag, a stream that stops
held without running on, position targets reached on the servo's profile.

The "wheel" here turns exactly as commanded (an ideal motor), so what is checked is the
servo's law, not the physics.
"""

import math

import numpy as np
import pytest
from sim_bridge.servo import WheelServo

DT = 1.0 / 240.0
V_MAX = 13.3
A_MAX = 50.0
PERIOD = 0.02      # a driver streaming at 50 Hz, one period ahead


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


def run(servo, duration, setpoint=None, periods=(PERIOD,), delay=0.0, position=0.0):
    """Step an ideal wheel under ``servo``; ``setpoint(t)`` -> (p, v) is streamed one period
    ahead, at the given (cycling) intervals, arriving ``delay`` s late. Returns (t, pos, vel)."""
    t, next_send, k = 0.0, 0.0, 0
    log = []
    pending = []
    while t < duration - 1e-12:
        if setpoint is not None and t >= next_send - 1e-12:
            due = next_send + PERIOD
            pending.append((next_send + delay, setpoint(due), due))
            next_send += periods[k % len(periods)]
            k += 1
        while pending and pending[0][0] <= t + 1e-12:
            _, (p, v), due = pending.pop(0)
            servo.set_points([p, p], [v, v], due, now=t)
        vel = servo.command([position, position], t)[0]
        position += vel * DT
        t = round(t + DT, 12)
        log.append((t, position, vel))
    return np.array(log)


def test_a_braking_stream_is_followed_without_lag_and_without_running_past_the_stop():
    # Uneven intervals (a 50 Hz driver on a 120 Hz clock) and a late arrival, as in the suite.
    servo = WheelServo(V_MAX, A_MAX, DT)
    log = run(servo, 1.2, braking_profile, periods=(1 / 60, 1 / 40), delay=0.008)
    truth = np.array([braking_profile(t)[0] for t in log[:, 0]])
    error = log[:, 1] - truth
    # Cruising, the servo is on the stream. That the braking has begun it learns only when the
    # late set-point comes, and it has only the margin between its ramp and the stream's to
    # catch up with: 0.01 rad is 0.75 mm at the rim.
    cruising = (log[:, 0] > 0.4) & (log[:, 0] < 0.5)
    assert np.max(np.abs(error[cruising])) < 1e-4
    assert np.max(np.abs(error[log[:, 0] > 0.05])) < 0.01
    stop = braking_profile(10.0)[0]
    assert log[-1, 1] == pytest.approx(stop, abs=1e-4)
    assert np.max(log[:, 1]) < stop + 2e-3                            # no overrun and back
    rest = braking_profile(0.5)[1] / 45.0 + 0.5
    assert np.all(np.abs(log[log[:, 0] > rest + 0.05, 2]) < 0.02)    # at rest with the stream
    # Never beyond the servo's limits.
    assert np.max(np.abs(np.diff(log[:, 2]))) <= A_MAX * DT * (1 + 1e-9)


def test_without_feed_forward_the_same_positions_trail_the_stream():
    # The same stream as bare positions: the servo chases them, so it trails (this is what the
    # velocities and due times buy).
    servo = WheelServo(V_MAX, A_MAX, DT)
    t, pos, log = 0.0, 0.0, []
    while t < 0.45:
        if round(t / PERIOD, 6).is_integer():
            p = braking_profile(t + PERIOD)[0]
            servo.set_points([p, p], now=t)
        pos += servo.command([pos, pos], t)[0] * DT
        t = round(t + DT, 12)
        log.append(braking_profile(t)[0] - pos)
    assert max(log) > 0.1       # rad behind while cruising at 6.67 rad/s


def test_a_stream_that_stops_while_moving_is_held_close_to_where_it_ended():
    servo = WheelServo(V_MAX, A_MAX, DT, hold_after=0.05)

    def cruise(t):
        return 6.67 * t, 6.67

    log = run(servo, 0.4, cruise)
    last_due = 0.38 + PERIOD       # the last set-point sent (t = 0.38 s) was due then
    servo_pos = log[-1, 1]
    log2 = run(servo, 1.0, position=servo_pos)
    end = log2[-1, 1]
    ref_end = cruise(last_due)[0] + 6.67 * 0.05
    assert abs(log2[-1, 2]) < 1e-3 and end == pytest.approx(ref_end, abs=0.02)
    # It ran on by the hold time plus its braking distance, no more.
    assert end - cruise(last_due)[0] < 6.67 * 0.05 + 6.67 ** 2 / (2 * A_MAX) + 0.02


def test_a_position_target_is_reached_on_the_trapezoid_within_the_limits():
    servo = WheelServo(V_MAX, A_MAX, DT)
    servo.set_points([20.0, -5.0], now=0.0)
    pos = np.zeros(2)
    vels = []
    for k in range(int(4.0 / DT)):
        v = servo.command(pos, k * DT)
        pos = pos + v * DT
        vels.append(v)
    vels = np.array(vels)
    assert pos == pytest.approx([20.0, -5.0], abs=1e-3)
    assert np.max(np.abs(vels)) <= V_MAX + 1e-9
    assert np.max(np.abs(np.diff(vels, axis=0))) <= A_MAX * DT * (1 + 1e-9)
    # The long move cruised at the speed limit.
    assert np.max(vels[:, 0]) == pytest.approx(V_MAX)


def test_a_set_point_due_far_ahead_is_a_position_target_and_masks_keep_the_other_wheel():
    servo = WheelServo(V_MAX, A_MAX, DT, max_lead=0.2)
    servo.set_points([1.0, 2.0], [5.0, 5.0], due=3.0, now=0.0)
    ref, ff = servo.reference(0.1)
    assert ref == pytest.approx([1.0, 2.0]) and ff == pytest.approx([0.0, 0.0])
    servo.set_points([7.0, 9.0], [1.0, 1.0], due=0.12, now=0.1, mask=(False, True))
    assert servo.target == pytest.approx([1.0, 9.0])
    ref, ff = servo.reference(0.12)
    assert ref == pytest.approx([1.0, 9.0]) and ff == pytest.approx([0.0, 1.0])


@pytest.mark.parametrize('bad', [dict(positions=[math.nan, 0.0]),
                                 dict(positions=[0.0, 0.0], velocities=[math.inf, 0.0]),
                                 dict(positions=[0.0])])
def test_bad_set_points_are_refused_and_change_nothing(bad):
    servo = WheelServo(V_MAX, A_MAX, DT)
    servo.set_points([1.0, 1.0], now=0.0)
    with pytest.raises(ValueError):
        servo.set_points(now=0.0, **bad)
    assert servo.target == pytest.approx([1.0, 1.0])


@pytest.mark.parametrize('kwargs', [dict(max_velocity=0.0), dict(max_acceleration=-1.0),
                                    dict(dt=math.nan), dict(gain=300.0)])
def test_bad_servo_parameters_are_refused(kwargs):
    args = dict(max_velocity=V_MAX, max_acceleration=A_MAX, dt=DT)
    args.update(kwargs)
    with pytest.raises(ValueError):
        WheelServo(**args)
