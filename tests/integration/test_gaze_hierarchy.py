"""gaze_controller with the hierarchy strategy on the simulated robot: what the cameras see.

The real sim_bridge, stereo_perception, base_driver and gaze_controller processes run once for
the module; the cases run in file order and switch scenarios through the sim_bridge
``scenario`` parameter, ``sim_bridge/reset`` and ``sim/set_target_pose``. Every pixel error is
measured on the ground truth of the rendered images (``support.groundtruth``: sim/target_pose,
sim/robot_pose and joint_states), never on the controller's own estimate. Waits are in
simulated time.

A target outside both images is found by the controller's search (the eyes sweep while the
neck and the base hold): the approach starts from the home pose with the target 35 deg to the
left, outside both views (+-29.7 deg), and the step scenario's jumps may leave the view.

Errors follow the issue's definitions: for the ``symmetric`` eye policy |du_l + du_r| / 2 and
|dv_l + dv_r| / 2 (px), for ``verge`` |du| and |dv| in both images. Tolerances come from the
robot's resolution: a stepper step (0.072 deg) moves the image by 0.44 px.

Set ``GAZE_TEST_PLOTS=<folder>`` to write a PNG of u / v and the joints for each scenario.
"""

import math
import time

import numpy as np
import pytest
from std_srvs.srv import Trigger
from support.gaze_rig import (assert_still, DESC, EYE_PANS, GAZE, HEIGHT, inside_both, is_zero,
                              NECK, Rig, settle_time, stamp, WIDTH)

pytestmark = pytest.mark.integration

HIER = GAZE['hierarchy']
EYE_PAN_LIMIT = HIER['eye_pan_working_limit']
HEAD_PAN_MAX = HIER['head_pan_max']


@pytest.fixture(scope='module')
def rig():
    r = Rig(name='gaze_hierarchy_probe')
    try:
        yield r
    finally:
        codes = r.close()
    assert codes == [0, 0, 0, 0], f'exit codes {codes}'


# -- scenarios ---------------------------------------------------------------------------------

def test_static_eyes_only_within_a_step(rig):
    t0 = rig.reset('static')
    t1 = rig.wait_sim(3.0)
    s = rig.samples(t0, t1)
    rig.plot('static', s)
    assert_still(s, 'static')
    assert np.ptp(s.q[:, EYE_PANS], axis=0).max() > math.radians(3.0), 'the eyes never moved'
    eu, ev = s.window(t1 - 1.0).errors('symmetric')
    # One step moves the image by ~0.44 px: settled means within about two steps.
    assert eu.max() <= 1.0 and ev.max() <= 1.0, (eu.max(), ev.max())
    status = rig.status_values(t1 - 1.0)
    assert status and all(v['mode'] == 'track' and v['level'] == 'eyes' for v in status)
    rig.assert_no_rejections()


def test_verge_policy_centres_both_images(rig):
    assert rig.set_param('gaze_controller', 'eye_policy', 'verge').successful
    try:
        t1 = rig.wait_sim(2.0)
        s = rig.samples(t1 - 0.7, t1)
        eu, ev = s.errors('verge')
        assert eu.max() <= 1.0 and ev.max() <= 1.0, (eu.max(), ev.max())
    finally:
        assert rig.set_param('gaze_controller', 'eye_policy', 'symmetric').successful
    rig.wait_sim(1.0)


def test_steps_inside_the_eye_range_settle_fast_with_the_eyes_only(rig):
    t_start = rig.now()
    rig.put_target(math.radians(10.0))
    rig.wait_sim(1.5)
    jumps = []
    for azimuth, elevation in ((-10.0, 0.0), (0.0, 8.0), (12.0, -4.0)):
        jumps.append(rig.put_target(math.radians(azimuth), elevation=math.radians(elevation)))
        rig.wait_sim(1.5)
    s = rig.samples(t_start, rig.now())
    rig.plot('steps', s)
    assert_still(s, 'steps')
    for i, t_jump in enumerate(jumps):
        end = jumps[i + 1] - 1e-3 if i + 1 < len(jumps) else s.t[-1]
        w = s.window(t_jump, end)
        assert settle_time(w, t_jump, 2.0) <= 0.4, f'jump {i}: settles in ' \
            f'{settle_time(w, t_jump, 2.0):.3f} s'


