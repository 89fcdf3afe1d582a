"""Plausibility of message stamps (pure: no rclpy), shared by every node's input checks."""

__all__ = ['stamp_problem']


def stamp_problem(stamp_sec, now_sec, max_past, max_future, past_limit=''):
    """Why a stamp (s) is unusable at time ``now_sec`` (s), or ``None``.

    A zero (or negative) stamp is always a problem; so is one more than ``max_future`` s after
    ``now_sec`` or more than ``max_past`` s before it. ``past_limit`` names the age limit in the
    reason (e.g. the parameter that sets it).
    """
    if stamp_sec <= 0.0:
        return 'zero stamp'
    if stamp_sec > now_sec + max_future:
        return f'stamp {stamp_sec - now_sec:.3f} s in the future'
    if stamp_sec < now_sec - max_past:
        age = f'stamp {now_sec - stamp_sec:.3f} s old'
        return f'{age} ({past_limit} {max_past} s)' if past_limit else age
    return None
