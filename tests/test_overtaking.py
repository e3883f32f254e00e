"""The overtaking stack: planner QPs (eq. 7), selection (eq. 6), MPC-DCBF (eq. 8), strategy."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from racepaper.controllers.mpc_cbf import MPCCBF
from racepaper.experiments import run_scenario, safety_scenarios, sample_scenario
from racepaper.offline import load_offline
from racepaper.params import MPCCBFParams, PlannerParams, VehicleParams
from racepaper.planning.trajectory import (TimeOptimalTrajectory, TrajectoryPlanner,
                                           planner_model_from_laps)
from racepaper.strategy import VARIANTS, make_racer
from racepaper.sysid import identify_curvature_lti
from racepaper.track import Track

DATA = Path(__file__).resolve().parent.parent / "data"


@pytest.fixture(scope="module")
def track():
    return Track.from_name("l_shape")


@pytest.fixture(scope="module")
def data(track):
    if not (DATA / "l_shape" / "laps.csv").is_file():
        pytest.skip("no LMPC data: run `make data`")
    return load_offline(DATA, "l_shape")


@pytest.fixture(scope="module")
def planner(track, data):
    to = TimeOptimalTrajectory.from_frame(data.time_optimal, track.lap_length)
    return TrajectoryPlanner(track, planner_model_from_laps(track, data.laps), to)


def test_curvature_lti_recovers_a_known_model():
    rng = np.random.default_rng(0)
    A = np.eye(6) + 0.05 * rng.standard_normal((6, 6))
    A[:, 4] = 0.0
    A[4, 4] = 1.0
    B, C, E = rng.standard_normal((6, 2)), rng.standard_normal(6), rng.standard_normal(6)
    X, U, k = rng.standard_normal((200, 6)), rng.standard_normal((200, 2)), rng.standard_normal(200)
    Xn = X @ A.T + U @ B.T + C + np.outer(k, E)
    m = identify_curvature_lti(X, U, k, Xn)
    for got, want in ((m.A, A), (m.B, B), (m.C, C), (m.E, E)):
        np.testing.assert_allclose(got, want, atol=1e-6)
    with pytest.raises(ValueError, match="kappa"):
        identify_curvature_lti(X, U, k[:-1], Xn)


@pytest.fixture(scope="module")
def planner_all(track, planner):
    """The planner solving every region's QP, closed corridors too."""
    return TrajectoryPlanner(track, planner.model, planner.time_optimal,
                             replace(PlannerParams(), skip_closed=False))


def test_the_planner_model_is_the_linearization_at_a_stated_speed(track, data):
    """``planner_model_from_laps`` is ``planner_model_at`` the LMPC laps' median speed (the
    model records it); the slip stiffness goes as ``1 / v_x``, so ``v_y`` decays within a
    step at 0.5 m/s (A[1, 1] below 0.1) and not at racing speed (above 0.4); a speed that
    is not positive is refused."""
    from racepaper.dynamics import VehicleModel
    from racepaper.planning.reference import planner_model_at
    m = VehicleModel()
    lti = planner_model_from_laps(track, data.laps, model=m)
    v = float(np.median(data.laps.loc[data.laps["controller"] == "lmpc", "vx"]))
    assert lti.speed == pytest.approx(v)
    at = planner_model_at(m, v)
    for a, b in ((lti.A, at.A), (lti.B, at.B), (lti.C, at.C), (lti.E, at.E)):
        np.testing.assert_array_equal(a, b)
    assert planner_model_at(m, 0.5).A[1, 1] < 0.1 < 0.4 < lti.A[1, 1]
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="must be a positive number"):
            planner_model_at(m, bad)


def test_planner_returns_n_plus_one_candidates_on_their_sides(planner_all):
    planner = planner_all
    x = planner.time_optimal.state_at(3.0)
    opps = np.array([[4.2, 0.3, 0.5], [5.5, -0.5, 0.6]])
    res = planner.plan(x, opps)
    assert len(res.candidates) == 3 and res.success
    sep = planner.vehicle.width + planner.params.separation_margin
    for c in res.candidates:
        assert c.success
        X = c.x
        k = np.arange(1, planner.N + 1)
        s_guess = x[4] + x[0] * k * planner.dt
        for i, o in enumerate(opps):
            ov = np.abs(s_guess - (o[0] + o[2] * k * planner.dt)) < planner.vehicle.length + \
                planner.params.separation_margin
            if not ov.any() or c.max_slack > 1e-3:
                continue
            above = c.region <= int(np.sum(opps[:, 1] > o[1]))   # region index vs sorted
            ey = X[1:, 5][ov]
            if above:
                assert np.all(ey >= o[1] + sep - 2e-3)
            else:
                assert np.all(ey <= o[1] - sep + 2e-3)
    ok = [c.J_s for c in res.candidates if c.success]
    assert res.candidates[res.selected].J_s == min(
        [c.J_s for c in res.candidates if c.feasible] or ok)
    one = planner.plan(x, np.array([[4.5, 0.0, 0.5]]))
    assert one.feasible and one.candidates[0].max_slack < 1e-3      # room above it
    assert one.candidates[one.selected].J_s == min(c.J_s for c in one.candidates
                                                      if c.feasible)


@pytest.mark.parametrize("opps", [
    [[5.0, 0.55, 0.5], [6.5, -0.55, 0.6]],                     # the middle corridor feasible
    [[5.0, 0.6, 0.4], [5.6, -0.6, 0.5], [7.0, 0.0, 0.9]],      # three: two feasible, two not
    [[4.2, 0.3, 0.5], [5.5, -0.5, 0.6]],                       # none feasible (slack needed)
])
def test_planner_qps_agree_with_ipopt_on_the_rebuilt_problem(track, planner_all, opps):
    """DAQP (default), OSQP and IPOPT on the problem rebuilt from scratch give the same
    candidates: the built-once condensed QPs are eq. (7)."""
    from racepaper.bench.ipopt_reference import plan_rebuilt_ipopt
    opps = np.array(opps)
    x = planner_all.time_optimal.state_at(3.0)
    planner_all.reset()
    res = planner_all.plan(x, opps)
    ref = plan_rebuilt_ipopt(planner_all, x, opps)
    osqp = TrajectoryPlanner(track, planner_all.model, planner_all.time_optimal,
                             replace(planner_all.params, qp_solver="osqp", eps=1e-6))
    res_o = osqp.plan(x, opps)
    assert len(res.candidates) == len(opps) + 1 == len(ref["x"])
    for c, c_o, X in zip(res.candidates, res_o.candidates, ref["x"]):
        assert c.success and c_o.success and X is not None
        np.testing.assert_allclose(c.x, X, atol=5e-4)       # measured: <= 8e-5
        np.testing.assert_allclose(c.x, c_o.x, atol=2e-3)
        assert c.feasible == c_o.feasible
        assert c.J_s == pytest.approx(c_o.J_s, abs=0.05)  # K_s x OSQP's tolerance in s


def test_closed_corridors_are_skipped_without_changing_the_selection(track, planner, planner_all):
    x = planner.time_optimal.state_at(3.0)
    # the corridor between the two opponents (0.25 m apart laterally) is closed; of the outer
    # two (0.2 and 0.15 m wide) the one below both is out of reach: 1.2 m across from the
    # ego's e_y = 0.69 in the 0.3 s before it meets the first car
    opps = np.array([[4.2, 0.1, 0.5], [4.6, -0.15, 0.6]])
    planner.reset()
    planner_all.reset()
    a, b = planner.plan(x, opps), planner_all.plan(x, opps)
    closed = [c.region for c in b.candidates if not c.open]
    assert closed == [1, 2]
    assert a.n_skipped == 2 and a.candidates[1].status.startswith("skipped")
    assert a.candidates[1].x is None and a.n_failed == 0
    assert a.selected == b.selected and b.candidates[b.selected].open
    np.testing.assert_allclose(a.x, b.x, atol=1e-9)
    # every corridor closed: nothing is solved and the strategy is told to follow
    wall = np.array([[4.2, 0.45, 0.5], [4.4, 0.0, 0.5], [4.6, -0.45, 0.5]])
    c = planner.plan(x, wall)
    assert c.success and not c.usable and c.status == "no open corridor"
    assert c.n_skipped == 4 and c.selected == -1 and c.solve_time == 0.0


@pytest.fixture(scope="module")
def planner_all_edge(track, planner):
    """``planner_all`` with the paper's top and bottom references at +-0.8 m
    (``edge_clearance=None``), mirror images about the car's lane, and the paper's progress
    at the plan's end (``lookahead_horizon=None``: the lookahead tells the sides apart by
    what lies beyond the plan)."""
    return TrajectoryPlanner(track, planner.model, planner.time_optimal,
                             replace(PlannerParams(), skip_closed=False, edge_clearance=None,
                                     lookahead_horizon=None))


@pytest.mark.parametrize("s0, ey0, region", [(3.0, 0.6, 0), (3.0, -0.7, 1), (12.0, 0.6, 0),
                                              (12.0, -0.65, 1)])
