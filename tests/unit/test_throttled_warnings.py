"""Warnings throttled per kind: a repeated kind is held back, another kind still gets through."""

from head_kinematics.ros_utils import ThrottledWarnings, warning_kind


class Logger:
    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(text)


def test_a_repeated_kind_is_held_back_but_another_kind_is_not():
    log = Logger()
    warnings = ThrottledWarnings(log, period=60.0, kind_of=lambda text: text.split(':')[0])
    warnings.warn('goal dropped: NaN yaw')
    warnings.warn('goal dropped: NaN distance')
    warnings.warn('cmd_vel dropped: NaN')
    assert log.lines == ['goal dropped: NaN yaw', 'cmd_vel dropped: NaN']


def test_an_explicit_kind_and_a_zero_period():
    log = Logger()
    warnings = ThrottledWarnings(log, period=60.0)
    warnings.warn('a', kind='same')
    warnings.warn('b', kind='same')
    warnings.warn('c', kind='same', period=0.0)
    assert log.lines == ['a', 'c']


def test_by_default_names_frames_and_values_do_not_make_a_new_kind():
    log = Logger()
    warnings = ThrottledWarnings(log, period=60.0)
    for k in range(100):
        warnings.warn(f"goal dropped: frame_id 'map{k}' is not 'base_link'")
        warnings.warn(f'target/point_{k} dropped: stamp {k}.5 s in the future')
        warnings.warn(f"joint 'j{k}': {k} rad beyond the range")
    assert len(log.lines) == 3, log.lines
    assert warning_kind("joint 'j1': x") == warning_kind("joint 'k2': y") == 'joint #'


def test_a_flood_of_distinct_kinds_shares_one_throttle_past_the_cap():
    log = Logger()
    warnings = ThrottledWarnings(log, period=60.0, max_kinds=10)
    for k in range(1000):
        warnings.warn(f'line {k}', kind=k)
    assert len(log.lines) == 11
