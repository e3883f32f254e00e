"""Learning MPC: safe-set bookkeeping across the finish line, the QP's constraints, lap times."""

import numpy as np
import pandas as pd
import pytest

from racepaper.controllers.lmpc import LMPC
from racepaper.offline import collect_laps, lmpc_from_data, load_offline
from racepaper.params import LMPCParams


@pytest.fixture(scope="module")
def offline(tracks, model):
    """Two tracking laps + two LMPC laps on l_shape (seeded)."""
    return collect_laps(tracks["l_shape"], 2, np.random.default_rng(5), model=model,
                        progress=False)


def test_lap_data_and_cost_to_go(offline, tracks):
    L = tracks["l_shape"].lap_length
    laps = offline.laps
    assert list(laps["lap"].unique()) == [0, 1, 2, 3]
    assert list(offline.lap_times["controller"]) == ["pid", "mpc", "lmpc", "lmpc"]
    for _, g in laps.groupby("lap"):
        # cost-to-go counts down to 1 on the last step before the finish line
        np.testing.assert_array_equal(g["cost_to_go"].to_numpy(), np.arange(len(g), 0, -1))
        assert g["s"].between(0, L).all()
    # the step count matches the interpolated lap time within one step
    steps = laps.groupby("lap").size().to_numpy()
    np.testing.assert_allclose(steps * 0.1, offline.lap_times["lap_time"], atol=0.1 + 1e-9)
    # the time-optimal trajectory is the fastest LMPC lap
    best = offline.lap_times.query("controller == 'lmpc'")["lap_time"].idxmin()
    assert offline.time_optimal["lap"].iloc[0] == offline.lap_times.loc[best, "lap"]


def test_lmpc_beats_the_tracking_laps(offline):
    lt = offline.lap_times.set_index("controller")["lap_time"]
    tracking = lt.loc[["pid", "mpc"]].min()
    # the first LMPC lap already takes less than 60 % of the tracking lap (measured: ~50 %)
    assert offline.lmpc_lap_times[0] < 0.6 * tracking
    assert offline.lmpc_lap_times[1] < offline.lmpc_lap_times[0] + 0.1


def test_safe_set_extends_past_the_finish(offline, tracks, model):
    track = tracks["l_shape"]
    L = track.lap_length
    lm = lmpc_from_data(track, offline, model=model)
    assert [lap.lap for lap in lm.laps] == [0, 1, 2, 3]
    for lap in lm.laps[:-1]:
        past = lap.q <= 0
        assert past.any() and np.all(lap.x[past, 4] >= L - 1e-9)
        assert np.all(lap.x[~past, 4] < L)
        assert lap.q[0] == lap.lap_steps


def _solve_at(lm, offline, track, lap, step):
    row = offline.laps.query("lap == @lap").iloc[step]
    x = row[["vx", "vy", "wz", "epsi", "s", "ey"]].to_numpy(float)
    x[4] += lap * track.lap_length
    return x, lm.solve(x)


@pytest.mark.parametrize("where", ["mid", "finish"])
def test_qp_constraints_hold(offline, tracks, model, where):
    track = tracks["l_shape"]
    L = track.lap_length
    data = offline
    lm = lmpc_from_data(track, type(data)(data.track_name, data.laps.query("lap < 3"),
                                          data.lap_times, data.time_optimal), model=model)
    lap3 = data.laps.query("lap == 3")
    step = 20 if where == "mid" else len(lap3) - 3
    # replay lap 3 up to the query step, as the closed loop would have stored it
    for _, r in lap3.iloc[:step].iterrows():
        xr = r[["vx", "vy", "wz", "epsi", "s", "ey"]].to_numpy(float)
        xr[4] += 3 * L
        lm.observe(xr, r[["a", "delta"]].to_numpy(float))
    x, res = _solve_at(lm, data, track, 3, step)
    assert res.success, res.status
    # solve_time is the whole call (LTV model, safe set, QP); qp_time the QP alone
    assert 0.0 < res.qp_time < res.solve_time
    lam = res.lam
    # to OSQP's primal tolerance (eps_abs = 1e-3)
    assert lam.min() > -1e-3 and abs(lam.sum() - 1) < 1e-3
    SS = lm.last_selection["SS"]
    np.testing.assert_allclose(res.x[-1], SS.T @ lam, atol=2e-2)
    assert np.all(np.abs(res.u[:, 1]) <= 0.5 + 1e-3) and np.all(np.abs(res.u[:, 0]) <= 1 + 1e-3)
    if where == "finish":
        # the plan crosses the line: its end and the selected points lie past L
        assert res.x[-1, 4] > L and SS[:, 4].max() > L
    # the LMPC promises to finish no later than the stored laps did from there
    assert res.cost_to_go <= lm.last_selection["Q"].max()