def test_tied_candidates_keep_the_ego_on_its_side(planner_all_edge, s0, ey0, region):
    """Before any overlap both sides promise the same progress: the tie goes to the corridor
    the ego is in, not to whichever side round-off favours (in these four cases round-off
    favours the other side: J_s differs by ~1e-13).  With the paper's references at the
    edge (with ``edge_clearance`` the two sides differ by design)."""
    planner_all = planner_all_edge
    x = planner_all.time_optimal.state_at(s0)
    x[5], x[3] = ey0, 0.0
    opps = np.array([[s0 + 3.5, 0.0 if s0 == 3.0 else 0.1, 0.1]])
    planner_all.reset()
    paper = planner_all.barrier
    # the selection counts the steps inside the controller's barrier, as in the racer
    planner_all.barrier = MPCCBFParams().barrier_constants(planner_all.vehicle)
    try:
        res = planner_all.plan(x, opps)
    finally:
        planner_all.barrier = paper
    J = [c.J_s for c in res.candidates]
    assert all(c.feasible for c in res.candidates)
    assert abs(J[0] - J[1]) <= planner_all.params.tie_tol         # a tie
    assert res.region == region


def test_progress_weight_drives_farther(track, data, planner):
    x = planner.time_optimal.state_at(12.0)   # straight, no opponent in the way
    opps = np.array([[15.5, 0.6, 0.5]])
    far = planner.plan(x, opps).x[-1, 4]
    lazy = TrajectoryPlanner(track, planner.model, planner.time_optimal,
                             replace(PlannerParams(), K_d=0.0))
    near = lazy.plan(x, opps).x[-1, 4]
    assert far > near + 0.05      # a positive K_d must lower the cost of driving farther


def test_failed_candidate_is_never_selected(planner, monkeypatch):
    x = planner.time_optimal.state_at(3.0)
    opps = np.array([[5.5, 0.45, 0.5]])       # 0.9 s to get 0.6 m across to its right
    best = planner.plan(x, opps).selected
    reg = planner._bank.regions[best].qp
    monkeypatch.setattr(reg, "solve", lambda **kw: (None, {"success": False, "status": "x",
                                                           "solve_time": 0.0, "nit": 0,
                                                           "cost": np.nan}))
    res = planner.plan(x, opps)
    assert res.selected != best and res.candidates[best].success is False
    assert res.n_failed == 1
    # the other corridor is closed (0.45 + 0.5 > 0.8): solved only because the open one failed
    assert not res.candidates[res.selected].open and res.n_skipped == 0


def test_switching_penalty_is_charged_on_a_region_change(planner):
    planner.reset()
    x = planner.time_optimal.state_at(3.0)
    opps = np.array([[4.2, 0.0, 0.5]])
    first = planner.plan(x, opps)
    J0 = {c.region: c.J_s for c in first.candidates}
    second = planner.plan(x, opps)
    for c in second.candidates:
        extra = planner.params.switch_penalty if c.key != first.candidates[first.selected].key else 0.0
        assert c.J_s == pytest.approx(J0[c.region] + extra, abs=1.0)


@pytest.fixture(scope="module")
def cbf(track):
    return MPCCBF(track)


def _reference(track, to, s0, N=12):
    xs = to.state_at(s0 + np.arange(N + 1) * 0.1 * to.vx_at(s0))
    return xs


@pytest.mark.parametrize("s0, oey, ov", [(12.3, 0.2, 1.0), (12.3, 0.15, 1.2), (12.5, -0.2, 0.8)])
def test_mpc_cbf_agrees_with_ipopt_and_keeps_the_barrier(track, cbf, s0, oey, ov):
    """On the straight, 2 m/s along the centre line, a slower opponent 1.3 m ahead and less
    than the barrier's half-width (0.35 m) to the side: the barrier is active (the ego must
    brake or swerve); our SQP and IPOPT (same problem) agree."""
    x = np.array([2.0, 0.0, 0.0, 0.0, s0, 0.0])
    xr = np.zeros((13, 6))
    xr[:, 0] = 2.0
    xr[:, 4] = s0 + 0.2 * np.arange(13)
    opps = np.array([[s0 + 1.3, oey, ov]])
    ours = cbf.solve(x, xr, None, opps)
    ref = MPCCBF(track, MPCCBFParams(solver="ipopt", tol=1e-8)).solve(x, xr, None, opps)
    sparse = MPCCBF(track, MPCCBFParams(qp_solver="osqp", max_iter=20, tol=1e-6)).solve(
        x, xr, None, opps)
    conv = MPCCBF(track, MPCCBFParams(max_iter=20, tol=1e-6)).solve(x, xr, None, opps)
    assert ours.success and ref.success and sparse.success and conv.success
    # the sparse QP on OSQP (1e-4, polished), run to convergence: the same solution (after 5
    # SQP steps its inexact QPs leave it up to 0.015 away on the elliptic barrier)
    np.testing.assert_allclose(sparse.u[0], ref.u[0], atol=2e-3)
    # 5 SQP iterations to a 1e-3 step: within 2e-2 of IPOPT; run to convergence: 2e-3
    assert abs(ours.u[0, 1] - ref.u[0, 1]) < 2e-3
    assert abs(ours.u[0, 0] - ref.u[0, 0]) < 2e-2
    np.testing.assert_allclose(conv.u[0], ref.u[0], atol=2e-3)
    free = cbf.solve(x, xr, None, None)
    assert free.u[0, 0] > ours.u[0, 0] + 0.1            # the barrier changed the input
    assert ours.h.min() >= -5e-3                         # h >= 0 along the whole prediction
    gamma = cbf.params.gamma
    cbf_rows = ours.h[1:, 0] - gamma * ours.omega[:, 0] * ours.h[:-1, 0]
    assert cbf_rows.min() >= -5e-3


def test_the_steering_rate_weight_damps_a_lateral_move(track, cbf):
    """``MPCCBFParams.R_rate``: at 4 m/s on the straight, asked to move 0.4 m across from
    straight-ahead steering, the default weight 20 on the steering rate opens with 0.26 rad
    against 0.43 rad at the weight before (5, variant ``steering_rate_5``), the steering's total
    variation over the horizon 1.13 rad against 1.79, and still makes the move (``e_y`` within
    0.01 m of the weight 5's best)."""
    s0 = 12.3
    x = np.array([4.0, 0.0, 0.0, 0.0, s0, 0.0])
    xr = np.zeros((13, 6))
    xr[:, 0], xr[:, 4], xr[:, 5] = 4.0, s0 + 0.4 * np.arange(13), 0.4
    assert cbf.params.R_rate == (0.1, 20.0)
    now = cbf.solve(x, xr, None, None, u_prev=np.zeros(2))
    before = MPCCBF(track, replace(cbf.params, R_rate=(0.1, 5.0))).solve(
        x, xr, None, None, u_prev=np.zeros(2))
    assert now.success and before.success

    def steps(r):
        return np.abs(np.diff(np.concatenate([[0.0], r.u[:, 1]])))

    assert now.u[0, 1] == pytest.approx(0.256, abs=0.02)
    assert before.u[0, 1] == pytest.approx(0.426, abs=0.02)
    assert steps(now).sum() == pytest.approx(1.13, abs=0.1)
    assert steps(before).sum() == pytest.approx(1.79, abs=0.1)
    assert now.x[:, 5].max() > before.x[:, 5].max() - 0.01


def _grown_barrier(params, vehicle, X, opp, tk):
    """The barrier grown by ``prediction_growth * min(t_k, prediction_growth_until)`` along
    ``X``, normalized so that its boundary is 0 (``(ds / a_s)^2 + (de / a_e)^2 - 1``; on the
    straight, where ``c = 1``)."""
    g_s, g_e = params.prediction_growth
    rho2, r2 = params.barrier_constants(vehicle, margin=params.margin_at(X[0, 0]))
    tg = np.minimum(tk, params.prediction_growth_until)
    a_e, a_s = np.sqrt(r2) + g_e * tg, np.sqrt(r2 / rho2) + g_s * tg
    ds = X[:, 4] - (opp[0] + opp[2] * tk)
    return (ds / a_s) ** 2 + ((X[:, 5] - opp[1]) / a_e) ** 2 - 1.0


