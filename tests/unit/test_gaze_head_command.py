"""The head command's time_from_start: never less than the steppers need, never less than its
floor."""

import math

import numpy as np
import pytest

from gaze_controller.head_command import head_command_time
from head_kinematics.description import HEAD_JOINTS, load_description
from head_kinematics.motion import move_duration

DESC = load_description()
VMAX = np.array([DESC.joint(n).max_velocity for n in HEAD_JOINTS])
AMAX = np.array([DESC.joint(n).max_acceleration for n in HEAD_JOINTS])
LEAD = 0.02   # the floor (head_command_min_time)


def test_a_small_correction_is_due_at_the_floor():
    target = np.radians([0.0, 0.0, 0.05, 0.0, 0.05, 0.0])
    assert head_command_time(np.zeros(6), None, target, VMAX, AMAX, LEAD) == LEAD


def test_a_saccade_gets_the_time_its_slowest_joint_needs():
    target = np.radians([10.0, 0.0, 20.0, 0.0, 20.0, 0.0])
    t = head_command_time(np.zeros(6), None, target, VMAX, AMAX, LEAD)
    neck = move_duration(math.radians(10.0), VMAX[0], AMAX[0])
    assert t == pytest.approx(neck)
    # The interpolated reference never asks a joint for more than its speed.
    assert np.all(np.abs(target) / t <= VMAX)


def test_a_joint_already_moving_toward_its_target_needs_less_time():
    target = np.radians([5.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    at_rest = head_command_time(np.zeros(6), None, target, VMAX, AMAX, LEAD)
    moving = head_command_time(np.zeros(6), [math.radians(30.0), 0, 0, 0, 0, 0], target,
                               VMAX, AMAX, LEAD)
    unknown = head_command_time(np.zeros(6), [math.nan] * 6, target, VMAX, AMAX, LEAD)
    assert LEAD <= moving < at_rest == unknown


@pytest.mark.parametrize('bad', [
    {'measured': [0.0] * 5},
    {'target': [math.nan] + [0.0] * 5},
    {'shortest': -0.1},
])
def test_bad_arguments_are_refused(bad):
    args = {'measured': np.zeros(6), 'velocity': None, 'target': np.zeros(6),
            'max_velocity': VMAX, 'max_acceleration': AMAX, 'shortest': LEAD}
    args.update(bad)
    with pytest.raises(ValueError):
        head_command_time(**args)