def test_lmpc_needs_data(tracks, model):
    lm = LMPC(tracks["l_shape"], model=model)
    with pytest.raises(RuntimeError, match="2 complete laps"):
        lm.solve(np.zeros(6))


@pytest.mark.parametrize("solver", ["daqp", "piqp", "osqp"])
def test_failed_solves_fall_back_and_are_counted(offline, tracks, model, solver):
    track = tracks["l_shape"]
    params = LMPCParams(qp_solver=solver, max_iter=1, ipm_max_iter=1,
                        daqp_max_iter=1)                            # stopped: a failure
    lm = lmpc_from_data(track, offline, params, model=model)
    from racepaper.sim import RaceState
    x = offline.laps.query("lap == 3").iloc[10][["vx", "vy", "wz", "epsi", "s", "ey"]]
    x = x.to_numpy(float)
    x[4] += 3 * track.lap_length
    act = lm.control(RaceState(t=0.0, x=x, track=track))
    assert not act.success and lm.n_failures == 1
    assert sum(lm.fallback.counts.values()) == 1
    assert act.u[0] <= 0.0 and act.u[1] == 0.0        # no plan stored: brake straight


def test_save_load_round_trip(offline, tmp_path):
    offline.save(tmp_path)
    back = load_offline(tmp_path, "l_shape")
    pd.testing.assert_frame_equal(back.laps, offline.laps, check_dtype=False)
    pd.testing.assert_frame_equal(back.lap_times, offline.lap_times, check_dtype=False)
    with pytest.raises(FileNotFoundError, match="make data"):
        load_offline(tmp_path, "goggle")


def test_same_seed_same_files(tracks, model, tmp_path):
    track = tracks["goggle"]
    outs = []
    for i in range(2):
        d = collect_laps(track, 1, np.random.default_rng(9), model=model, progress=False)
        outs.append(d.save(tmp_path / str(i)))
    for name in ("laps.csv", "lap_times.csv", "time_optimal.csv"):
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes()


def test_bad_arguments(tracks):
    with pytest.raises(ValueError, match="n_lmpc_laps"):
        collect_laps(tracks["l_shape"], 0, np.random.default_rng(0))


def test_inputs_stay_in_the_trust_region(offline, tracks, model):
    """The first input stays within u_trust of the linearization input (shifted plan)."""
    track = tracks["l_shape"]
    lm = lmpc_from_data(track, offline, model=model)
    from racepaper.sim import RaceState
    rows = offline.laps.query("lap == 3").iloc[10:14]
    tr = np.asarray(lm.params.u_trust)
    for _, r in rows.iterrows():
        x = r[["vx", "vy", "wz", "epsi", "s", "ey"]].to_numpy(float)
        x[4] += 3 * track.lap_length
        ubar = None if lm._u_plan is None else lm._u_plan[1].copy()
        act = lm.control(RaceState(t=0.0, x=x, track=track))
        assert act.success
        if ubar is not None:
            assert np.all(np.abs(act.u - ubar) <= tr + 2e-3)
    assert lm.params.u_trust is not None


def test_enough_tracking_laps_for_a_larger_safe_set(tracks, model):
    d = collect_laps(tracks["l_shape"], 1, np.random.default_rng(2), model=model, progress=False,
                     lmpc_params=LMPCParams(n_laps=3))
    assert list(d.lap_times["controller"]) == ["pid", "mpc", "mpc", "lmpc"]