def test_a_predicted_opponents_barrier_grows_along_the_horizon(track, cbf):
    """An opponent whose future the ego only predicts (a reacting car) is kept outside the
    barrier grown by ``prediction_growth * min(t_k, prediction_growth_until)`` (0.4 and
    0.2 m/s up to 0.3 s: at 2 m/s, with ``margin_slow``, semi-axes 0.72 m and 0.38 m instead
    of 0.60 and 0.32 from 0.3 s on):
    on the straight, a slower car 1.3 m ahead and 0.2 m to the side, the prediction stays
    outside the grown barrier (within 2 % of its normalized value), which the paper's car's
    solution enters by more than 10 %.  ``predicted=False`` is the paper's problem, bit for
    bit."""
    s0 = 12.3
    x = np.array([2.0, 0.0, 0.0, 0.0, s0, 0.0])
    xr = np.zeros((13, 6))
    xr[:, 0] = 2.0
    xr[:, 4] = s0 + 0.2 * np.arange(13)
    opp = np.array([s0 + 1.3, 0.2, 1.0])
    tk = 0.1 * np.arange(cbf.N + 1)
    cbf.reset()
    exact = cbf.solve(x, xr, None, opp[None])
    cbf.reset()
    same = cbf.solve(x, xr, None, opp[None], predicted=[False])
    np.testing.assert_array_equal(exact.u, same.u)
    np.testing.assert_array_equal(exact.x, same.x)
    cbf.reset()
    pred = cbf.solve(x, xr, None, opp[None], predicted=[True])
    assert exact.success and pred.success, (exact.status, pred.status)
    grown_exact = _grown_barrier(cbf.params, cbf.vehicle, exact.x, opp, tk)
    grown_pred = _grown_barrier(cbf.params, cbf.vehicle, pred.x, opp, tk)
    assert grown_pred.min() >= -0.02, grown_pred
    assert grown_exact.min() < -0.1, grown_exact
    # the reported h is the grown barrier's
    assert pred.h[:, 0].min() >= -5e-3
    with pytest.raises(ValueError, match="predicted has 2 flags for 1 opponents"):
        cbf.solve(x, xr, None, opp[None], predicted=[True, False])
    with pytest.raises(ValueError, match="prediction_growth must be two rates >= 0"):
        MPCCBF(track, MPCCBFParams(prediction_growth=(-0.1, 0.2)))


def test_the_footprint_barrier_solves_with_any_number_of_opponents(track):
    """``barrier="footprint"`` (the ego's footprint turned by its heading error) has a shape
    per step: with 1 and 2 opponents the SQP solves and keeps h >= 0 along its prediction."""
    ctrl = MPCCBF(track, MPCCBFParams(barrier="footprint"))
    s0 = 12.3
    x = np.array([2.0, 0.0, 0.0, 0.0, s0, 0.0])
    xr = np.zeros((13, 6))
    xr[:, 0] = 2.0
    xr[:, 4] = s0 + 0.2 * np.arange(13)
    for opps in ([[s0 + 1.3, 0.2, 1.0]], [[s0 + 1.3, 0.2, 1.0], [s0 + 3.0, -0.4, 0.8]]):
        ctrl.reset()
        res = ctrl.solve(x, xr, None, np.array(opps))
        assert res.success, res.status
        assert res.h.shape == (ctrl.N + 1, len(opps))
        assert res.h.min() >= -5e-3


def test_absent_opponents_are_switched_off(track, planner, cbf):
    """No opponent and one far away (h >> 0) are the same problem: from the same cold start,
    the same solution.  (Both start cold: the SQP's answer also depends on its warm start.)"""
    x = planner.time_optimal.state_at(4.0)
    pr = planner.plan(x, np.array([[9.0, 0.0, 0.5]]))
    cbf.reset()
    a = cbf.solve(x, pr.x, pr.u, None)
    cbf.reset()
    b = cbf.solve(x, pr.x, pr.u, np.array([[x[4] + 9.0, 0.0, 0.5]]))   # far: h >> 0
    assert a.success and b.success and b.h.min() > 10.0
    np.testing.assert_allclose(a.u, b.u, atol=1e-3)


def test_barrier_sees_across_the_finish_line(track, planner, cbf):
    L = track.lap_length
    x = planner.time_optimal.state_at(L - 0.9)
    x[4] = 2 * L - 0.9                          # cumulative, second lap
    xr = _reference(track, planner.time_optimal, x[4])
    xr[:, 5] = x[5]
    opp = np.array([[0.1, x[5], 0.3]])           # wrapped s, just past the line, same e_y
    cbf.reset()
    res = cbf.solve(x, xr, None, opp)
    cbf.reset()
    free = cbf.solve(x, xr, None, None)
    assert res.success and free.success, (res.status, free.status)
    assert res.h[0, 0] < 1.0                      # near on the circle, not a lap away
    assert res.x[-1, 4] < free.x[-1, 4] - 0.1 or np.abs(res.x[-1, 5] - x[5]).max() > 0.2


def _safety(track, data, n=2):
    return safety_scenarios(track, 1.5 * data.min_lap_time, n)


def test_scenarios_are_seeded_and_valid(track, data):
    a, b = _safety(track, data), _safety(track, data)
    assert a == b and len(a) == 6
    for sc in a:
        for o in sc.opponents:
            assert 5 <= o.s0 <= 15 and 0.2 <= o.vx <= 1.4 and abs(o.ey) <= 0.7
    with pytest.raises(ValueError, match="inverted"):
        sample_scenario(np.random.default_rng(0), 1, track, 5.0, speed=(1.0, 0.5))
    with pytest.raises(ValueError, match=">= 0"):
        sample_scenario(np.random.default_rng(0), -1, track, 5.0)
    with pytest.raises(ValueError, match="horizon"):
        sample_scenario(np.random.default_rng(0), 1, track, float("nan"))


def test_drawn_opponents_never_overlap_within_the_horizon(track):
    """Two slow cars in one lane 1 m apart at different speeds meet within 7 s: such a draw is
    rejected, and the count of rejected draws is recorded."""
    from racepaper.experiments import first_overlap
    from racepaper.sim import Opponent
    behind, ahead = Opponent(6.0, 0.1, 0.4), Opponent(7.0, 0.15, 0.2)
    hit = first_overlap([behind, ahead], track, horizon=7.2)
    assert hit is not None and hit[1:] == (1, 0)
    assert hit[0] == pytest.approx(3.0, abs=0.11)          # 0.6 m closed at 0.2 m/s
    assert first_overlap([behind, ahead], track, horizon=2.5) is None
    n_redrawn = 0
    for i in range(40):
        sc = sample_scenario(np.random.default_rng([7, i]), 3, track, 7.2, speed=(0.0, 0.4))
        assert first_overlap(sc.opponents, track, 7.2) is None
        n_redrawn += sc.redraws
    assert n_redrawn > 0


@pytest.mark.parametrize("layout, n", [("wall", 5), ("wall", 6), ("staggered", 5),
                                       ("staggered", 6)])
def test_crowds_of_five_and_six_cars_are_all_guarded(track, data, layout, n):
    """No car is dropped: a wall across the track (no gap the ego fits through) and a
    staggered crowd, 5 and 6 cars, all guarded at once by the MPC-CBF and planned around,
    0 collisions.  (The problems for up to 6 opponents are built once, in the constructor.)"""
    from racepaper.experiments import Scenario
    from racepaper.sim import Opponent
    if layout == "wall":
        opps = [Opponent(6.0, float(e), 0.3) for e in np.linspace(-0.75, 0.75, n)]
    else:
        opps = [Opponent(5.0 + 0.5 * i, 0.6 if i % 2 else -0.6, 0.3) for i in range(n)]
    racer = make_racer(track, data)
    racer.record = True
    res, m = run_scenario(racer, Scenario(seed=3, opponents=tuple(opps)), data, t_max=12.0)
    assert m.collisions == 0 and res.status in ("ok", "timeout"), res.message
    guarded = max(r.controller.h.shape[1] for r in racer.records if "h" in r.controller)
    in_range = max(len(r.in_range) for r in racer.records)
    assert guarded == n and in_range >= n - 1
    if layout == "wall":                     # nowhere to go: it follows, it never passes
        assert m.overtaken == 0 and (res.ego["mode"] == "follow").any()


def test_more_opponents_than_the_maximum_are_refused(track, data):
    from racepaper.experiments import Scenario
    from racepaper.sim import Opponent
    racer = make_racer(track, data)
    assert racer.max_opponents == 6
    opps = tuple(Opponent(5.0 + 0.5 * i, 0.6 if i % 2 else -0.6, 0.3) for i in range(7))
    with pytest.raises(ValueError, match="7 opponents, but the controller handles at most 6"):
        run_scenario(racer, Scenario(seed=3, opponents=opps), data)
    x = racer.planner.time_optimal.state_at(4.0)
    near = np.array([[x[4] + 0.5 + 0.3 * i, (-1) ** i * 0.6, 0.3] for i in range(7)])
    with pytest.raises(ValueError, match="7 opponents in range"):
        racer.planner.plan(x, near)
    with pytest.raises(ValueError, match="7 opponents to guard"):
        racer.controller.solve(x, np.repeat(x[None], 11, axis=0), None, near)


@pytest.mark.slow
def test_reduced_safety_set_is_safe(track, data):
    """6 of the safety scenarios (1, 2, 3 opponents): complete, 0 collisions, on track.

    The full 30-scenario set runs in ``make bench`` (``safety_set``)."""
    racer = make_racer(track, data)
    for j, sc in enumerate(_safety(track, data)):
        res, m = run_scenario(racer, sc, data, case=j)
        assert m.complete, (sc, res.message)
        assert m.collisions == 0, sc
        assert m.departures == 0, sc
        ego = res.ego
        assert set(ego["mode"]) <= {"lmpc", "overtake", "follow", "done"}
        ot = ego[ego["mode"].isin(["overtake", "follow"])]
        assert len(ot) > 0 and ot["planner_ms"].notna().all()
        # a pass tracks a region's trajectory; following may have none (every corridor closed)
        assert (ot.loc[ot["mode"] == "overtake", "region"] >= 0).all()
        assert (ot["region"] >= -1).all()


