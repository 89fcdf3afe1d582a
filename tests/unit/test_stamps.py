"""The shared stamp check: zero, future and old stamps are named; a fresh one passes."""

from head_kinematics.stamps import stamp_problem


def test_each_kind_of_implausible_stamp_is_named():
    assert stamp_problem(0.0, 10.0, 1.0, 0.1) == 'zero stamp'
    assert stamp_problem(10.5, 10.0, 1.0, 0.1) == 'stamp 0.500 s in the future'
    assert stamp_problem(8.0, 10.0, 1.0, 0.1) == 'stamp 2.000 s old'
    assert stamp_problem(8.0, 10.0, 1.0, 0.1, 'goal_max_age') == (
        'stamp 2.000 s old (goal_max_age 1.0 s)')


def test_a_stamp_inside_the_window_passes():
    assert stamp_problem(9.5, 10.0, 1.0, 0.1) is None
    assert stamp_problem(10.05, 10.0, 1.0, 0.1) is None


def test_a_clock_that_has_not_started_judges_nothing():
    from head_kinematics.stamps import clock_problem, NO_CLOCK
    assert clock_problem(0.0) == NO_CLOCK and 'no /clock yet' in NO_CLOCK
    assert clock_problem(-1.0) == NO_CLOCK
    assert clock_problem(1e-9) is None and clock_problem(1.7e9) is None