def test_data_identified_rows_solve(offline, tracks, model):
    # the paper's eq. (4) option: (vx, vy, wz) rows from the stored data nearest each point
    track = tracks["l_shape"]
    lm = lmpc_from_data(track, offline, LMPCParams(data_model=True), model=model)
    x, res = _solve_at(lm, offline, track, 3, 20)
    assert res.success, res.status
    assert lm.n_data_fallback < lm.N          # most points found data near them


@pytest.mark.parametrize("name", ["l_shape", "m_shape", "goggle", "ellipse"])
def test_stored_laps_reach_the_limit(name):
    """The issue's lap-time criteria on each track's stored data (`make data`, 15 LMPC laps,
    seed 0): no lap more than 0.1 s slower than the best before it, and within 3.5 % of the
    minimum-lap-time OCP.  The LMPC bounds the car's footprint (LMPCParams.footprint_bound),
    the OCP only its centre, so the limit is slightly out of reach; measured: l_shape 4.92 s
    against 4.80 s, m_shape 10.42 / 10.09 (3.3 %), goggle 4.97 / 4.84, ellipse 5.91 / 5.74
    (with the centre bound: 4.84, 10.27, 4.91, 5.87 s, within 2 %)."""
    from pathlib import Path
    folder = Path(__file__).resolve().parent.parent / "data" / name
    if not (folder / "lap_times.csv").is_file():
        pytest.skip("no LMPC data: run `make data`")
    lt = pd.read_csv(folder / "lap_times.csv")
    laps = lt.loc[lt["controller"] == "lmpc", "lap_time"].to_numpy()
    if len(laps) < 15:
        pytest.skip(f"the stored data have {len(laps)} LMPC laps (smoke profile), not 15")
    ocp = pd.read_csv(folder / "ocp.csv")["t"].iloc[-1]
    assert laps.min() <= 1.035 * ocp
    best_before = np.minimum.accumulate(laps)[:-1]
    assert np.all(laps[1:] <= best_before + 0.1)


def test_an_unknown_qp_solver_is_refused(tracks, model):
    with pytest.raises(ValueError, match="qp_solver must be 'daqp', 'piqp' or 'osqp', got 'cvx'"):
        LMPC(tracks["l_shape"], LMPCParams(qp_solver="cvx"), model=model)


def test_footprint_rows_are_the_reach_linearized(tracks, model):
    """The lateral rows bound the body: at e_psi = 0 the centre's old bound; at any heading the
    linearization is exact at its point and a tangent elsewhere (within 2 mm over 0.1 rad)."""
    lm = LMPC(tracks["l_shape"], model=model)
    veh = model.vehicle
    reach = lambda e: 0.5 * veh.length * abs(np.sin(e)) + 0.5 * veh.width * abs(np.cos(e))
    # beyond a quarter turn too (a car turning round): the width reaches across again
    eb = np.array([0.0, 0.3, -0.68, 0.68, 2.2, -2.9])
    c, lateral = lm._footprint_rows(eb)
    H = lm.ey_max + 0.5 * veh.width
    assert c[0] == 0.0 and lateral[0] == pytest.approx(lm.ey_max)
    for k, e in enumerate(eb):
        r0 = H - lateral[k]
        assert r0 + c[k] * e == pytest.approx(reach(e), abs=1e-12)       # exact at its point
        if e != 0.0:
            for de in (-0.1, 0.1):
                assert abs(r0 + c[k] * (e + de) - reach(e + de)) < 2e-3
    # turned 0.68 rad: the centre's bound there is 0.1 m tighter than the old one
    assert lateral[3] - c[3] * eb[3] < lm.ey_max - 0.1
    # the body's half extent across the track at any heading: the rectangle's corners
    from racepaper.controllers.base import footprint_reach
    for e in (0.4, 1.2, 2.2, np.pi, -2.9):
        corners = [0.5 * (sl * veh.length * np.sin(e) + sw * veh.width * np.cos(e))
                   for sl in (-1, 1) for sw in (-1, 1)]
        assert float(footprint_reach(veh, e)) == pytest.approx(max(corners), abs=1e-12)


