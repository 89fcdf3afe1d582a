"""JointBuffer: joint angles at a stamp, interpolated, with explicit too-old / too-new reasons."""

import math

import numpy as np
import pytest

from head_kinematics.description import HEAD_JOINTS
from head_kinematics.joint_buffer import EMPTY, GAP, JointBuffer, TOO_NEW, TOO_OLD

NAMES = ('a', 'b')


def test_interpolates_a_constant_velocity_sweep_exactly_between_samples():
    # Eyes sweeping at 150 deg/s sampled at 100 Hz: any instant in between is a linear blend.
    rate = np.radians(150.0)
    buf = JointBuffer(NAMES, duration=1.0)
    for k in range(50):
        t = 10.0 + 0.01 * k
        buf.add(t, [rate * (t - 10.0), -0.3])
    for t in np.linspace(10.0, 10.49, 37):
        got = buf.lookup(t)
        assert got.ok and got.reason is None
        np.testing.assert_allclose(got.positions, [rate * (t - 10.0), -0.3], atol=1e-12)
    mid = buf.lookup(10.105)
    assert mid.gap == pytest.approx(0.01)


def test_exact_stamp_returns_the_sample():
    buf = JointBuffer(NAMES)
    buf.add(1.0, [0.1, 0.2])
    buf.add(2.0, [0.3, 0.4])
    np.testing.assert_array_equal(buf.lookup(2.0).positions, [0.3, 0.4])
    np.testing.assert_array_equal(buf.lookup(1.0).positions, [0.1, 0.2])


def test_reasons_empty_too_old_too_new_name_the_numbers():
    buf = JointBuffer(NAMES, max_extrapolation=0.02)
    assert buf.lookup(1.0).reason == EMPTY
    buf.add(5.0, [0.0, 0.0])
    buf.add(5.1, [0.1, 0.0])
    old = buf.lookup(4.5)
    assert not old.ok and old.reason == TOO_OLD
    assert '0.500 s older' in old.message
    new = buf.lookup(5.2)
    assert not new.ok and new.reason == TOO_NEW
    assert '0.100 s newer' in new.message and '0.020 s allowed' in new.message


def test_interpolation_across_lost_samples_is_refused_beyond_max_gap():
    buf = JointBuffer(NAMES, max_gap=0.05)
    buf.add(1.00, [0.0, 0.0])
    buf.add(1.04, [0.4, 0.0])
    buf.add(1.50, [5.0, 0.0])
    np.testing.assert_allclose(buf.lookup(1.02).positions, [0.2, 0.0])
    got = buf.lookup(1.2)
    assert not got.ok and got.reason == GAP and got.gap == pytest.approx(0.46)
    assert 'gap 0.460 s' in got.message
    np.testing.assert_array_equal(buf.lookup(1.5).positions, [5.0, 0.0])  # a sample itself


def test_short_extrapolation_uses_the_newest_velocity_or_holds():
    buf = JointBuffer(NAMES, max_extrapolation=0.05)
    buf.add(1.0, {'a': (0.5, 2.0), 'b': (0.1, float('nan'))})
    got = buf.lookup(1.03)
    np.testing.assert_allclose(got.positions, [0.5 + 2.0 * 0.03, 0.1])
    assert buf.lookup(1.06).reason == TOO_NEW


def test_no_extrapolation_when_disabled():
    buf = JointBuffer(NAMES, max_extrapolation=0.0)
    buf.add(1.0, [0.0, 0.0])
    assert buf.lookup(1.0 + 1e-6).reason == TOO_NEW


def test_out_of_order_samples_are_sorted_and_duplicates_replaced():
    buf = JointBuffer(NAMES)
    buf.add(1.2, [1.2, 0.0])
    buf.add(1.0, [1.0, 0.0])
    buf.add(1.1, [9.0, 0.0])
    buf.add(1.1, [1.1, 0.0])
    assert len(buf) == 3
    np.testing.assert_allclose(buf.lookup(1.05).positions, [1.05, 0.0])
    np.testing.assert_allclose(buf.lookup(1.15).positions, [1.15, 0.0])


def test_history_is_trimmed_to_duration_but_still_brackets_its_start():
    buf = JointBuffer(NAMES, duration=0.5)
    for k in range(200):
        buf.add(0.01 * k, [0.01 * k, 0.0])
    newest = buf.newest
    assert buf.oldest <= newest - 0.5 < buf.oldest + 0.01 + 1e-9
    np.testing.assert_allclose(buf.lookup(newest - 0.5).positions[0], newest - 0.5)
    assert buf.lookup(newest - 0.52).reason == TOO_OLD


def test_sample_cap_bounds_memory():
    buf = JointBuffer(NAMES, duration=100.0, max_samples=10)
    for k in range(100):
        buf.add(float(k), [0.0, 0.0])
    assert len(buf) == 10 and buf.oldest == 90.0


def test_time_jumping_back_clears_the_history():
    # A simulator reset restarts the clock: the old future must not answer new lookups.
    buf = JointBuffer(NAMES, duration=1.0)
    buf.add(100.0, [1.0, 1.0])
    buf.add(100.5, [1.0, 1.0])
    buf.add(0.5, [0.0, 0.0])
    assert len(buf) == 1 and buf.newest == 0.5
    np.testing.assert_array_equal(buf.lookup(0.5).positions, [0.0, 0.0])