@pytest.mark.slow
def test_a_case_does_not_depend_on_what_ran_before(track, data):
    """Resetting the racer cold-starts every solver: same case -> same log, in any order."""
    sc = _safety(track, data)
    racer = make_racer(track, data)
    alone, _ = run_scenario(racer, sc[3], data)
    run_scenario(racer, sc[4], data)
    after, _ = run_scenario(racer, sc[3], data)
    cols = ["t", "vx", "vy", "wz", "epsi", "s", "ey", "a", "delta", "mode", "region"]
    assert alone.ego[cols].equals(after.ego[cols])


def test_the_ego_commits_to_a_pass_it_can_no_longer_brake_out_of(track, data):
    """The commit rule: with the opponent ahead in the ego's lane closer than the ego's braking
    distance v_rel^2 / (2 |a_min|), a selected pass needing at most commit_slack is tracked
    (a closed corridor's too); with no opponent ahead in its lane at all, an open one;
    otherwise, or with the rule off, the ego follows."""
    from types import SimpleNamespace

    racer = make_racer(track, data)
    assert racer.commit_slack == 0.15
    a_min = abs(racer.planner.limits.a_min)
    x = np.array([3.0, 0.0, 0.0, 0.0, 10.0, 0.1])
    v_opp = 0.5
    stop = (3.0 - v_opp) ** 2 / (2 * a_min)                  # braking distance to its speed
    length = racer.controller.vehicle.length

    def opp(gap, ey=0.1):
        return np.array([[x[4] + length + gap, ey, v_opp]])

    def plan(slack, open_=True, selected=0):
        return SimpleNamespace(selected=selected, open=open_,
                               chosen=SimpleNamespace(max_slack=slack))

    assert racer._must_commit(x, opp(0.5 * stop), plan(0.05))          # cannot stop: commit
    assert not racer._must_commit(x, opp(1.5 * stop), plan(0.05))      # can stop: follow
    assert not racer._must_commit(x, opp(0.5 * stop), plan(0.3))       # pass too infeasible
    assert racer._must_commit(x, opp(0.5 * stop), plan(0.05, open_=False))  # closed too
    assert racer._cannot_stop(x, opp(0.5 * stop)) and not racer._cannot_stop(x, opp(1.5 * stop))
    assert not racer._must_commit(x, opp(0.5 * stop), plan(0.05, selected=-1))
    assert racer._must_commit(x, opp(1.5 * stop, ey=0.9), plan(0.05))   # nobody in the lane
    assert not racer._must_commit(x, opp(1.5 * stop, ey=0.9), plan(0.3))
    assert not racer._must_commit(x, opp(1.5 * stop, ey=0.9), plan(0.05, open_=False))
    racer.commit_slack = None
    assert not racer._must_commit(x, opp(0.5 * stop), plan(0.05))      # rule off


def test_a_region_never_cuts_across_the_nose_of_a_car_just_behind(track, planner, planner_all):
    """A car 0.45 m behind (out of the range of eq. (5), inside the barrier radius) at
    e_y = 0, faster than the ego, and the ego at e_y = 0.55: passing the car ahead on its
    right means crossing in front of it.  Without ``others`` that candidate is feasible and
    its corridor open; with it, the corridor is closed and its QP needs slack."""
    x = planner.time_optimal.state_at(13.0)          # on the straight
    x[0], x[3], x[5] = 1.8, 0.0, 0.55
    ahead = np.array([[x[4] + 1.1, 0.45, 1.2]])      # in range, in the ego's lane
    behind = np.array([[x[4] - 0.45, 0.0, 2.2]])     # just behind, faster than the ego
    assert not planner.in_range(x, behind)[0]
    alone = planner.plan(x, ahead)
    right = [c for c in alone.candidates if c.below is None]   # the region below it
    guarded = planner_all.plan(x, ahead, others=behind)
    right_g = [c for c in guarded.candidates if c.below is None]
    assert right[0].success and right[0].feasible and right[0].open
    assert right_g[0].success and not right_g[0].feasible and not right_g[0].open
    assert right_g[0].max_slack > 0.1
    with pytest.raises(ValueError, match="others near"):
        planner.plan(x, np.repeat(ahead, 4, axis=0), others=np.repeat(behind, 3, axis=0))


def test_following_brakes_in_time_matches_speeds_along_s_and_picks_the_lane(track, data):
    """The follow reference: the car followed is the nearest ahead in the ego's lane; the
    target speed never exceeds what the ego can still brake down from within the gap; speeds
    along s become body speeds by (1 - kappa e_y)."""
    racer = make_racer(track, data)
    a_min = abs(racer.planner.limits.a_min)
    lane = racer.controller.vehicle.width + racer.planner.params.separation_margin
    x = np.array([3.0, 0.0, 0.0, 0.0, 12.3, 0.1])    # l_shape's straight, 3 m/s
    near = np.array([[x[4] + 1.0, x[5] + 0.6, 0.4],     # alongside-ish, other lane
                     [x[4] + 3.9, x[5] + 0.05, 0.0]])   # stopped ahead, in the lane
    assert abs(near[0, 1] - x[5]) > lane > abs(near[1, 1] - x[5])
    xr, _ = racer._follow_reference(x, near)
    overlap = racer.controller.vehicle.length + racer.planner.params.separation_margin
    far4 = near + [[0.0, 0, 0], [0.3, 0, 0]]            # the lane car 4.2 m ahead
    gap = 4.2 - overlap - racer.follow_margin
    v = np.sqrt(2 * a_min * gap)
    assert v < 0.8 * gap and v < racer.planner.time_optimal.vx_at(x[4])
    assert racer._follow_reference(x, far4)[0][1, 0] == pytest.approx(v, rel=1e-9)  # braking
    # the gap it settles at: follow_margin (0.3 m) beyond the planner's overlap distance, so
    # that a corridor can open from it (at the overlap distance every one needs the full
    # lateral separation at once)
    assert racer.follow_margin == pytest.approx(0.3)
    at = np.array([[x[4] + overlap + racer.follow_margin, x[5], 0.4]])
    assert racer._follow_reference(x, at)[0][1, 0] == pytest.approx(0.4, abs=1e-12)
    closer = at - [[0.2, 0, 0]]
    assert racer._follow_reference(x, closer)[0][1, 0] == pytest.approx(0.4 - 0.8 * 0.2)
    # a car alongside (0.25 m ahead, 0.35 m to the side: in the lane's width) is not followed
    beside = np.array([[x[4] + 0.25, x[5] + 0.35, 0.2]])
    assert racer._in_lane(x, beside)[0] and not racer._lane_ahead(x, beside, [0.25])[0]
    xr_b, _ = racer._follow_reference(x, np.vstack([beside, near[1:]]))
    np.testing.assert_allclose(xr_b, xr, atol=1e-12)    # the lane car further ahead is
    # stopping distance: the far car is planned around though out of the range of eq. (5)
    assert not racer.planner.in_range(x, near[1:])[0]
    assert racer._within_stopping_distance(x, near[1:])[0]
    assert not racer._within_stopping_distance(x, near[1:] + [[3.0, 0, 0]])[0]
    # hysteresis: engaged at 5.0 m, it stays engaged up to 1 m beyond the stopping distance
    far = near[1:] + [[1.1, 0, 0]]
    assert racer._within_stopping_distance(x, far)[0]
    slower = x.copy()
    slower[0] = 2.9                                     # braked: the distance shrank to 5.3 m
    assert racer._within_stopping_distance(slower, far + [[1.0, 0, 0]])[0]
    racer.reset()
    assert not racer._within_stopping_distance(slower, far + [[1.0, 0, 0]])[0]
    # on the l_shape hairpin (kappa = 0.70 1/m), on its inside: s-speed -> body speed
    x = np.array([1.0, 0.0, 0.0, 0.0, 10.0, 0.5])
    xr, _ = racer._follow_reference(x, np.array([[x[4] + 3.0, 0.5, 1.0]]))
    v_s = (xr[-1, 4] - xr[0, 4]) / (racer.controller.dt * (len(xr) - 1))
    kappa = track.curvature(xr[1:, 4])
    np.testing.assert_allclose(xr[1:, 0], v_s * (1 - kappa * 0.5), rtol=1e-9)
    assert kappa[0] == pytest.approx(1 / 1.4324, rel=1e-3)


def test_a_corridor_must_be_wide_enough_to_be_open(track, planner):
    """Two cars at e_y = +-(d + separation_margin + 0.025) leave the ego's centre a corridor
    0.05 m wide between their separation margins: open only with a least width <= 0.05
    (default 0.10 at the ego's 2 m/s: closed)."""
    x = planner.time_optimal.state_at(13.0)
    x[0], x[5] = 2.0, 0.0
    e = planner.vehicle.width + planner.params.separation_margin_at(x[0]) + 0.025
    opps = np.array([[x[4] + 1.5, e, 0.5], [x[4] + 1.5, -e, 0.5]])
    mid = [c for c in planner.plan(x, opps).candidates if c.region == 1][0]
    assert mid.corridor[1] - mid.corridor[0] == pytest.approx(0.05)
    assert not mid.open
    loose = TrajectoryPlanner(track, planner.model, planner.time_optimal,
                              replace(PlannerParams(), corridor_min_width=0.05,
                                      corridor_min_width_slow=None))
    assert [c for c in loose.plan(x, opps).candidates if c.region == 1][0].open


