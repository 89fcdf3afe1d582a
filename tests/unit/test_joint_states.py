"""head_kinematics.joint_states: joint_states as real joint_state_broadcasters publish them
(NaN for missing interfaces, several publishers with subsets, extra joints, the robot's names),
parsed into the suite's joints and tracked per joint."""

import math

import numpy as np
import pytest

from head_kinematics.description import ALL_JOINTS, HEAD_JOINTS, WHEEL_JOINTS
from head_kinematics.joint_states import (check_joint_names, JointNameMap, JointStateReader,
                                          JointTracker, parse_joint_state_fields, UnknownJoints,
                                          VELOCITY_WINDOW)

NAN = math.nan
STEP = 0.0012566370614359172  # rad, one step of the head's steppers
PREFIXED = tuple(f'head_{n}' for n in HEAD_JOINTS) + tuple(f'base_{n}' for n in WHEEL_JOINTS)


# -- parsing -----------------------------------------------------------------------------------

def test_a_broadcaster_message_with_nan_interfaces_and_extra_joints_is_read():
    names = ['caster_wheel', 'neck_pan', 'neck_tilt', 'torso_lift']
    got = parse_joint_state_fields(names, [NAN, 0.1, -0.2, 0.3], [0.5, NAN, NAN, NAN],
                                   [NAN, 1.5, NAN, NAN])
    assert got.names == ('neck_pan', 'neck_tilt')
    assert got.positions == {'neck_pan': 0.1, 'neck_tilt': -0.2}
    assert all(math.isnan(v) for v in got.velocities.values())   # open-loop steppers
    assert got.efforts['neck_pan'] == 1.5 and math.isnan(got.efforts['neck_tilt'])
    assert got.unknown == ('caster_wheel', 'torso_lift')
    assert 'neck_pan' in got and 'left_wheel' not in got and len(got) == 2
    assert got.pairs(['neck_tilt', 'left_wheel'])['neck_tilt'][0] == -0.2


def test_empty_velocity_and_effort_arrays_mean_not_reported():
    got = parse_joint_state_fields(list(WHEEL_JOINTS), [1.0, 2.0])
    assert got.positions == {'left_wheel': 1.0, 'right_wheel': 2.0}
    assert math.isnan(got.velocities['left_wheel']) and math.isnan(got.efforts['right_wheel'])


def test_the_robots_names_map_onto_the_suites_joints():
    name_map = JointNameMap(PREFIXED)
    got = parse_joint_state_fields(['base_right_wheel', 'head_neck_pan', 'neck_pan'],
                                   [1.0, 0.2, 9.0], name_map=name_map)
    # Under a map the canonical spelling is just another joint of the robot: ignored.
    assert got.positions == {'right_wheel': 1.0, 'neck_pan': 0.2}
    assert got.unknown == ('neck_pan',)
    assert name_map.robot('left_eye_tilt') == 'head_left_eye_tilt'
    assert not name_map.is_identity and JointNameMap().is_identity


@pytest.mark.parametrize('names, positions, velocities, efforts, why', [
    ([], [], [], [], 'no joint names'),
    (['neck_pan', 'neck_pan'], [0.0, 0.0], [], [], 'duplicated joint names'),
    (['caster', 'caster', 'neck_pan'], [0.0] * 3, [], [], 'duplicated joint names'),
    (['neck_pan', 'neck_tilt'], [0.0], [], [], '1 positions for 2 names'),
    (['neck_pan', 'neck_tilt'], [0.0, 0.0], [0.0], [], '1 velocities for 2 names'),
    (['neck_pan', 'neck_tilt'], [0.0, 0.0], [], [0.0, 0.0, 0.0], '3 efforts for 2 names'),
    (['neck_pan', 'neck_tilt'], [0.0, NAN], [], [], 'non-finite position of neck_tilt'),
    (['neck_pan'], [math.inf], [], [], 'non-finite position of neck_pan'),
    (['neck_pan'], [0.0], [-math.inf], [], 'infinite velocity of neck_pan'),
    (['left_wheel'], [0.0], [], [math.inf], 'infinite effort of left_wheel'),
])
def test_bad_messages_are_refused_whole_with_the_reason(names, positions, velocities, efforts,
                                                         why):
    with pytest.raises(ValueError, match=why):
        parse_joint_state_fields(names, positions, velocities, efforts)


def test_an_unknown_joints_values_do_not_matter():
    got = parse_joint_state_fields(['gripper', 'neck_pan'], [NAN, 0.0], [math.inf, 0.0])
    assert got.positions == {'neck_pan': 0.0} and got.unknown == ('gripper',)