def test_the_plan_keeps_the_footprint_on_the_track(offline, tracks, model):
    """The LMPC's predicted states keep every body corner inside the track (to the QP's
    linearization), where the centre bound alone let the stored line reach 1.004 m."""
    track = tracks["l_shape"]
    veh = model.vehicle
    n = len(offline.laps.query("lap == 3"))

    def worst_excess(params):
        lm = lmpc_from_data(track, offline, params, model=model)
        H = lm.ey_max + 0.5 * veh.width
        worst = -np.inf
        for step in range(0, n - 15, 6):
            _, res = _solve_at(lm, offline, track, 3, step)
            assert res.success, res.status
            X = res.x[1:]
            body = (np.abs(X[:, 5]) + 0.5 * veh.length * np.abs(np.sin(X[:, 3]))
                    + 0.5 * veh.width * np.cos(X[:, 3]))
            worst = max(worst, float(body.max() - H))
        return worst
    assert worst_excess(LMPCParams()) < 0.005                # measured: -2e-5 m
    assert worst_excess(LMPCParams(footprint_bound=False)) > 0.02   # measured: +0.054 m


@pytest.mark.parametrize("cut", [None, -3, 25])
def test_observe_many_is_observe_row_by_row(offline, tracks, model, cut):
    """The bulk store (what a racer is built with) leaves the history, the lap bookkeeping and
    every lap view bit for bit as storing the rows one by one does: the whole data, a stop
    3 steps after a crossing (mid extension) and 25 steps into a lap."""
    track = tracks["l_shape"]
    laps = offline.laps.sort_values(["lap", "step"])
    X = laps[["vx", "vy", "wz", "epsi", "s", "ey"]].to_numpy(float).copy()
    X[:, 4] += laps["lap"].to_numpy() * track.lap_length
    U = laps[["a", "delta"]].to_numpy(float)
    n = len(X) if cut is None else (len(X) + cut if cut < 0 else
                                    int(np.flatnonzero(laps["lap"].to_numpy() == 2)[0]) + cut)
    one, bulk = LMPC(track, model=model), LMPC(track, model=model)
    for x, u in zip(X[:n], U[:n]):
        one.observe(x, u)
    bulk.observe_many(X[:n], U[:n])
    assert (bulk._last_lap, bulk._since_cross) == (one._last_lap, one._since_cross)
    assert len(bulk.laps) == len(one.laps) >= 1
    for a, b in zip(one.laps, bulk.laps):
        assert (a.lap, a.lap_steps) == (b.lap, b.lap_steps)
        for f in ("x", "u", "q"):
            assert getattr(a, f).tobytes() == getattr(b, f).tobytes()
    np.testing.assert_array_equal(np.asarray(bulk._hist_x), np.asarray(one._hist_x))
    X[:] = np.nan                                 # the stored rows are copies
    assert np.isfinite(np.asarray(bulk._hist_x)).all()
    with pytest.raises(ValueError, match=r"shape \(n, 6\)"):
        bulk.observe_many(X[:, :5], U)