def test_a_corridor_at_the_edge_needs_more_room_at_racing_speed(track, planner):
    """A car 1.5 m ahead whose side leaves the ego's centre 0.13 m down to ``-ey_limit`` (its
    separation margin at the ego's speed included): at 4.5 m/s the corridor is closed
    (``corridor_min_width`` 0.15), at 1 m/s open (``corridor_min_width_slow`` 0.10); with
    0.10 at every speed (variant ``narrow_corridors``) open at both.  The least width is
    linear in the ego's speed between ``slow_margin_speeds``."""
    p = planner.params
    assert [p.corridor_min_width_at(v) for v in (0.0, 2.0, 2.5, 3.0, 5.0)] == \
        pytest.approx([0.10, 0.10, 0.125, 0.15, 0.15], abs=1e-12)
    narrow = TrajectoryPlanner(track, planner.model, planner.time_optimal,
                               replace(PlannerParams(), corridor_min_width=0.1,
                                       corridor_min_width_slow=None))
    x = planner.time_optimal.state_at(13.0)
    x[1], x[2], x[3], x[5] = 0.0, 0.0, 0.0, -0.72        # in the corridor already

    def below(pl, vx):
        xx = x.copy()
        xx[0] = vx
        ey = -p.ey_limit + 0.13 + planner.vehicle.width + p.separation_margin_at(vx)
        pl.reset()
        c = [c for c in pl.plan(xx, np.array([[xx[4] + 1.5, ey, 0.5]])).candidates
             if c.above == 0][0]
        assert c.corridor[1] - c.corridor[0] == pytest.approx(0.13, abs=1e-9)
        return c.open

    assert not below(planner, 4.5) and below(planner, 1.0)
    assert below(narrow, 4.5) and below(narrow, 1.0)
    with pytest.raises(ValueError, match="corridor_min_width_slow"):
        replace(p, corridor_min_width_slow=-0.1).corridor_min_width_at(1.0)


@pytest.mark.parametrize("qp_solver", ["daqp", "osqp"])
def test_solve_time_covers_the_whole_call(track, qp_solver):
    """``solve_time`` is the whole ``MPCCBF.solve`` call (linearization, assembly, QPs);
    ``qp_time`` the QP solves only: strictly less, and neither exceeds the call timed from
    outside."""
    import time
    ctrl = MPCCBF(track, MPCCBFParams(qp_solver=qp_solver))
    x = np.array([2.0, 0.0, 0.0, 0.0, 12.3, 0.0])
    xr = np.zeros((13, 6))
    xr[:, 0] = 2.0
    xr[:, 4] = 12.3 + 0.2 * np.arange(13)
    t0 = time.perf_counter()
    res = ctrl.solve(x, xr, None, np.array([[13.6, 0.2, 1.0]]))
    outside = time.perf_counter() - t0
    assert res.success
    assert 0.0 < res.qp_time < res.solve_time <= outside


def test_barrier_shapes():
    """The circle is the paper's h; the ellipse passes through the corners of the overlap set
    |ds| < l + m, |de_y| < d + m and contains it; the footprint ellipse is the ellipse at
    e_psi = 0 and widens across the track when the ego is turned; anything else is refused."""
    veh = VehicleParams()
    l, d = veh.length, veh.width
    rho2, r2 = MPCCBFParams(barrier="circle", margin=0.0).barrier_constants(veh)
    assert rho2 == 1.0 and r2 == pytest.approx(l ** 2 + d ** 2)
    p = MPCCBFParams(barrier="ellipse", margin=0.05)
    rho2, r2 = p.barrier_constants(veh)
    h = lambda ds, de: rho2 * ds ** 2 + de ** 2 - r2
    a, b = l + 0.05, d + 0.05
    assert h(a, b) == pytest.approx(0.0, abs=1e-12)                # a corner: on the boundary
    for ds, de in [(0.0, 0.0), (a, 0.0), (0.0, b), (0.9 * a, 0.9 * b)]:
        assert h(ds, de) < 0.0                                     # overlap set: inside
    assert h(0.0, np.sqrt(2) * b + 1e-6) > 0.0 and h(np.sqrt(2) * a + 1e-6, 0.0) > 0.0
    assert np.sqrt(r2) < np.sqrt(l ** 2 + d ** 2)                  # narrower than the circle
    fp = MPCCBFParams(barrier="footprint", margin=0.05)
    assert fp.barrier_constants(veh, 0.0) == pytest.approx((rho2, r2))
    assert fp.barrier_constants(veh, 0.6)[1] > r2
    with pytest.raises(ValueError, match="barrier must be 'circle', 'ellipse' or 'footprint'"):
        MPCCBFParams(barrier="square").barrier_constants(veh)


def test_the_corridor_check_starts_the_lane_change_at_the_ego_rate(track, planner):
    """The S-bend case of ``PlannerParams.corridor_ego_rate`` on a straight: the ego at
    e_y = -0.64, 2.85 m/s, a car 1.53 m ahead at e_y = 0.10 and 1.21 m/s.  The pass on its
    left is closed for an ego driving straight (a lane change from rest reaches 0.81 m of
    the 1.09 m needed in the 0.6 s to the overlap) and open for one heading left at 1.2 m/s
    (``v_x sin e_psi``); the planner from rest (variant ``no_ego_rate``) closes it either
    way, and the full planner counts the step where the two differ (its witness)."""
    x = planner.time_optimal.state_at(13.5)
    x[0], x[1], x[2], x[5] = 2.85, 0.0, 0.0, -0.64
    opps = np.array([[x[4] + 1.53, 0.10, 1.21]])
    rest = TrajectoryPlanner(track, planner.model, planner.time_optimal,
                             replace(PlannerParams(), corridor_ego_rate=False))
    left = (None, 0)
    for epsi, opened in ((0.0, False), (float(np.arcsin(1.2 / 2.85)), True)):
        x[3] = epsi
        planner.reset()
        rest.reset()
        assert {c.key: c.open for c in planner.plan(x, opps).candidates}[left] is opened
        assert {c.key: c.open for c in rest.plan(x, opps).candidates}[left] is False
        assert planner.divergences["corridor_ego_rate=False"] == int(opened)
        assert rest.divergences["corridor_ego_rate=False"] == 0


@pytest.mark.parametrize("ds", [2.5, 3.5])
def test_the_bezier_weight_keeps_a_planned_pass_nearer_the_racing_line(track, planner, ds):
    """``PlannerParams.Q_ref`` (5; the authors' 20 is variant ``bezier_weight_20``, and
    ``paper``'s): in the long left arc of ``l_shape`` (the racing line near its inside, e_y
    0.6-0.7) a car 2.5-3.5 m ahead at e_y = 0.3 and the pass on its right (the arc's
    outside).  Before the overlap the plan rides nearer the racing line with the lighter
    weight on the region's Bezier path: its mean e_y at least 0.05 m higher (measured 0.06 /
    0.14), with no separation slack in either."""
    assert planner.params.Q_ref == 5.0
    assert VARIANTS["bezier_weight_20"][1] == {"Q_ref": 20.0}
    assert VARIANTS["paper"][1]["Q_ref"] == 20.0
    x = planner.time_optimal.state_at(8.0)
    x[5] = 0.0
    opps = np.array([[x[4] + ds, 0.3, 1.2]])
    mean_ey = {}
    for q in (5.0, 20.0):
        p = TrajectoryPlanner(track, planner.model, planner.time_optimal,
                              replace(planner.params, Q_ref=q, skip_closed=False))
        right = [c for c in p.plan(x, opps).candidates if c.key == (0, None)][0]
        assert right.success and right.max_slack == 0.0
        mean_ey[q] = float(right.x[1:, 5].mean())
    assert mean_ey[5.0] >= mean_ey[20.0] + 0.05, mean_ey


