"""The search on the simulated robot: a target put anywhere around it, or above or below its
view, is found and fixated within 15 s of simulated time.

One set of processes (sim_bridge, stereo_perception, base_driver, gaze_controller) serves every
placement: before each, ``sim_bridge/reset`` puts the robot back at the origin with the head
home and the static scenario's target ahead (the gaze controller idles meanwhile), the
controller locks on to that target, and then ``sim/set_target_pose`` moves the target out of
view at once. The controller loses it after ``target_timeout`` and its search escalates (eyes,
head, base turning on the spot) until a camera sees it.

Times count from the instant the target moved (its first ground-truth pose at the new place):
*found* is the first ``gaze/status`` after the search began in which it no longer searches (a
camera saw the target), *fixated* the start of the first 0.3 s over which the ground-truth
errors of the rendered images stay within 2 px (``symmetric`` eye policy: |du_l + du_r| / 2 and
|dv_l + dv_r| / 2) with the target inside both images. The worst case is printed and must stay
within 15 s.
"""

import math

import numpy as np
import pytest
from support.gaze_rig import inside_both, Rig, stamp

pytestmark = pytest.mark.integration

#: s of simulated time from the move to fixation, at most.
LIMIT = 15.0
#: px of both errors, held for FIX_HOLD s (simulated), that count as fixated.
FIX_PX = 2.0
FIX_HOLD = 0.3
#: m from the eye-height point above the robot.
DISTANCE = 1.5
#: (azimuth, elevation) (deg, + left, + up) of every placement: around the robot at eye height,
#: none inside the home view (+-29.7 deg), behind it included, and above and below the view.
PLACEMENTS = [(45, 0), (80, 0), (115, 0), (150, 0), (180, 0), (215, 0), (250, 0), (285, 0),
              (320, 0), (0, 50), (0, -50), (200, 20)]


@pytest.fixture(scope='module')
def rig():
    r = Rig(name='search_probe')
    try:
        yield r
    finally:
        codes = r.close()
    assert codes == [0, 0, 0, 0], f'exit codes {codes}'


def fixated_from(rig, t0, t1):
    """Start (s) of the first FIX_HOLD span after ``t0`` with both ground-truth errors within
    FIX_PX and the target inside both images, up to ``t1``; None if there is none yet."""
    s = rig.samples(t0, t1)
    eu, ev = s.errors('symmetric')
    good = (eu <= FIX_PX) & (ev <= FIX_PX) & inside_both(s)
    start = None
    for t, ok in zip(s.t, good):
        if not ok:
            start = None
        elif start is None:
            start = t
        elif t - start >= FIX_HOLD:
            return start
    return None


def search_outcome(rig, t_move):
    """(found s, the stages the search went through) since ``t_move``; found None while the
    search goes on (or never started)."""
    msgs = [m for m in rig.status.snapshot() if stamp(m) >= t_move]
    values = [{kv.key: kv.value for kv in m.status[0].values} for m in msgs]
    stages, found = [], None
    for m, v in zip(msgs, values):
        stage = v.get('search_stage', 'none')
        if stage != 'none':
            if not stages or stages[-1] != stage:
                stages.append(stage)
        elif stages:
            found = stamp(m) - t_move
            break
    return found, stages


def place_and_find(rig, azimuth, elevation):
    """Move the target there from a tracked start; (found s, stages, fixated s) after the
    move, fixated None when not within LIMIT."""
    t_reset = rig.reset('static')
    # Tracked: the controller knows which side the target was last seen on.
    rig.wait_status(lambda v: any(x['target_lost'] == '0' for x in v), t_reset, 5.0,
                    'the static target tracked after the reset')
    t_move = rig.put_target(math.radians(azimuth), DISTANCE, math.radians(elevation))
    fixated = found = None
    while fixated is None and rig.now() < t_move + LIMIT + FIX_HOLD:
        # Coarse steps while it searches, fine ones once found (each costs simulated time).
        rig.wait_sim(0.3 if found is None else 0.2)
        found, _ = search_outcome(rig, t_move)
        if found is not None or rig.now() > t_move + LIMIT:
            fixated = fixated_from(rig, t_move + (found or 0.0), rig.now())
    found, stages = search_outcome(rig, t_move)
    return found, stages, None if fixated is None else fixated - t_move


def test_a_target_anywhere_around_above_or_below_is_found_and_fixated_within_15_s(rig):
    rows = []
    for azimuth, elevation in PLACEMENTS:
        found, stages, fixated = place_and_find(rig, azimuth, elevation)
        rows.append((azimuth, elevation, found, stages, fixated))
        print(f'  azimuth {azimuth:3d} deg, elevation {elevation:+3d} deg: found '
              f'{"never" if found is None else f"{found:5.2f} s"} '
              f'({" > ".join(stages) or "no search"}), fixated '
              f'{"never" if fixated is None else f"{fixated:5.2f} s"}')
    times = [math.inf if f is None else f for *_, f in rows]
    worst = rows[int(np.argmax(times))]
    print(f'search: worst case azimuth {worst[0]} deg, elevation {worst[1]} deg: fixated '
          f'{max(times):.2f} s after the move (limit {LIMIT:.0f} s); median '
          f'{np.median(times):.2f} s over {len(rows)} placements')
    missed = [(a, e) for a, e, _, _, f in rows if f is None or f > LIMIT]
    assert not missed, f'not fixated within {LIMIT} s: {missed}'
    # Every stage of the hierarchy was needed somewhere, cheapest first.
    used = {stage for *_, stages, _ in rows for stage in stages}
    assert used == {'eyes', 'head', 'base'}, used
    assert all(stages == ['eyes', 'head', 'base'][:len(stages)] for *_, stages, _ in rows)
    rig.assert_alive()