def test_jump_beyond_the_eye_range_turns_the_head(rig):
    t_jump = rig.put_target(math.radians(40.0))
    t1 = rig.wait_sim(3.0)
    s = rig.samples(t_jump - 0.2, t1)
    rig.plot('beyond', s)
    neck_pan = s.q[:, NECK[0]]
    assert neck_pan[-1] - neck_pan[0] > math.radians(5.0), 'the head did not turn left'
    end = s.window(t1 - 0.5)
    assert np.abs(end.q[:, EYE_PANS]).max() <= EYE_PAN_LIMIT + math.radians(0.1)
    eu, ev = end.errors('symmetric')
    assert eu.max() <= 2.0 and ev.max() <= 2.0, (eu.max(), ev.max())
    assert np.ptp(s.yaw) < math.radians(0.05), 'the base turned though the head sufficed'


def test_target_loss_holds_head_and_base_the_eyes_search_and_tracking_resumes(rig):
    rig.put_target(math.radians(10.0))
    rig.wait_sim(1.0)
    t_gone = rig.put_target(math.pi, distance=3.0)  # behind the robot: neither camera sees it
    timeout = GAZE['target_timeout']
    t_lost = rig.wait_sim(timeout + 0.5)
    hold = rig.samples(t_lost - 0.3, rig.wait_sim(1.0))
    # The neck holds and the base stays (no runaway); the eyes alone sweep, conjugately.
    assert np.ptp(hold.q[:, NECK], axis=0).max() == 0.0, 'the neck moved while lost'
    assert_still(hold, 'lost')
    pans = hold.q[:, EYE_PANS]
    assert np.ptp(pans[:, 0]) > math.radians(10.0), 'the eyes did not search'
    step = DESC.joints['left_eye_pan'].step
    assert np.abs(pans[:, 0] - pans[:, 1]).max() <= 2.0 * step + 1e-9, 'eyes not conjugate'
    # No goal asks the base to move after the target went (one zero goal at most).
    after = [g for g in rig.goals.snapshot() if stamp(g) >= t_gone]
    assert all(is_zero(g) for g in after) and len(after) <= 1, len(after)
    status = rig.status_values(t_lost)
    assert status and status[-1]['target_lost'] == '1' and status[-1]['searching'] == '1'
    t_back = rig.put_target(math.radians(-5.0))
    t_found = rig.wait_status(lambda v: any(x['target_lost'] == '0' for x in v), t_back, 10.0,
                              'the target seen again')
    print(f'loss: target found again {t_found - t_back:.2f} s after it reappeared')
    t1 = rig.wait_sim(1.5)
    eu, ev = rig.samples(t1 - 0.3, t1).errors('symmetric')
    assert eu.max() <= 2.0 and ev.max() <= 2.0, (eu.max(), ev.max())


@pytest.mark.slow
def test_orbit(rig):
    t0 = rig.reset('orbit')
    # Lead-in (2 s) plus the 200 deg sweep at 10 deg/s, and time to come to rest.
    t1 = rig.wait_sim(23.0)
    s = rig.samples(t0 + 0.2, t1)
    rig.plot('orbit', s)
    for uv in (s.uv_left, s.uv_right):
        assert np.all((uv[:, 0] >= 0) & (uv[:, 0] <= WIDTH - 1)), 'target left an image (u)'
        assert np.all((uv[:, 1] >= 0) & (uv[:, 1] <= HEIGHT - 1)), 'target left an image (v)'
    eu, ev = s.errors('symmetric')
    print(f'orbit: p95 error u {np.percentile(eu, 95):.2f} px, v {np.percentile(ev, 95):.2f} px')
    assert np.percentile(eu, 95) <= 3.0, np.percentile(eu, 95)
    assert np.percentile(ev, 95) <= 2.0, np.percentile(ev, 95)
    rig.assert_no_rejections()
    # The base turns only while the head sits at its pan limit (+-1 deg).
    dt = np.gradient(s.t)
    rate = np.gradient(s.yaw) / dt
    turning = np.abs(rate) > math.radians(1.0)
    at_limit = np.abs(np.abs(s.q[:, NECK[0]]) - HEAD_PAN_MAX) <= math.radians(1.0)
    assert np.all(at_limit[turning]), 'the base turned while the head was not at its limit'
    turn = s.yaw[-1] - s.yaw[0]
    assert math.radians(125.0) <= turn <= math.radians(170.0), math.degrees(turn)
    drawdown = np.maximum.accumulate(s.yaw) - s.yaw
    assert drawdown.max() <= math.radians(5.0), math.degrees(drawdown.max())