def test_corridors_are_judged_by_the_cars_in_the_order_the_ego_meets_them(track, planner):
    """On the straight at 5 m/s: a car 3.2 m ahead at e_y = 0.05 and one 8 m beyond it at
    e_y = -0.36 (both in range).  Side by side the corridor between them would be closed
    (0.41 m apart, the centre needs 0.7); in sequence it is open: right of the first, then
    1.45 s to move 0.3 m left of the second (``corridor_rule="sequence"``, the default).  A
    third car beyond the range, 1.5 m past the first at e_y = 0.59, closes the pass on the
    first car's left (0.94 is past the 0.8 bound, 0.24 too far across in 0.15 s).  The pass
    on the first car's left needs 0.79 m across in 0.6 s: ``a T^2 / 4`` is 0.81 m at the
    lane change's 9 m/s^2 (open), 0.54 m at 6 (closed)."""
    x = planner.time_optimal.state_at(12.0)
    x[0], x[1], x[3], x[5] = 5.0, 0.0, 0.0, -0.39        # driving straight: no lateral rate
    opps = np.array([[x[4] + 3.2, 0.05, 0.77], [x[4] + 11.1, -0.36, 0.5]])
    width = TrajectoryPlanner(track, planner.model, planner.time_optimal,
                              replace(PlannerParams(), corridor_rule="width"))
    planner.reset()
    key = {c.key: c.open for c in planner.plan(x, opps).candidates}
    old = {c.key: c.open for c in width.plan(x, opps).candidates}
    between = (0, 1)            # below car 0, above car 1
    assert key[between] and not old[between]
    six = TrajectoryPlanner(track, planner.model, planner.time_optimal,
                            replace(PlannerParams(), corridor_lateral_accel=6.0))
    assert key[(None, 0)] and planner.params.corridor_lateral_accel == 9.0
    assert not {c.key: c.open for c in six.plan(x, opps).candidates}[(None, 0)]
    # the witness of lane_change_6: this step counted, by the planner at 9 only
    assert planner.divergences["corridor_lateral_accel=6"] == 1
    assert six.divergences["corridor_lateral_accel=6"] == 0
    planner.plan(x, opps[1:])          # one car, far: both lane changes reach its sides
    assert planner.divergences["corridor_lateral_accel=6"] == 1
    x[0], x[5] = 2.63, 0.16
    first = np.array([[x[4] + 3.24, 0.14, 0.68]])
    third = np.array([[x[4] + 4.72, 0.59, 0.64]])
    assert not planner.in_range(x, third)[0]
    left = lambda r: [c.open for c in r.candidates if c.below == 0][0]   # noqa: E731
    assert left(planner.plan(x, first))
    assert not left(planner.plan(x, first, beyond=third))
    with pytest.raises(ValueError, match="corridor_rule"):
        TrajectoryPlanner(track, planner.model, planner.time_optimal,
                          replace(PlannerParams(), corridor_rule="wide"))
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="edge_clearance must be None or a finite"):
            TrajectoryPlanner(track, planner.model, planner.time_optimal,
                              replace(PlannerParams(), edge_clearance=bad))


def test_a_car_in_range_reached_late_may_be_passed_on_either_side(track, planner):
    """Development seed 8's case 210 on m_shape_icra2022, on l_shape's straight: at 4.95 m/s
    at e_y = -0.56 the ego passes car A (1.8 m ahead, e_y = -0.08) on its right; car B
    (7.6 m ahead, e_y = 0.17) is in range too, car C beyond it (9.1 m, e_y = -0.51) is not.
    The region right of A lies right of B in e_y order, and right of B then past C is
    closed; but the ego meets B 1.9 s from now, after the planner's 1.2 s horizon, and can
    pass it on its left (``PlannerParams.corridor_side_horizon``, default): the region stays
    open.  With every car in range on the region's side (``inf``, variant ``fixed_sides``)
    it was closed, the ego followed beside A and braked into a track departure."""
    x = planner.time_optimal.state_at(12.0)
    x[0], x[3], x[5] = 4.95, 0.0, -0.56
    opps = np.array([[x[4] + 1.76, -0.08, 1.08], [x[4] + 7.61, 0.17, 1.16]])
    beyond = np.array([[x[4] + 9.14, -0.51, 1.04]])
    fixed = TrajectoryPlanner(track, planner.model, planner.time_optimal,
                              replace(PlannerParams(), corridor_side_horizon=float("inf")))
    now = {c.key: c.open for c in planner.plan(x, opps, beyond=beyond).candidates}
    old = {c.key: c.open for c in fixed.plan(x, opps, beyond=beyond).candidates}
    right_of_a = (0, None)
    assert now[right_of_a] and not old[right_of_a]
    # a region's own bounding cars keep their sides: between B and A (left of A, right of B)
    # and left of both are judged alike by both rules
    for key in ((1, 0), (None, 1)):
        assert now[key] == old[key]
    # met within the side horizon (2 s > 1.9 s), B binds the ego to the region's side again
    late = TrajectoryPlanner(track, planner.model, planner.time_optimal,
                             replace(PlannerParams(), corridor_side_horizon=2.0))
    assert {c.key: c.open for c in late.plan(x, opps, beyond=beyond).candidates}[right_of_a] \
        == old[right_of_a]


def test_margins_shrink_with_the_egos_speed():
    """The planner's epsilon and the barrier's clearance: the slow values at or below 2 m/s,
    the full ones at or above 3 m/s, linear between; None keeps the full value everywhere;
    a bad schedule is refused."""
    pp, cp = PlannerParams(), MPCCBFParams()
    for v, eps, m in ((0.0, 0.10, 0.025), (2.0, 0.10, 0.025), (2.5, 0.125, 0.0375),
                      (3.0, 0.15, 0.05), (5.5, 0.15, 0.05)):
        assert pp.separation_margin_at(v) == pytest.approx(eps, abs=1e-12)
        assert cp.margin_at(v) == pytest.approx(m, abs=1e-12)
    const_p = replace(pp, separation_margin_slow=None)
    const_c = replace(cp, margin_slow=None)
    assert const_p.separation_margin_at(0.5) == pp.separation_margin
    assert const_c.margin_at(0.5) == cp.margin
    for bad in (dict(separation_margin_slow=-0.1), dict(slow_margin_speeds=(3.0, 2.0)),
                dict(separation_margin_slow=float("nan"))):
        with pytest.raises(ValueError, match="separation_margin_slow"):
            replace(pp, **bad).separation_margin_at(1.0)
    with pytest.raises(ValueError, match="margin_slow"):
        replace(cp, slow_margin_speeds=(2.0, 2.0)).margin_at(1.0)


def test_a_corridor_beside_a_slow_car_opens_at_a_slow_pace(track, planner, cbf):
    """A car at e_y = 0.38, 1.5 m ahead at 0.5 m/s, the ego at e_y = 0.7: left of it the
    ego's centre has 0.8 - (0.38 + 0.2 + epsilon): 0.07 m at racing speed (closed, below
    ``corridor_min_width``), 0.12 m with the ego at 1 m/s (open).  With the margins constant
    (variant ``constant_margins``) it is closed at both speeds.  The MPC-DCBF's barrier takes
    its clearance from the same speed."""
    x = planner.time_optimal.state_at(12.0)
    x[1], x[2], x[3], x[5] = 0.0, 0.0, 0.0, 0.7
    opp = np.array([[x[4] + 1.5, 0.38, 0.5]])
    const = TrajectoryPlanner(track, planner.model, planner.time_optimal,
                              replace(PlannerParams(), separation_margin_slow=None))

    def left(pl, vx):
        xx = x.copy()
        xx[0] = vx
        pl.reset()
        return [c for c in pl.plan(xx, opp).candidates if c.below == 0][0]

    fast, slow = left(planner, 3.5), left(planner, 1.0)
    assert fast.corridor[1] - fast.corridor[0] == pytest.approx(0.07, abs=1e-9)
    assert slow.corridor[1] - slow.corridor[0] == pytest.approx(0.12, abs=1e-9)
    assert not fast.open and slow.open
    assert not left(const, 3.5).open and not left(const, 1.0).open
    p = cbf.params
    for vx, m in ((1.0, p.margin_slow), (3.5, p.margin)):
        xx = x.copy()
        xx[0] = vx
        cbf.reset()
        cbf.solve(xx, np.repeat(xx[None], cbf.N + 1, axis=0), None, opp)
        assert cbf._shape_const == pytest.approx(p.barrier_constants(cbf.vehicle, margin=m))


def test_separation_grows_with_the_racing_lines_heading(track, planner):
    """Eq. (7)'s lateral separation: d + epsilon = 0.35 m where the time-optimal lap runs
    along the track, the turned footprint where it does not (at 0.8 rad: 0.1 + 0.2 sin 0.8
    + 0.1 cos 0.8 + 0.15 = 0.464 m); ``separation_heading=False`` keeps 0.35 everywhere."""
    s = np.linspace(0.0, track.lap_length, 400, endpoint=False)
    epsi = planner.time_optimal.state_at(s)[:, 3]
    sep = planner._separation(s)
    want = 0.1 + 0.2 * np.abs(np.sin(epsi)) + 0.1 * np.cos(epsi) + 0.15
    np.testing.assert_allclose(sep, want, rtol=1e-12)
    assert sep.min() >= 0.35 - 1e-3 and sep.max() > 0.40        # the hairpin's heading
    flat = TrajectoryPlanner(track, planner.model, planner.time_optimal,
                             replace(PlannerParams(), separation_heading=False))
    np.testing.assert_allclose(flat._separation(s), 0.35, rtol=1e-12)


def test_the_sqp_stops_once_its_barrier_rows_are_slack_and_the_barrier_holds(track, planner,
                                                                            cbf):
    """An opponent 6 m ahead: the barrier is far from binding.  The first QP's solution is
    then the answer (its barrier rows, relinearized there, are exact and still slack): one
    QP instead of two, the same inputs.  Near the opponent (1.3 m, active barrier) the
    iterations go on as before."""
    x = planner.time_optimal.state_at(4.0)
    pr = planner.plan(x, np.array([[x[4] + 6.0, 0.0, 0.5]]))
    far = np.array([[x[4] + 6.0, 0.0, 0.5]])
    always = MPCCBF(track, MPCCBFParams(inactive_tol=np.inf))      # the rule off
    cbf.reset()
    a = cbf.solve(x, pr.x, pr.u, far)
    b = always.solve(x, pr.x, pr.u, far)
    assert a.success and b.success and a.h.min() > 1.0
    assert a.nit == 1 and b.nit >= 2
    np.testing.assert_allclose(a.u, b.u, atol=1e-9)
    s0 = 12.3
    xa = np.array([2.0, 0.0, 0.0, 0.0, s0, 0.0])
    xr = np.zeros((13, 6))
    xr[:, 0] = 2.0
    xr[:, 4] = s0 + 0.2 * np.arange(13)
    near = np.array([[s0 + 1.3, 0.2, 1.0]])
    cbf.reset()
    always.reset()
    c, d = cbf.solve(xa, xr, None, near), always.solve(xa, xr, None, near)
    assert c.nit == d.nit >= 2
    np.testing.assert_allclose(c.u, d.u, atol=1e-9)