@pytest.mark.parametrize('names, why', [
    (list(ALL_JOINTS[:7]), '7 names given, expected 8'),
    (list(ALL_JOINTS[:7]) + [''], r'entries \[7\] \(right_wheel\) are empty'),
    (list(ALL_JOINTS[:7]) + ['neck_pan'], "duplicated names \\['neck_pan'\\]"),
])
def test_joint_names_must_be_eight_distinct_non_empty_names(names, why):
    with pytest.raises(ValueError, match=why):
        check_joint_names(names)
    with pytest.raises(ValueError, match=why):
        JointStateReader(names)


def test_the_reader_reports_each_unknown_name_once_and_counts_them():
    logged = []
    reader = JointStateReader(PREFIXED, on_new_unknown=logged.append)
    for _ in range(3):
        got = reader.parse(['caster', 'head_neck_pan', 'torso'], [0.0, 0.1, 0.0])
        assert got.positions == {'neck_pan': 0.1}
    reader.parse(['head_neck_tilt'], [0.0])
    with pytest.raises(ValueError):  # a bad message: dropped whole, its names not recorded
        reader.parse(['tail', 'head_neck_tilt'], [0.0, NAN])
    assert logged == ['caster', 'torso']
    assert reader.unknown.counts == {'caster': 3, 'torso': 3} and reader.unknown.messages == 3
    assert reader.unknown.summary() == 'caster (3), torso (3)'


def test_the_unknown_record_is_bounded():
    record = UnknownJoints(max_names=2)
    assert not record and record.summary() == ''
    assert record.add(['a', 'b', 'c']) == ['a', 'b']
    assert record.add(['c', 'd', 'a']) == []
    assert record.counts == {'a': 2, 'b': 1} and record.other_names == 3
    assert record.summary() == 'a (2), b (1) and 3 occurrences of other names'


def test_parse_message_reads_a_joint_state_like_object():
    class Msg:
        name = ['neck_pan']
        position = [0.25]
        velocity = []
        effort = []
    assert JointStateReader().parse_message(Msg()).positions == {'neck_pan': 0.25}


# -- tracking ----------------------------------------------------------------------------------

def stepper(speed, t, phase=0.3):
    """A stepper's reported position at ``t`` moving at ``speed``: whole steps."""
    return STEP * math.floor(speed * t / STEP + phase)


@pytest.mark.parametrize('rate', [100.0, 120.0])
@pytest.mark.parametrize('speed', [0.0, 0.02, 0.05, 0.3, 0.75, 3.49, -1.2])
def test_velocity_estimated_from_quantised_positions_is_within_a_step_over_the_window(rate,
                                                                                      speed):
    tracker = JointTracker(['neck_pan'])
    worst = 0.0
    for k in range(60):
        t = 5.0 + k / rate
        tracker.update(t, {'neck_pan': (stepper(speed, t), NAN)})
        reading = tracker.reading('neck_pan')
        assert reading.velocity_estimated
        if k >= 10:
            worst = max(worst, abs(reading.velocity - speed))
    # One step over the window's span: 0.025 rad/s (between two readings it would be 0.13).
    assert worst <= STEP / VELOCITY_WINDOW + 1e-9
    if speed == 0.0:
        assert worst == 0.0


def test_a_reported_velocity_is_used_as_it_is():
    tracker = JointTracker(['neck_pan'])
    tracker.update(1.0, {'neck_pan': (0.0, 0.0)})
    tracker.update(1.01, {'neck_pan': (0.01, 0.4)})
    reading = tracker.reading('neck_pan')
    assert reading.velocity == 0.4 and not reading.velocity_estimated
    assert tracker.estimated_velocity('neck_pan') == pytest.approx(1.0)


def test_velocity_of_a_slow_publisher_and_after_silence():
    tracker = JointTracker(['a'])
    tracker.update(1.0, {'a': 0.0})
    assert math.isnan(tracker.velocity('a'))            # one reading: unknown
    tracker.update(1.1, {'a': 0.05})                    # 10 Hz: the previous reading serves
    assert tracker.velocity('a') == pytest.approx(0.5)
    tracker.update(2.0, {'a': 0.05})                    # silent for 0.9 s: unknown again
    assert math.isnan(tracker.velocity('a'))