def test_step_scenario_reacquires_the_target_after_every_jump(rig):
    """Default jumps of 15-40 deg every 3 s: some leave both images; the search finds them."""
    t0 = rig.reset('step')
    t1 = rig.wait_sim(12.5)
    s = rig.samples(t0 + 0.2, t1)
    rig.plot('step', s)
    jumps = s.t[1:][np.linalg.norm(np.diff(s.target, axis=0), axis=1) > 0.05]
    assert len(jumps) >= 3, jumps
    inside = inside_both(s)
    print(f'step: target inside both images in {inside.mean():.1%} of {len(s)} samples')
    ends = list(jumps[1:]) + [s.t[-1]]
    for t_jump, t_next in zip(jumps, ends):
        w = (s.t >= t_jump) & (s.t < t_next)
        out = np.nonzero(w & ~inside)[0]
        back = 0.0 if len(out) == 0 else s.t[out[-1]] - t_jump
        print(f'  jump at {t_jump - t0:5.2f} s: inside {inside[w].mean():.0%}, '
              f'in both for good after {back:.2f} s')
        # Re-acquired: in both images, and held there, well before the next jump.
        tail = w & (s.t >= t_next - 0.3)
        assert inside[tail].all(), f'jump at {t_jump - t0:.2f} s not re-acquired'
        status = [v for m, v in zip(rig.status.snapshot(), rig.status_values(0.0))
                  if t_next - 0.3 <= stamp(m) < t_next]
        assert status and all(v['target_lost'] == '0' for v in status)


def test_approach_from_the_home_pose(rig):
    # 35 deg to the left lies outside both fields of view from the home pose: the search finds
    # it (the neck and the base hold meanwhile), then the robot tracks it and approaches.
    t0 = rig.reset('approach')
    start_xy = np.zeros(2)
    t_found = rig.found_after_search(rig.now(), 15.0)  # statuses after the reset only
    print(f'approach: target found {t_found - t0:.2f} s after the reset')
    search = rig.samples(t0 + 0.2, t_found)
    assert np.ptp(search.yaw) < math.radians(0.05) and np.ptp(search.xy, axis=0).max() < 1e-3
    rig.wait_sim(2.0)
    t_cmd = rig.now()
    response = rig.probe.call(rig.approach_client, Trigger.Request())
    assert response.success, response.message

    deadline = time.monotonic() + 60.0
    while True:
        t_end = rig.wait_sim(0.5)
        recent = rig.samples(t_end - 1.0, t_end)
        moved = np.linalg.norm(recent.xy[-1] - start_xy) > 0.5
        if moved and np.ptp(recent.xy, axis=0).max() < 2e-3 and np.ptp(recent.yaw) < 1e-3:
            break
        assert time.monotonic() < deadline, 'the robot did not arrive and stop'
    s = rig.samples(t_cmd, t_end)
    rig.plot('approach', rig.samples(t0 + 0.2, t_end))
    dist = np.linalg.norm(s.xy - s.xy[0], axis=1)
    i_drive = int(np.argmax(dist > 0.01))
    bearing = math.atan2(s.target[i_drive, 1], s.target[i_drive, 0])
    assert abs(bearing) <= math.radians(2.0), f'drove off at {math.degrees(bearing):.2f} deg'
    speed = np.linalg.norm(np.gradient(s.xy, s.t, axis=0), axis=1)
    assert speed.max() <= 1.0 * 1.02, speed.max()
    assert abs(s.target[-1, 0] - 0.60) <= 0.03, s.target[-1, 0]
    driving = speed > 0.05
    eu, ev = s.errors('symmetric')
    print(f'approach: drove off at {math.degrees(bearing):.2f} deg, peak {speed.max():.3f} m/s, '
          f'stopped {s.target[-1, 0]:.3f} m short, while driving error u '
          f'{eu[driving].max():.1f} px, v {ev[driving].max():.1f} px')
    assert eu[driving].max() <= 25.0 and ev[driving].max() <= 10.0, (eu[driving].max(),
                                                                     ev[driving].max())
    assert rig.status_values(t_cmd)[-1]['mode'] == 'approach'
    rig.assert_no_rejections()
    assert rig.probe.call(rig.stop_client, Trigger.Request()).success
    time.sleep(0.2)