def _left_edge_reference(epsi: float):
    """A reference along the left edge (e_y = 0.8, the centre's bound) at 2 m/s, turned
    ``epsi``."""
    xr = np.zeros((13, 6))
    xr[:, 0] = 2.0
    xr[:, 3] = epsi
    xr[:, 4] = 12.3 + 0.2 * np.arange(13)
    xr[:, 5] = 0.8
    return xr


def _corner(res):
    """How far from the centre line the predicted body reaches on the left, per step."""
    veh = VehicleParams()
    e = res.x[1:]
    return e[:, 5] + 0.5 * veh.length * np.abs(np.sin(e[:, 3])) \
        + 0.5 * veh.width * np.abs(np.cos(e[:, 3]))


def test_mpc_cbf_keeps_the_footprint_on_the_track(track):
    """A reference along the left edge (e_y = 0.8, the centre's bound) turned 0.5 rad towards
    it, from e_y = 0.5: with ``footprint_bound`` the predicted body corners stay within
    half_width - ey_margin + d/2 = 0.9 m of the centre line (measured 0.897); with the
    centre's bound alone (``footprint_bound=False``) they reach 0.918 m."""
    x = np.array([2.0, 0.0, 0.0, 0.5, 12.3, 0.5])
    xr = _left_edge_reference(0.5)
    corner = _corner

    on = MPCCBF(track).solve(x, xr)                         # the default: the footprint
    off = MPCCBF(track, MPCCBFParams(footprint_bound=False)).solve(x, xr)   # the centre only
    assert on.success and off.success
    assert corner(on).max() <= 0.9 + 0.002
    assert corner(off).max() > 0.91
    assert np.abs(off.x[1:, 5]).max() <= 0.8 + 0.01          # the centre's bound alone


def test_the_footprint_bound_sees_the_yaw_a_lane_reference_does_not_have(track):
    """A lane reference (``e_psi = 0``, as the follow mode's) along the left edge at e_y = 0.8,
    the car at e_y = 0.6 turned 0.5 rad towards it.  At ``e_psi = 0`` the footprint's rows are
    the centre's alone, so linearized at the reference's heading (``footprint_heading=
    "reference"``) the body's corners leave the 0.9 m the footprint may reach; linearized at
    the controller's own prediction (``"prediction"``, from the second step on) they stay in."""
    x = np.array([2.0, 0.0, 0.0, 0.5, 12.3, 0.6])
    xr = _left_edge_reference(0.0)
    worst = {}
    for heading in ("prediction", "reference"):
        ctrl = MPCCBF(track, MPCCBFParams(footprint_heading=heading))
        first = ctrl.solve(x, xr)
        x1 = first.x[1].copy()                       # one step on, along its own prediction
        xr1 = xr.copy()
        xr1[:, 4] += x1[4] - xr[0, 4]
        xr1[0] = x1
        second = ctrl.solve(x1, xr1)
        assert first.success and second.success
        worst[heading] = _corner(second).max()
    assert worst["prediction"] <= 0.9 + 0.005
    assert worst["reference"] > worst["prediction"] + 0.01
    with pytest.raises(ValueError, match="footprint_heading must be prediction or reference"):
        MPCCBF(track, MPCCBFParams(footprint_heading="plan"))


def test_the_planners_lateral_bound_follows_the_footprint_when_asked(track, planner):
    """``footprint_limit``: the centre's bound is ey_limit + d/2 minus the footprint's reach
    at the time-optimal lap's heading (ey_limit where it runs along the track); off (the
    default): ey_limit everywhere."""
    s = np.linspace(0.0, track.lap_length, 300, endpoint=False)
    p = planner.params
    np.testing.assert_allclose(planner._lateral_limit(s), p.ey_limit, rtol=0, atol=0)
    fp = TrajectoryPlanner(track, planner.model, planner.time_optimal,
                           replace(PlannerParams(), footprint_limit=True))
    epsi = planner.time_optimal.epsi_at(s)
    want = p.ey_limit + 0.1 - 0.2 * np.abs(np.sin(epsi)) - 0.1 * np.cos(epsi)
    np.testing.assert_allclose(fp._lateral_limit(s), want, rtol=1e-12)
    assert fp._lateral_limit(s).max() <= p.ey_limit + 1e-12
    assert fp._lateral_limit(s).min() < p.ey_limit - 0.05       # the hairpin's heading


def test_mpc_cbf_linearizes_along_its_last_prediction(track, monkeypatch):
    """``linearize_on="previous"`` (the default): the second step's model is linearized at
    the measured state, then along the first step's prediction shifted by one step (its
    inputs too); ``"plan"`` (the paper's, variant ``plan_linearization``) along the plan.
    After ``reset_warm_start`` (a new pass), or when the measured ``s`` is not where the last
    prediction put it (a step skipped), along the plan again.  An unknown value is refused."""
    x = np.array([3.0, 0.0, 0.0, 0.0, 2.0, 0.2])
    xr = np.zeros((13, 6))
    xr[:, 0] = 3.0
    xr[:, 4] = 2.0 + 0.3 * np.arange(13)
    xr[:, 5] = np.linspace(0.2, 0.5, 13)
    ur = np.full((12, 2), 0.1)
    seen = []
    for mode in ("plan", "previous"):
        c = MPCCBF(track, MPCCBFParams(linearize_on=mode))
        orig = c.model.linearize_on_track
        monkeypatch.setattr(c.model, "linearize_on_track",
                            lambda tr, xl, u, *a: (seen.append((xl.copy(), u.copy())),
                                                   orig(tr, xl, u, *a))[1])
        first = c.solve(x, xr, ur)
        assert first.success
        x1 = first.x[1].copy()
        xr1 = np.vstack([xr[1:], xr[-1:] + [0, 0, 0, 0, 0.3, 0]])
        c.solve(x1, xr1, ur)                                 # the next step
        xl, u = seen[-1]
        np.testing.assert_array_equal(xl[0], x1)
        if mode == "plan":
            np.testing.assert_array_equal(xl[1:], xr1[1:10])
            np.testing.assert_array_equal(u, ur[:10])
        else:
            np.testing.assert_array_equal(xl[1:], first.x[2:11])
            np.testing.assert_array_equal(u[:-1], first.u[1:])
            c.reset_warm_start()
            c.solve(x1, xr1, ur)
            np.testing.assert_array_equal(seen[-1][0][1:], xr1[1:10])
            second = c.solve(x1, xr1, ur)                    # the same step again: s not moved
            assert second.success
            np.testing.assert_array_equal(seen[-1][0][1:], xr1[1:10])
    with pytest.raises(ValueError, match="linearize_on"):
        MPCCBF(track, MPCCBFParams(linearize_on="prediction"))


def test_every_solver_reports_its_counters_through_stats(track, data):
    """race_metrics reads the counters through stats() (controllers.base.SolverStats), not
    through private attributes: each part's counters, prefixed, and zero after a reset."""
    from racepaper.strategy import make_racer
    racer = make_racer(track, data)
    st = racer.stats()
    assert list(st) == ["mode_switches", "lmpc_failures", "lmpc_fallback_shifted",
                        "lmpc_fallback_brake", "planner_region_failures", "planner_no_candidate",
                        "planner_fallback_steps", "cbf_failures", "cbf_barrier_relaxed",
                        "cbf_fallback_shifted", "cbf_fallback_brake"]
    assert all(v == 0 for v in st.values())
    racer.controller.n_failures += 2
    racer.controller.fallback.counts["brake"] += 1
    racer.planner.n_no_candidate += 3
    st = racer.stats()
    assert (st["cbf_failures"], st["cbf_fallback_brake"], st["planner_no_candidate"]) == (2, 1, 3)
    racer.reset()
    assert all(v == 0 for v in racer.stats().values())


def test_a_recorded_step_replans_to_the_same_result(track, data):
    """A StepRecord keeps every input the strategy gave the planner (the cars beyond the range
    and the closed-corridor request included): replayed in order on a fresh planner, every
    recorded step gives the recorded selection and trajectory exactly.  Without ``beyond`` and
    ``solve_closed`` 53 of 225 steps of the first six safety scenarios differed (measured)."""
    from racepaper.campaign import HORIZON_LAPS
    racer = make_racer(track, data)
    racer.record = True
    fresh = make_racer(track, data).planner
    n = 0
    for sc in safety_scenarios(track, HORIZON_LAPS * data.min_lap_time, 2)[1:3]:
        run_scenario(racer, sc, data)
        fresh.reset()
        for r in racer.records:
            again = r.replan(fresh)
            assert again.selected == r.planner.selected and again.status == r.planner.status
            if r.planner.x is not None:
                np.testing.assert_array_equal(again.x, r.planner.x)
            n += 1
    assert n > 20


