"""Minimum-lap-time OCP: solver success, bounds, periodicity and physical consistency."""

import math

import numpy as np
import pandas as pd
import pytest

from racepaper.dynamics import VehicleModel
from racepaper.ocp import OCPParams, OCPResult, lap_time_limits, min_lap_time, space_grid
from racepaper.params import Limits
from racepaper.results import SolveResult
from racepaper.track import Track

COLUMNS = ["s", "t", "vx", "vy", "wz", "epsi", "ey", "a", "delta"]
FAST = OCPParams(ds=0.1)
TOL = 1e-6


@pytest.fixture(scope="module")
def solutions(tracks):
    """ds = 0.1 solutions of the two test tracks, solved once (about 0.5 s each)."""
    return {name: min_lap_time(tracks[name], FAST) for name in ("ellipse", "l_shape")}


def _time_domain_lap(track, res, model, h=1e-3):
    """Drive the OCP's inputs (looked up by s) open loop in time with 1 ms Euler steps.

    Starts from the OCP state at s = 0; the curvature is evaluated at the current s each step.
    Returns (lap time, state at s = L, largest |ey| on the way).
    """
    tj = res.trajectory
    s_grid = tj["s"].to_numpy()
    U = tj[["a", "delta"]].to_numpy()[:-1]
    L = track.lap_length
    x = np.array([tj.vx[0], tj.vy[0], tj.wz[0], tj.epsi[0], 0.0, tj.ey[0]])
    t = 0.0
    ey_max = abs(x[5])
    for _ in range(int(100 * res.lap_time / h)):
        k = min(int(np.searchsorted(s_grid, x[4], side="right")) - 1, len(U) - 1)
        x_new = x + h * np.asarray(model.f(x, U[k], track.curvature(x[4]))).ravel()
        if x_new[4] >= L:
            frac = (L - x[4]) / (x_new[4] - x[4])
            return t + frac * h, x + frac * (x_new - x), ey_max
        x, t = x_new, t + h
        ey_max = max(ey_max, abs(x[5]))
    raise AssertionError("the re-integrated car did not finish the lap")


@pytest.mark.parametrize("name", ["ellipse", "l_shape"])
def test_success_bounds_periodicity(solutions, tracks, name):
    res = solutions[name]
    track = tracks[name]
    assert isinstance(res, OCPResult) and isinstance(res, SolveResult)
    assert res.success, res.status
    assert res.status == "Solve_Succeeded"
    assert res.nit > 0 and res.solve_time > 0.0
    assert math.isfinite(res.lap_time) and res.lap_time > 0.0

    tj = res.trajectory
    assert isinstance(tj, pd.DataFrame) and list(tj.columns) == COLUMNS
    s_grid, _ = space_grid(track, FAST.ds)
    assert len(tj) == len(s_grid) == res.x.shape[0] == res.u.shape[0] + 1
    assert tj.s.iloc[0] == 0.0 and tj.s.iloc[-1] == pytest.approx(track.lap_length)
    assert np.all(np.diff(tj.t) > 0.0) and tj.t.iloc[0] == 0.0
    assert tj.t.iloc[-1] == pytest.approx(res.lap_time, rel=1e-12)

    lim = Limits()
    assert np.all(np.abs(tj.a) <= lim.a_max + TOL)
    assert np.all(np.abs(tj.delta) <= lim.delta_max + TOL)
    assert np.all(np.abs(tj.ey) <= track.half_width - FAST.ey_margin + TOL)
    assert np.all(np.abs(tj.epsi) <= FAST.epsi_max + TOL)
    assert np.all((tj.vx >= 0.05 - TOL) & (tj.vx <= lim.vx_max + TOL))

    states = ["vx", "vy", "wz", "epsi", "ey"]
    np.testing.assert_allclose(tj[states].iloc[-1], tj[states].iloc[0], atol=TOL)
    # The regularisation is small: the objective is the lap time to within 0.1 %.
    assert res.cost == pytest.approx(res.lap_time, rel=1e-3)


@pytest.mark.parametrize("name", ["ellipse", "l_shape"])
def test_lap_time_bounds(solutions, tracks, name):
    L = tracks[name].lap_length
    T = solutions[name].lap_time
    assert L / Limits().vx_max < T < L / 1.0  # faster than the 0.8 m/s tracking laps
    if name == "l_shape":
        assert T < 6.9  # the authors' LMPC after 5 laps; the optimum must be at least as fast


@pytest.mark.parametrize("name", ["ellipse", "l_shape"])
def test_time_domain_reintegration(solutions, tracks, model, name):
    """The OCP's inputs driven in time by the simulator-like 1 ms Euler model give its lap."""
    res = solutions[name]
    track = tracks[name]
    T, x_end, ey_max = _time_domain_lap(track, res, model)
    assert T == pytest.approx(res.lap_time, rel=0.01)
    # Open loop over a whole lap the car still ends near the periodic start state ...
    x0 = res.x[0]
    np.testing.assert_allclose(x_end[[0, 1, 2, 3, 5]], x0[[0, 1, 2, 3, 5]], atol=0.05)
    # ... and stays (to a few cm) within the OCP's lateral bound.
    assert ey_max <= track.half_width - FAST.ey_margin + 0.05


def test_grid_refinement(solutions, tracks):
    fine = min_lap_time(tracks["ellipse"], OCPParams(ds=0.05))
    assert fine.success, fine.status
    assert fine.lap_time == pytest.approx(solutions["ellipse"].lap_time, rel=0.02)


def test_space_grid_aligned_with_segments(tracks):
    track = tracks["l_shape"]
    s_grid, kappa = space_grid(track, 0.1)
    assert s_grid[0] == 0.0 and s_grid[-1] == pytest.approx(track.lap_length)
    h = np.diff(s_grid)
    assert np.all(h > 0.0) and np.all(h <= 0.1 + 1e-12)
    for s0 in track.s_start:
        assert np.min(np.abs(s_grid - s0)) < 1e-9
    np.testing.assert_array_equal(kappa, track.curvature(0.5 * (s_grid[:-1] + s_grid[1:])))
    assert len(h) >= math.ceil(track.lap_length / 0.1)


@pytest.mark.parametrize("bad", [dict(ds=0.0), dict(ds=-0.1), dict(ds=float("nan")),
                                 dict(ey_margin=1.0), dict(max_iter=0), dict(v_init=0.0),
                                 dict(rate_weight=-1.0), dict(epsi_max=2.0)])
def test_bad_arguments_raise(tracks, bad):
    with pytest.raises(ValueError):
        min_lap_time(tracks["ellipse"], OCPParams(**bad))


def test_solver_failure_is_reported_not_raised(tracks):
    res = min_lap_time(tracks["ellipse"], OCPParams(ds=0.2, max_iter=2))
    assert not res.success
    assert res.status == "Maximum_Iterations_Exceeded"
    assert res.nit == 2


def test_lap_time_limits_table():
    df = lap_time_limits(["goggle"], OCPParams(ds=0.2))
    assert list(df.columns[:5]) == ["track", "lap_time", "success", "status", "solve_time"]
    assert df.track.tolist() == ["goggle"] and bool(df.success.iloc[0])
    L = Track.from_name("goggle").lap_length
    assert L / 10.0 < df.lap_time.iloc[0] < L