@pytest.mark.parametrize("where", ["mid", "finish"])
def test_condensed_daqp_solves_the_sparse_piqp_qp(offline, tracks, model, where):
    """The condensed QP on DAQP (the default) and the sparse one on PIQP, at the same states
    after the same history: the same plan to the solvers' tolerances (measured on 955 QPs of
    races: the first input within 8e-4, median 7e-7), the multipliers >= 0 to 1e-4 (DAQP's
    1e-6 on sqrt(lambda_reg) lambda = 1e-2 lambda), and the same promised cost-to-go."""
    track = tracks["l_shape"]
    L = track.lap_length
    data = type(offline)(offline.track_name, offline.laps.query("lap < 3"), offline.lap_times,
                         offline.time_optimal)
    lap3 = offline.laps.query("lap == 3")
    step = 20 if where == "mid" else len(lap3) - 3
    res = {}
    for solver in ("daqp", "piqp"):
        lm = lmpc_from_data(track, data, LMPCParams(qp_solver=solver), model=model)
        for _, r in lap3.iloc[:step].iterrows():
            xr = r[["vx", "vy", "wz", "epsi", "s", "ey"]].to_numpy(float)
            xr[4] += 3 * L
            lm.observe(xr, r[["a", "delta"]].to_numpy(float))
        # two solves: the second from the first's plan (and DAQP from its working set)
        x, first = _solve_at(lm, offline, track, 3, step)
        lm._x_plan, lm._u_plan, lm._plan_lap = first.x, first.u, first.lap
        _, second = _solve_at(lm, offline, track, 3, step + 1)
        res[solver] = (first, second)
    for d, p in zip(res["daqp"], res["piqp"]):
        assert d.success and p.success, (d.status, p.status)
        np.testing.assert_allclose(d.u, p.u, atol=2e-3)
        np.testing.assert_allclose(d.u[0], p.u[0], atol=1e-3)
        np.testing.assert_allclose(d.x, p.x, atol=1e-2)
        assert d.lam.min() > -1e-4 and abs(d.lam.sum() - 1) < 1e-6
        assert abs(d.cost_to_go - p.cost_to_go) < 1e-3


def test_the_safe_set_slots_are_a_permutation_and_do_not_change_the_solution(offline, tracks,
                                                                              model):
    """Each multiplier at the slot of its point's index modulo n_points: a permutation of the
    selection, and the QP solved in that order or in the selection's gives the same plan."""
    track = tracks["l_shape"]
    lm = lmpc_from_data(track, offline, model=model)
    x = offline.laps.query("lap == 3").iloc[15][["vx", "vy", "wz", "epsi", "s", "ey"]]
    x = x.to_numpy(float)
    x[4] += 3 * track.lap_length
    a = lm.solve(x)
    order = lm._ss_order(lm.last_selection["which"])
    assert order is not None and sorted(order.tolist()) == list(range(lm.n_ss))
    lm.qp.reset()
    lm._ss_order = lambda which: None                 # the selection's own order
    b = lm.solve(x)
    np.testing.assert_allclose(a.u, b.u, atol=1e-6)
    np.testing.assert_allclose(a.lam, b.lam, atol=1e-6)


def test_the_condensed_qp_refuses_a_bad_multiplier_weight(tracks, model):
    with pytest.raises(ValueError, match="lambda_reg must be > 0"):
        LMPC(tracks["l_shape"], LMPCParams(lambda_reg=0.0), model=model)
    with pytest.raises(ValueError, match="daqp_max_iter must be >= 1"):
        LMPC(tracks["l_shape"], LMPCParams(daqp_max_iter=0), model=model)


def test_condensing_rolls_the_ltv_model_out():
    """``condense``: ``x_{k+1} = X0_k + sum_j S_kj u_j`` is the LTV model rolled out from
    ``x_0`` (random models and inputs, to 1e-12), ``S_kk = B_k`` exactly and no input acts
    before it is applied."""
    from racepaper.controllers.base import condense
    rng = np.random.default_rng(3)
    N = 12
    A = np.eye(6) + 0.1 * rng.standard_normal((N, 6, 6))
    B = rng.standard_normal((N, 6, 2))
    C = rng.standard_normal((N, 6))
    x0 = rng.standard_normal(6)
    X0, S = condense(A, B, C, x0)
    U = rng.standard_normal((N, 2))
    x, want = x0, []
    for k in range(N):
        x = A[k] @ x + B[k] @ U[k] + C[k]
        want.append(x)
    np.testing.assert_allclose((X0.reshape(-1) + S @ U.reshape(-1)).reshape(N, 6), want,
                               rtol=0, atol=1e-12)
    S4 = S.reshape(N, 6, N, 2)
    for k in range(N):
        assert np.array_equal(S4[k, :, k], B[k])
        assert not S4[k, :, k + 1:].any()