def test_race_metrics_flatten_into_the_case_row_in_a_fixed_order():
    """RaceMetrics.as_row: the fields in order, each opponent's overtake as three columns at
    the place of ``overtakes``, ``pass_times`` after ``all_overtaken``, the solver counters
    last (the campaign's case rows and their cache depend on this order)."""
    from dataclasses import fields

    from racepaper.experiments import RaceMetrics
    from racepaper.passing import OvertakeOutcome
    names = [f.name for f in fields(RaceMetrics)]
    values = {k: 0 for k in names}
    values.update(overtakes=[OvertakeOutcome(1.0, 2.5, True, 0.0),
                             OvertakeOutcome(1.5, np.nan, False, 11.0)],
                  steps=[], solver={"cbf_failures": 2})
    row = RaceMetrics(**values).as_row()
    i = names.index("overtakes")
    per_opp = [f"overtake_{k}_{j}" for j in (0, 1) for k in ("start", "end", "time")]
    j = names.index("all_overtaken")
    expected = (names[:i] + per_opp + names[i + 1:j + 1] + ["pass_times"]
                + [k for k in names[j + 1:] if k != "solver"] + ["cbf_failures"])
    assert list(row) == expected
    assert row["overtake_time_0"] == 1.5 and np.isnan(row["overtake_time_1"])
    assert row["pass_times"][0] == 2.5 and np.isnan(row["pass_times"][1])
    assert row["cbf_failures"] == 2


def test_a_pass_is_kept_while_its_corridor_stays_open_and_nearly_feasible(track, data):
    """``StrategyParams.keep_pass``: the candidate tracked at the last step is tracked again
    while it is the same corridor around the same cars, open, with at most ``commit_slack``
    of slack; a closed corridor, more slack, another corridor, no candidate tracked before
    or the rule off (variant ``no_keep_pass``) do not keep it."""
    from racepaper.planning.results import Candidate, PlannerResult
    racer = make_racer(track, data)
    racer.reset()

    def result(key=(0, None), open_=True, slack=0.05):
        c = Candidate(region=1, lo=-0.8, hi=-0.6, above=0, below=None, feasible_width=True,
                      control_points=np.zeros((4, 2)), s_end=0.0, ey_mid=-0.7,
                      k=np.zeros(0), t=np.zeros(0), s=np.zeros(0), key=key, success=True,
                      max_slack=slack)
        c.open = open_
        return PlannerResult(success=True, status="no feasible region", candidates=[c],
                             selected=0, region=1)

    assert not racer._keeps_pass(result())              # nothing tracked before
    racer._pass_key = (0, None)
    assert racer._keeps_pass(result())
    assert racer._keeps_pass(result(slack=racer.commit_slack))
    assert not racer._keeps_pass(result(slack=racer.commit_slack + 0.01))
    assert not racer._keeps_pass(result(open_=False))
    assert not racer._keeps_pass(result(key=(None, 0)))
    off = make_racer(track, data, variant="no_keep_pass")
    off._pass_key = (0, None)
    assert not off.keep_pass and not off._keeps_pass(result())


def test_the_barrier_the_sqp_evaluated_at_its_solution_is_the_one_reported(track, monkeypatch):
    """The condensed SQP hands back the barrier it evaluated at its solution (its stopping
    rule), and MPCCBF.solve reports that instead of evaluating it again: the same ``h`` and
    violation bit for bit as the evaluation along the returned prediction (here the SQP's
    value withheld)."""
    from racepaper.controllers.mpc_cbf_condensed import CondensedSQPBackend
    s0 = 12.3
    xr = np.zeros((13, 6))
    xr[:, 0], xr[:, 4], xr[:, 5] = 2.0, s0 + 0.2 * np.arange(13), 0.2    # a move across
    cases = [(np.array([1.6, 0.0, 0.0, 0.0, s0, 0.0]), np.array([[s0 + d, ey, 1.0]]))
             for d in (1.3, 2.5, 6.0) for ey in (-0.3, 0.0, 0.2)]
    evaluations = []
    values = MPCCBF._cbf_values

    def counted(self, *a):
        evaluations[-1] += 1
        return values(self, *a)

    monkeypatch.setattr(MPCCBF, "_cbf_values", counted)
    runs = []
    for withheld in (False, True):
        ctrl = MPCCBF(track, MPCCBFParams())
        if withheld:
            holds = CondensedSQPBackend._barrier_holds
            monkeypatch.setattr(CondensedSQPBackend, "_barrier_holds",
                                lambda self, *a: (holds(self, *a)[0], None))
        evaluations.append(0)
        runs.append([ctrl.solve(x, xr, None, o) for x, o in cases])
    for a, b in zip(*runs):
        assert a.success and b.success and a.nit == b.nit
        assert a.h.tobytes() == b.h.tobytes() and a.x.tobytes() == b.x.tobytes()
        assert a.constraint_violation == b.constraint_violation
    assert evaluations[0] < evaluations[1]          # some solves reported the SQP's own


def _numpy_barrier_rows(ctrl, Xp, Wb, ods, oey, oc, on, grow, X0p, Ss, Se):
    """The condensed SQP's barrier rows as numpy computed them before barrier_rows (the
    oracle of the compiled form): coefficients on the inputs, on omega, lower bounds."""
    g1s, g1e, g0s, g0e, gw, gval = ctrl._barrier_lin(Xp, Wb, ods, oey, oc, on, grow)
    N, M = Wb.shape
    cu = g1s[:, :, None] * Ss[:, None, :] + g1e[:, :, None] * Se[:, None, :]
    cu[1:] += g0s[1:, :, None] * Ss[:-1, None, :] + g0e[1:, :, None] * Se[:-1, None, :]
    D = Xp - X0p
    lo = (g1s * D[1:, 4:5] + g1e * D[1:, 5:6] + g0s * D[:-1, 4:5] + g0e * D[:-1, 5:6]
          + gw * Wb - gval).ravel()
    return cu.reshape(N * M, -1), gw.ravel(), lo


@pytest.mark.parametrize("barrier", ["ellipse", "footprint"])
def test_the_compiled_barrier_rows_are_the_numpy_rows_bit_for_bit(track, barrier):
    """BarrierRows (one compiled function per problem size) against the numpy rows: every
    coefficient, omega entry, scaled omega entry and bound the same bits, with constant and
    heading-dependent shapes, grown barriers, metric factors and switched-off opponents."""
    from racepaper.controllers.barrier_rows import BarrierRows
    ctrl = MPCCBF(track, MPCCBFParams(barrier=barrier, max_opponents=3))
    N = ctrl.N
    rng = np.random.default_rng(31)
    switched_off = 0
    for M in (1, 3):
        rows = BarrierRows(N, M)
        for trial in range(25):
            Xp = np.column_stack([rng.uniform(0.5, 4, N + 1), rng.normal(0, .2, N + 1),
                                  rng.normal(0, .5, N + 1), rng.uniform(-.6, .6, N + 1),
                                  np.cumsum(rng.uniform(0, .4, N + 1)),
                                  rng.uniform(-.8, .8, N + 1)])
            X0p = Xp + rng.normal(0, 0.05, Xp.shape)
            X0p[0] = Xp[0]
            Wb = rng.uniform(0, 1, (N, M))
            ods = rng.uniform(-3, 3, (M, N + 1))
            oey = rng.uniform(-.8, .8, (M, N + 1))
            oc = rng.uniform(0.7, 1.3, (M, N + 1)) if trial % 2 else np.ones((M, N + 1))
            on = rng.uniform(size=M) > (0.3 if trial % 3 == 0 else -1.0)
            grow = None
            if trial % 4 == 1:
                g = rng.uniform(0, .1, (M, N + 1))
                grow = (g, 0.5 * g)
            Ss, Se = rng.normal(size=(N, 2 * N)), rng.normal(size=(N, 2 * N))
            d_w = rng.uniform(0.5, 2, N * M)
            ctrl._set_margin(rng.uniform(0.05, 0.2))
            cu0, gw0, lo0 = _numpy_barrier_rows(ctrl, Xp, Wb, ods, oey, oc, on, grow, X0p,
                                                Ss, Se)
            rows.set_step(ods, oey, oc, X0p, Ss, Se, on, d_w, ctrl.params.gamma)
            rho2, r2 = ctrl._barrier_shape(Xp[:, 3], grow)
            cu, gw, gwd, lo = rows.rows(Xp, Wb, rho2, r2)
            assert cu.tobytes() == cu0.tobytes()
            assert gw.tobytes() == gw0.tobytes() and lo.tobytes() == lo0.tobytes()
            assert gwd.tobytes() == (gw0 / d_w).tobytes()
            live = np.repeat(on[None, :], N, axis=0).ravel()
            assert not cu[~live].any() and not gw[~live].any()     # switched off: zeros
            switched_off += int((~live).any())
    assert switched_off >= 5                        # the draws switch some cars off
