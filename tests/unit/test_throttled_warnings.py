"""Warnings throttled per kind: a repeated kind is held back, another kind still gets through."""

from head_kinematics.ros_utils import ThrottledWarnings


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
