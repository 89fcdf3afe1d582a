"""Plausibility of message stamps (pure: no rclpy), shared by every node's input checks."""

__all__ = ['NO_CLOCK', 'clock_problem', 'stamp_problem']

#: Why a node cannot judge stamps before its clock has started.
NO_CLOCK = 'no /clock yet (use_sim_time is true and no simulated time has arrived)'


def clock_problem(now_sec):
    """:data:`NO_CLOCK` when the node's time ``now_sec`` (s) is zero (or negative), else None.

    A node on simulated time reads zero until its first ``/clock`` message: it has no time to
    hold a stamp against, so it cannot tell a fresh input from a stale or a future one, and
    whatever it took in would be judged against a clock that may start anywhere. Inputs are
    dropped (with this reason) until the clock runs.
    """
    return NO_CLOCK if now_sec <= 0.0 else None


def stamp_problem(stamp_sec, now_sec, max_past, max_future, past_limit=''):
    """Why a stamp (s) is unusable at time ``now_sec`` (s), or ``None``.

    A zero (or negative) stamp is always a problem; so is one more than ``max_future`` s after
    ``now_sec`` or more than ``max_past`` s before it. ``past_limit`` names the age limit in the
    reason (e.g. the parameter that sets it). A caller whose clock may not have started yet
    asks :func:`clock_problem` first.
    """
    if stamp_sec <= 0.0:
        return 'zero stamp'
    if stamp_sec > now_sec + max_future:
        return f'stamp {stamp_sec - now_sec:.3f} s in the future'
    if stamp_sec < now_sec - max_past:
        age = f'stamp {now_sec - stamp_sec:.3f} s old'
        return f'{age} ({past_limit} {max_past} s)' if past_limit else age
    return None
