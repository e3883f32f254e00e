"""Tracking controllers: a full lap on every track at 0.8 m/s with noise, and failed solves."""

import numpy as np
import pytest

from racepaper.controllers.tracking import PIDController, TrackingMPC
from racepaper.params import Config, PIDParams, TrackingMPCParams
from racepaper.sim import Simulator, run_closed_loop

V = 0.8


@pytest.mark.parametrize("name", ["l_shape", "m_shape", "goggle", "ellipse"])
@pytest.mark.parametrize("kind", ["pid", "mpc"])
def test_lap_at_target_speed_with_noise(tracks, model, name, kind):
    track = tracks[name]
    ctrl = (PIDController(PIDParams(v_target=V)) if kind == "pid"
            else TrackingMPC(track, TrackingMPCParams(v_target=V), model=model))
    sim = Simulator(track, Config(), rng=np.random.default_rng(2024), model=model)
    res = run_closed_loop(sim, ctrl, np.zeros(6), n_laps=1)
    assert res.status == "ok", res.message
    assert res.n_departures == 0
    ego = res.ego
    assert ego["ey"].abs().max() < (0.2 if kind == "pid" else 0.05)
    # after the 1 s start the speed is held to within 0.1 m/s of the target
    steady = ego[ego["t"] > 2.0]
    assert (steady["vx"] - V).abs().max() < 0.1
    assert res.n_failures == 0
    lap_time = res.laps["lap_time"].iloc[0]
    assert track.lap_length / V < lap_time < 1.1 * track.lap_length / V + 1.0


def test_mpc_result_object(tracks, model):
    track = tracks["l_shape"]
    mpc = TrackingMPC(track, model=model)
    res = mpc.solve(np.array([0.5, 0, 0, 0.05, 3.0, 0.2]))
    assert res.success and res.status == "solved"
    assert res.solve_time > 0 and res.nit > 0
    assert res.x.shape == (11, 6) and res.u.shape == (10, 2)
    assert res.x[0, 4] == 3.0                       # s is reported in track coordinates
    assert np.all(res.u[:, 0] <= 1 + 1e-6) and np.all(np.abs(res.u[:, 1]) <= 0.5 + 1e-6)
    # the plan pulls e_y back towards 0 and vx towards the target
    assert abs(res.x[-1, 5]) < 0.2 and res.x[-1, 0] > 0.6


def test_failed_solve_falls_back_and_is_counted(tracks, model):
    track = tracks["l_shape"]
    mpc = TrackingMPC(track, TrackingMPCParams(max_iter=1), model=model)
    sim = Simulator(track, Config(), rng=np.random.default_rng(0), model=model)
    res = run_closed_loop(sim, mpc, np.zeros(6), n_laps=1, t_max=2.0)
    ego = res.ego.iloc[:-1]
    assert res.n_failures == len(ego) > 0
    assert mpc.fallback.counts["brake"] + mpc.fallback.counts["shifted"] == res.n_failures
    # with no successful plan ever stored the fallback brakes: the car never moves backwards
    assert (ego["a"] <= 0).all() and (res.ego["vx"] > -0.05).all()