def test_mapping_input_picks_the_buffer_joints_in_order():
    buf = JointBuffer(HEAD_JOINTS)
    state = {name: (0.1 * i, 0.0) for i, name in enumerate(HEAD_JOINTS)}
    state['left_wheel'] = (5.0, 1.0)
    buf.add(1.0, state)
    np.testing.assert_allclose(buf.lookup(1.0).positions, 0.1 * np.arange(6))
    assert buf.latest()[0] == 1.0


@pytest.mark.parametrize('positions, match', [
    ({'c': 0.0}, 'none of the joints'),
    ([0.0], 'expected 2 positions'),
    ([0.0, float('nan')], 'non-finite position'),
])
def test_bad_samples_are_refused_and_leave_the_buffer_unchanged(positions, match):
    buf = JointBuffer(NAMES)
    buf.add(1.0, [0.0, 0.0])
    with pytest.raises(ValueError, match=match):
        buf.add(2.0, positions)
    assert len(buf) == 1
    with pytest.raises(ValueError, match='stamp must be finite'):
        buf.add(float('inf'), [0.0, 0.0])


@pytest.mark.parametrize('kwargs, match', [
    ({'names': ()}, 'names must not be empty'),
    ({'names': ('a', 'a')}, 'duplicated'),
    ({'names': NAMES, 'duration': 0.0}, 'duration'),
    ({'names': NAMES, 'max_extrapolation': -1.0}, 'max_extrapolation'),
    ({'names': NAMES, 'max_samples': 1}, 'max_samples'),
    ({'names': NAMES, 'max_gap': 0.0}, 'max_gap'),
])
def test_bad_construction_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        JointBuffer(**kwargs)


# -- samples carrying a subset of the joints (several joint_state_broadcasters) ----------------


def test_joints_from_separate_broadcasters_are_each_interpolated_at_their_own_stamps():
    # The neck at 100 Hz on the hundredths, the eyes at 120 Hz from 10.004 s: a sweep of each
    # is recovered exactly at any stamp both cover, though no sample holds both.
    rate_neck, rate_eyes = 0.5, 2.0
    buf = JointBuffer(HEAD_JOINTS, duration=1.0)
    for k in range(30):
        t = 10.0 + 0.01 * k
        buf.add(t, {'neck_pan': rate_neck * (t - 10.0), 'neck_tilt': -0.1})
    for k in range(36):
        t = 10.004 + k / 120.0
        buf.add(t, {n: (rate_eyes * (t - 10.0), math.nan) for n in HEAD_JOINTS[2:]})
    assert buf.newest == pytest.approx(10.29)         # the neck's newest: the eyes go further
    assert buf.oldest == pytest.approx(10.004)        # the eyes' oldest: the neck starts earlier
    for t in np.linspace(10.004, 10.29, 23):
        got = buf.lookup(t)
        assert got.ok, got.message
        np.testing.assert_allclose(got.positions, [rate_neck * (t - 10.0), -0.1] +
                                   [rate_eyes * (t - 10.0)] * 4, atol=1e-12)
        assert got.gap <= 0.01 + 1e-12


def test_lookups_fail_with_the_reason_of_the_joints_that_fail_and_name_them():
    buf = JointBuffer(HEAD_JOINTS, max_extrapolation=0.0, max_gap=0.15)
    assert buf.lookup(1.0).reason == EMPTY
    buf.add(1.0, {n: 0.0 for n in HEAD_JOINTS[2:]})  # eyes only: the neck never heard
    got = buf.lookup(1.0)
    assert got.reason == EMPTY and 'neck_pan, neck_tilt' in got.message
    assert buf.newest is None and buf.latest() is None
    buf.add(1.0, {'neck_pan': 0.1, 'neck_tilt': 0.2})
    buf.add(1.1, {n: 0.0 for n in HEAD_JOINTS[2:]})
    buf.add(1.2, {n: 0.0 for n in HEAD_JOINTS[2:]})
    buf.add(1.2, {'neck_pan': 0.1, 'neck_tilt': 0.2})  # the neck's samples 0.2 s apart
    gap = buf.lookup(1.05)
    assert gap.reason == GAP and 'of neck_pan, neck_tilt between 1.000 s and 1.200 s' in \
        gap.message and gap.gap == pytest.approx(0.2)
    buf.add(1.3, {n: 0.0 for n in HEAD_JOINTS[2:]})   # the eyes go on, the neck stops
    new = buf.lookup(1.25)
    assert new.reason == TOO_NEW and '0.050 s newer' in new.message
    assert new.message.endswith('of neck_pan, neck_tilt')
    stamp, q = buf.latest()
    assert stamp == 1.2 and list(q) == [0.1, 0.2, 0.0, 0.0, 0.0, 0.0]
    old = buf.lookup(0.9)
    assert old.reason == TOO_OLD and 'of every joint' in old.message


def test_a_joint_not_sampled_for_long_keeps_its_last_sample_as_the_others_move_on():
    buf = JointBuffer(('a', 'b'), duration=0.5, max_extrapolation=0.0)
    buf.add(1.0, {'a': 1.0, 'b': 2.0})
    for k in range(1, 200):
        buf.add(1.0 + 0.01 * k, {'a': 1.0})
    assert buf.newest_of('b') == 1.0 and buf.newest_of('a') == pytest.approx(2.99)
    got = buf.lookup(2.5)
    assert got.reason == TOO_NEW and got.message.endswith('of b')
    assert buf.lookup(1.0).reason == TOO_OLD  # a's history is trimmed, b's last one kept
    assert list(buf.latest()[1]) == [1.0, 2.0]
