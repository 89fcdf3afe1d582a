"""The reference scenarios of docs/robot.md as functions of time."""

import math

import numpy as np
import pytest

from sim_bridge.scenarios import EYE_HEIGHT, make_scenario, OrbitScenario, SCENARIOS, StepScenario


def test_static_and_approach_positions():
    np.testing.assert_allclose(make_scenario('static')(0.0), [1.5, 0.2, EYE_HEIGHT])
    np.testing.assert_allclose(make_scenario('static')(100.0), [1.5, 0.2, EYE_HEIGHT])
    p = make_scenario('approach')(7.0)
    assert math.hypot(p[0], p[1]) == pytest.approx(2.2)
    assert math.degrees(math.atan2(p[1], p[0])) == pytest.approx(35.0)
    assert p[2] == pytest.approx(EYE_HEIGHT)


def test_orbit_timing_radius_and_wobble():
    orbit = make_scenario('orbit')
    assert orbit.lead_in == 2.0 and orbit.sweep_time == pytest.approx(20.0)
    assert orbit.duration == pytest.approx(22.0)
    ts = np.linspace(0.0, 30.0, 3001)
    ps = np.array([orbit(t) for t in ts])
    np.testing.assert_allclose(np.hypot(ps[:, 0], ps[:, 1]), 1.2)
    assert np.all(np.abs(ps[:, 2] - EYE_HEIGHT) <= 0.05 + 1e-12)
    assert ps[:, 2].max() - EYE_HEIGHT == pytest.approx(0.05, abs=1e-3)
    az = np.degrees(np.unwrap(np.arctan2(ps[:, 1], ps[:, 0])))
    # Holds straight ahead for the lead-in, sweeps 200 deg left at 10 deg/s, then stays.
    assert np.all(az[ts <= 2.0] == 0.0)
    assert az[np.searchsorted(ts, 12.0)] == pytest.approx(100.0)
    assert az[-1] == pytest.approx(200.0)
    np.testing.assert_allclose(np.diff(az[(ts > 2.0) & (ts < 22.0)]) / 0.01, 10.0, atol=1e-6)
    assert np.all(ps[ts >= 22.0] == ps[-1])


def test_orbit_parameters():
    orbit = OrbitScenario(start_angle=math.radians(-90.0), lead_in=0.0,
                          sweep=math.radians(-90.0))
    np.testing.assert_allclose(orbit(0.0)[:2], [0.0, -1.2], atol=1e-12)
    np.testing.assert_allclose(orbit(9.0)[:2], [-1.2, 0.0], atol=1e-12)


def test_step_jumps_every_period_by_the_allowed_angles():
    step = make_scenario('step')
    centre = np.array([0.0, 0.0, EYE_HEIGHT])
    ts = np.arange(0.0, 300.0, 0.5)
    ps = np.array([step(t) for t in ts])
    change = np.flatnonzero(np.any(np.diff(ps, axis=0) != 0, axis=1)) + 1
    np.testing.assert_allclose(ts[change], np.arange(3.0, 300.0, 3.0))
    np.testing.assert_allclose(ps[0], [1.5, 0.0, EYE_HEIGHT])
    points = np.array([step.point(i) for i in range(100)])
    dirs = (points - centre) / 1.5
    np.testing.assert_allclose(np.linalg.norm(points - centre, axis=1), 1.5)
    jumps = np.degrees(np.arccos(np.clip(np.sum(dirs[1:] * dirs[:-1], axis=1), -1, 1)))
    assert np.all(jumps >= 15.0 - 1e-9) and np.all(jumps <= 40.0 + 1e-9)
    off_axis = np.degrees(np.arccos(dirs[:, 0]))
    assert np.all(off_axis <= 40.0 + 1e-9)
    # It goes somewhere: both sides, up and down.
    assert dirs[:, 1].min() < -0.2 < 0.2 < dirs[:, 1].max()
    assert dirs[:, 2].min() < -0.1 < 0.1 < dirs[:, 2].max()


def test_step_is_deterministic_and_parameterised():
    a, b = StepScenario(seed=3), StepScenario(seed=3)
    np.testing.assert_array_equal([a(t) for t in range(0, 60, 3)],
                                  [b(t) for t in range(0, 60, 3)])
    assert not np.allclose(StepScenario(seed=4).point(1), a.point(1))
    small = StepScenario(jump_min=math.radians(5), jump_max=math.radians(20), period=1.0,
                         max_angle=math.radians(25), seed=1)
    dirs = np.array([small.direction(i) for i in range(60)])
    jumps = np.degrees(np.arccos(np.clip(np.sum(dirs[1:] * dirs[:-1], axis=1), -1, 1)))
    assert np.all((jumps >= 5 - 1e-9) & (jumps <= 20 + 1e-9))
    assert np.any(small(0.99) != small(1.0))


def test_bad_scenarios_raise():
    assert SCENARIOS == ('static', 'orbit', 'approach', 'step')
    with pytest.raises(ValueError, match='unknown scenario'):
        make_scenario('dance')
    with pytest.raises(ValueError, match='jump_max'):
        StepScenario(jump_min=0.5, jump_max=0.3)
    with pytest.raises(ValueError, match='radius'):
        OrbitScenario(radius=-1.0)
    with pytest.raises(ValueError, match='finite'):
        make_scenario('static')(math.nan)