def test_each_joint_keeps_its_newest_reading_from_whichever_message_carried_it():
    tracker = JointTracker(ALL_JOINTS, timeout=0.1)
    reader = JointStateReader()
    head = reader.parse(list(HEAD_JOINTS) + ['caster'], [0.1] * 6 + [0.0], [NAN] * 7)
    wheels = reader.parse(list(WHEEL_JOINTS), [3.0, 4.0], [1.0, 2.0])
    assert tracker.update(10.00, head) == HEAD_JOINTS
    assert tracker.update(10.02, wheels) == WHEEL_JOINTS
    assert tracker.update(10.01, {'neck_pan': 0.2}) == ('neck_pan',)
    assert tracker.stamp('neck_pan') == 10.01 and tracker.stamp('neck_tilt') == 10.00
    np.testing.assert_array_equal(tracker.positions(), [0.2] + [0.1] * 5 + [3.0, 4.0])
    assert tracker.update(10.005, {'neck_pan': 9.0}) == ()    # older than the newest: ignored
    assert tracker.position('neck_pan') == 0.2
    assert tracker.missing(now=10.05) == {}
    missing = tracker.missing(now=10.105)
    assert list(missing) == list(HEAD_JOINTS[1:]) and missing['neck_tilt'] == \
        'not heard for 0.105 s'
    assert tracker.missing(now=10.105, names=WHEEL_JOINTS) == {}


def test_missing_joints_never_heard():
    tracker = JointTracker(ALL_JOINTS)
    tracker.update(1.0, {'left_wheel': 0.0})
    assert tracker.positions(WHEEL_JOINTS) is None
    assert tracker.missing(names=WHEEL_JOINTS) == {'right_wheel': 'never heard'}
    assert tracker.missing(now=100.0, names=['left_wheel']) == {}  # no timeout given


def test_a_clock_restart_clears_the_joint():
    tracker = JointTracker(['a'])
    tracker.update(100.0, {'a': 1.0})
    tracker.update(100.01, {'a': 1.0})
    assert tracker.update(0.5, {'a': 0.0}) == ('a',)
    assert tracker.stamp('a') == 0.5 and math.isnan(tracker.velocity('a'))


def test_wheels_in_one_message_are_sampled_as_they_are():
    tracker = JointTracker(ALL_JOINTS)
    tracker.update(2.0, {'left_wheel': (1.0, 0.5), 'right_wheel': (2.0, NAN)})
    tracker.update(2.02, {'left_wheel': (1.01, 0.5), 'right_wheel': (2.03, NAN)})
    sample = tracker.sample(WHEEL_JOINTS)
    assert sample.ok and sample.stamp == 2.02
    np.testing.assert_array_equal(sample.positions, [1.01, 2.03])
    np.testing.assert_allclose(sample.velocities, [0.5, 1.5])    # right: estimated


def test_wheels_in_separate_messages_are_paired_at_one_instant():
    # The right wheel's readings lag the left's by 7 ms: the left one is interpolated at each
    # right reading's stamp (the older of the two newest).
    tracker = JointTracker(ALL_JOINTS)
    for k in range(5):
        t = 3.0 + 0.02 * k
        tracker.update(t, {'left_wheel': (2.0 * (t - 3.0), NAN)})
        tracker.update(t + 0.007, {'right_wheel': (-1.0 * (t + 0.007 - 3.0), NAN)})
        tracker.update(t + 0.01, {'neck_pan': 0.0})
    tracker.update(3.1, {'left_wheel': (0.2, NAN)})
    sample = tracker.sample(WHEEL_JOINTS)
    assert sample.ok and sample.stamp == pytest.approx(3.087)
    np.testing.assert_allclose(sample.positions, [2.0 * 0.087, -0.087], atol=1e-12)
    np.testing.assert_allclose(sample.velocities, [2.0, -1.0], atol=1e-9)


def test_wheels_too_far_apart_are_not_paired():
    tracker = JointTracker(ALL_JOINTS)
    tracker.update(1.0, {'left_wheel': 0.0})
    assert tracker.sample(WHEEL_JOINTS).reason == 'right_wheel never heard'
    assert tracker.sample(WHEEL_JOINTS).cause == 'never_heard'
    tracker.update(1.1, {'left_wheel': 0.1})
    tracker.update(1.05, {'right_wheel': 0.0})
    sample = tracker.sample(WHEEL_JOINTS, max_gap=0.05)
    assert not sample.ok and 'left_wheel: readings at 1.000 s and 1.100 s, 0.100 s apart' in \
        sample.reason and sample.cause == 'gap'
    tracker.update(1.2, {'right_wheel': 0.0})
    tracker.clear(['left_wheel'])
    tracker.update(1.3, {'left_wheel': 0.0})
    sample = tracker.sample(WHEEL_JOINTS)
    assert 'left_wheel: no reading kept at or before 1.200 s' in sample.reason
    assert sample.cause == 'not_yet'


def test_bad_readings_are_refused_and_change_nothing():
    tracker = JointTracker(['a', 'b'])
    with pytest.raises(ValueError):
        tracker.update(1.0, {'a': 0.0, 'b': NAN})
    assert tracker.missing() == {'a': 'never heard', 'b': 'never heard'}
    with pytest.raises(ValueError):
        tracker.update(math.inf, {'a': 0.0})
