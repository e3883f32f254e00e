"""Physical checks of the one vehicle model and of the simulator built on it."""

import numpy as np
import pytest

from racepaper.dynamics import VehicleModel, frenet_rhs, lateral_rate
from racepaper.params import Config, NoiseParams
from racepaper.sim import Simulator

NOISE_OFF = Config(noise=NoiseParams(enabled=False))


def test_straight_line_acceleration_is_analytic(tracks, model):
    # ellipse starts with a 3 m straight: a = 0.5 m/s^2 for 1 s from 1 m/s stays on it
    sim = Simulator(tracks["ellipse"], NOISE_OFF, model=model)
    xg = sim.initial_state(vx=1.0)
    for _ in range(10):
        xg = sim.step(xg, [0.5, 0.0])
    assert xg[0] == pytest.approx(1.5, abs=1e-9)
    # Euler at 1 ms: s error a h T / 2 = 2.5e-4 m
    assert xg[4] == pytest.approx(1.0 + 0.5 * 0.5, abs=5e-4)
    assert xg[6] == pytest.approx(xg[4], abs=1e-9)   # X == s on the first straight
    np.testing.assert_allclose(xg[[1, 2, 3, 5, 7, 8]], 0.0, atol=1e-12)


def test_zero_steer_keeps_lateral_states_zero(tracks, model):
    sim = Simulator(tracks["ellipse"], NOISE_OFF, model=model)
    xg = sim.initial_state(vx=2.0)
    for _ in range(10):
        xg = sim.step(xg, [-0.3, 0.0])
        assert abs(xg[1]) < 1e-12 and abs(xg[2]) < 1e-12


def test_steady_state_cornering_matches_linear_tire_limit(model):
    # equal axles and equal tires: neutral steer, so the linear-tire yaw rate is v delta / (lf + lr)
    v, delta = 1.0, 0.03
    x = np.array([v, 0, 0, 0, 0, 0.0])
    wz = []
    for _ in range(100):                       # 10 s, speed held by a P loop on a
        a = np.clip(5.0 * (v - x[0]), -1, 1)
        x = model.discrete(x, [a, delta], 0.0)
        wz.append(x[2])
    wz = np.array(wz[-20:])
    assert np.ptp(wz) < 1e-4                  # constant yaw rate
    r_lin = x[0] * delta / (model.vehicle.lf + model.vehicle.lr)
    assert wz.mean() == pytest.approx(r_lin, rel=0.02)


def test_linearization_matches_finite_differences(model):
    x = np.array([1.5, 0.05, 0.3, 0.1, 2.0, 0.2])
    u = np.array([0.3, 0.1])
    lin = model.linearize(x, u, 0.5)
    eps = 1e-6
    for j in range(6):
        dx = np.zeros(6)
        dx[j] = eps
        fd = (model.discrete(x + dx, u, 0.5) - model.discrete(x - dx, u, 0.5)) / (2 * eps)
        np.testing.assert_allclose(lin.A[:, j], fd, atol=1e-6)
    np.testing.assert_allclose(lin.A @ x + lin.B @ u + lin.C, model.discrete(x, u, 0.5), atol=1e-12)
    # the vectorised form gives the same matrices
    lin3 = model.linearize(np.tile(x, (3, 1)), np.tile(u, (3, 1)), [0.5, 0.5, 0.5])
    np.testing.assert_allclose(lin3.A[1], lin.A, atol=1e-12)
    np.testing.assert_allclose(lin3.C[2], lin.C, atol=1e-12)


def test_track_linearization_predicts_the_simulator_across_a_segment_boundary(tracks, model):
    """The optimizers' model with kappa(s) inside the sub-steps is the simulator's step (to
    round-off); the curvature frozen at the step's start is off by ~0.1 rad in e_psi there."""
    track = tracks["l_shape"]
    s_entry = float(track.s_start[1])          # straight -> 180 deg arc
    x = np.array([[3.0, -0.3, 1.0, 0.1, s_entry - 0.15, 0.2],
                  [2.0, 0.0, 0.0, 0.0, 5.0, 0.0]])
    u = np.array([[1.0, 0.1], [0.5, -0.05]])
    step = model.sim_step_function(track)
    x_next = np.array([np.asarray(step(np.r_[xi, 0.0, 0.0, 0.0], ui)).ravel()[:6]
                       for xi, ui in zip(x, u)])
    lin = model.linearize_on_track(track, x, u)
    pred = np.einsum("nij,nj->ni", lin.A, x) + np.einsum("nij,nj->ni", lin.B, u) + lin.C
    np.testing.assert_allclose(pred, x_next, atol=1e-9)
    frozen = model.linearize(x, u, track.curvature(x[:, 4]))
    pred_f = np.einsum("nij,nj->ni", frozen.A, x) + np.einsum("nij,nj->ni", frozen.B, u) + frozen.C
    assert abs(pred_f[0, 3] - x_next[0, 3]) > 0.05          # e_psi at the boundary
    np.testing.assert_allclose(pred_f[1], x_next[1], atol=1e-9)   # same inside a segment
    # away from a boundary the Jacobians are those of the frozen-curvature model
    np.testing.assert_allclose(lin.A[1], frozen.A[1], atol=1e-9)


@pytest.mark.parametrize("name", ["l_shape", "m_shape", "goggle", "ellipse"])
def test_boundary_aware_derivatives_predict_moving_the_crossing(tracks, model, name):
    """With ``boundary_width`` the derivatives see that shifting ``s`` (or any state) moves the
    crossing of a curvature jump inside the step; the plain ones do not.  Checked against the
    simulator's step for finite shifts at every boundary with a jump; the value at the point
    and the derivatives away from boundaries are unchanged."""
    track = tracks[name]
    step = model.sim_step_function(track)

    def sim(x, u):
        return np.asarray(step(np.r_[x, 0.0, 0.0, 0.0], u)).ravel()[:6]

    jumps = [b for b, dk in zip(track.s_start[1:], np.diff(track.curvatures)) if dk != 0.0]
    assert jumps
    u = np.array([0.5, 0.1])
    x = np.array([[2.5, -0.2, 0.8, 0.1, b - 0.12, 0.3] for b in jumps])
    U = np.tile(u, (len(jumps), 1))
    plain = model.linearize_on_track(track, x, U)
    aware = model.linearize_on_track(track, x, U, boundary_width=0.005)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", aware.A, x)
                               + np.einsum("nij,nj->ni", aware.B, U) + aware.C,
                               np.array([sim(xi, u) for xi in x]), atol=1e-9)
    err_plain, err_aware = [], []
    for k, xk in enumerate(x):
        for j, h in [(4, 0.03), (0, 0.1), (5, 0.03), (3, 0.03)]:
            dx = np.zeros(6)
            dx[j] = h
            true = sim(xk + dx, u) - sim(xk, u)
            err_plain.append(np.abs(plain.A[k] @ dx - true)[3:].max())
            err_aware.append(np.abs(aware.A[k] @ dx - true)[3:].max())
    err_plain, err_aware = np.array(err_plain), np.array(err_aware)
    # the plain derivatives are off by ~ the jump times the shift; the aware ones by its square
    assert np.median(err_plain) > 5 * np.median(err_aware), (err_plain, err_aware)
    assert err_aware.max() < 0.15 * err_plain.max()
    # inside a segment (no jump within reach of the step) both are the exact derivatives
    mid = [0.5 * (a + b) for a, b in zip(track.s_start[:-1], track.s_start[1:]) if b - a > 2.0]
    xm = np.array([[2.0, 0.1, -0.3, 0.05, s_mid, -0.2] for s_mid in mid])
    Um = np.tile(u, (len(mid), 1))
    np.testing.assert_allclose(model.linearize_on_track(track, xm, Um, boundary_width=0.005).A,
                               model.linearize_on_track(track, xm, Um).A, atol=1e-6)


def test_threaded_linearization_is_bit_identical(tracks):
    """The N points of linearize_on_track on 2 threads give exactly the 1-thread result."""
    track = tracks["m_shape"]
    rng = np.random.default_rng(5)
    x = np.column_stack([rng.uniform(0.5, 4.0, 12), rng.normal(0, 0.3, 12), rng.normal(0, 1, 12),
                         rng.normal(0, 0.3, 12), rng.uniform(0, track.lap_length, 12),
                         rng.uniform(-0.8, 0.8, 12)])
    u = np.column_stack([rng.uniform(-1, 1, 12), rng.uniform(-0.5, 0.5, 12)])
    one, two = VehicleModel(threads=1), VehicleModel(threads=2)
    for width in (None, 0.005):
        a = one.linearize_on_track(track, x, u, boundary_width=width)
        b = two.linearize_on_track(track, x, u, boundary_width=width)
        for m1, m2 in ((a.A, b.A), (a.B, b.B), (a.C, b.C)):
            assert np.array_equal(m1, m2)
    with pytest.raises(ValueError, match="threads"):
        VehicleModel(threads=0)


def _linearizations(track, width, n, **reference):
    """The compiled track linearization over ``n`` points built with the ``reference``
    options and as built by default."""
    from racepaper.codegen import BufferedFunction, compiled
    model = VehicleModel()
    return tuple(BufferedFunction(compiled(model._sensitivity_step(track, width, **kw)).map(n))
                 for kw in (reference, {}))


def _states_across_boundaries(rng, n):
    """``n`` random states (``s`` over more than a lap, both sides of segment boundaries,
    standstill included) and inputs."""
    x = np.column_stack([rng.uniform(0.0, 5.5, n), rng.uniform(-0.5, 0.5, n),
                         rng.uniform(-2, 2, n), rng.uniform(-0.6, 0.6, n),
                         rng.uniform(-5, 60, n), rng.uniform(-0.9, 0.9, n)])
    u = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-0.5, 0.5, n)])
    return x, u


@pytest.mark.parametrize("width", [None, 0.005])
def test_structured_sensitivities_are_the_dense_ones_bit_for_bit(tracks, width):
    """The linearization carries only the entries of J_x, J_u that can be nonzero: the same
    x+, A and B as the dense sensitivity matrices, every bit, over random states on both
    sides of segment boundaries; the pattern is the fixed point of the products."""
    n = 12
    dense, fast = _linearizations(tracks["m_shape_icra2022"], width, n, structured=False)
    rng = np.random.default_rng(14)
    for _ in range(40):
        x, u = _states_across_boundaries(rng, n)
        for a, b in zip(dense(x.T, u.T), fast(x.T, u.T)):
            assert a.tobytes() == b.tobytes()
    # the pattern: dense f_x fills J_x; f_x with the speeds' rows blind to e_psi, s, e_y
    # (the bicycle's) leaves that 3 x 3 block of J_x zero
    import casadi as ca

    from racepaper.dynamics import _sensitivity_pattern
    sx, _ = _sensitivity_pattern(ca.Sparsity.dense(6, 6), ca.Sparsity.dense(6, 2))
    assert sx.nnz() == 36
    block = ca.DM.zeros(6, 6)
    block[:3, :3] = 1
    block[3:, :] = 1
    sx, su = _sensitivity_pattern(ca.sparsify(block).sparsity(), ca.Sparsity.dense(6, 2))
    assert sx.nnz() == 27 and su.nnz() == 12


@pytest.mark.parametrize("width", [None, 0.005])
def test_steering_trig_taken_once_per_period_is_the_same_numbers(tracks, width):
    """The sub-steps read sin and cos of the held steering angle instead of computing them
    (_steering_trig_hoisted): compiled, the linearization's x+, A, B and the simulator's step
    are the plain form's, every bit, and the sub-step has no sin or cos of the angle left."""
    import casadi as ca

    from racepaper.codegen import compiled
    from racepaper.dynamics import _curvature_expr, _steering_trig_hoisted
    track = tracks["l_shape"]
    model = VehicleModel()
    n = 12
    plain, hoisted = _linearizations(track, width, n, hoist_trig=False)
    kappa = (lambda s: _curvature_expr(s, track))
    step_plain = compiled(model._euler_step(kappa, hoist_trig=False))
    step = compiled(model._euler_step(kappa))
    rng = np.random.default_rng(21)
    for _ in range(30):
        x, u = _states_across_boundaries(rng, n)
        for a, b in zip(plain(x.T, u.T), hoisted(x.T, u.T)):
            assert a.tobytes() == b.tobytes()
        xg = np.concatenate([x[0], rng.uniform(-3, 3, 3)])
        assert np.asarray(step_plain(xg, u[0])).tobytes() == np.asarray(step(xg, u[0])).tobytes()
    # the rewritten sub-step: no sin or cos applied to its steering input, the rest kept
    xs, us = ca.SX.sym("x", 2), ca.SX.sym("u", 2)
    one = ca.Function("one", [xs, us], [ca.vertcat(ca.sin(us[1]) * xs[0] + ca.cos(us[1]),
                                                   ca.sin(xs[1]) * us[0])])
    two = _steering_trig_hoisted(one)
    ops = [two.instruction_id(k) for k in range(two.n_instructions())]
    assert ops.count(ca.OP_SIN) == 1 and ops.count(ca.OP_COS) == 0     # sin(x_1) stays
    assert np.asarray(two([0.3, 0.7], [2.0, 0.4, 0.25, -0.5])).ravel().tolist() == \
        [0.25 * 0.3 - 0.5, np.sin(0.7) * 2.0]


@pytest.mark.parametrize("name", ["l_shape", "m_shape", "goggle", "ellipse"])
def test_frenet_and_global_pose_stay_consistent_over_a_lap(tracks, model, name):
    from racepaper.controllers.tracking import TrackingMPC
    from racepaper.params import TrackingMPCParams
    from racepaper.sim import run_closed_loop

    track = tracks[name]
    sim = Simulator(track, NOISE_OFF, model=model)
    res = run_closed_loop(sim, TrackingMPC(track, TrackingMPCParams(v_target=1.5), model=model),
                          np.zeros(6), n_laps=1)
    assert res.status == "ok", res.message
    ego = res.ego
    X, Y, psi_c = track.to_global(ego["s"].to_numpy(), ego["ey"].to_numpy())
    drift = np.hypot(X - ego["X"], Y - ego["Y"])
    assert drift.max() < 0.05
    dpsi = np.angle(np.exp(1j * (psi_c + ego["epsi"] - ego["psi"])))
    assert np.abs(dpsi).max() < 0.02


def test_noise_is_seeded_and_bounded(tracks, model):
    track = tracks["ellipse"]
    runs = []
    for seed in (7, 7, 8):
        sim = Simulator(track, Config(), rng=np.random.default_rng(seed), model=model)
        xg = sim.initial_state(vx=1.0)
        out = [xg := sim.step(xg, [0.0, 0.0]) for _ in range(5)]
        runs.append(np.array(out))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])
    # noise only touches vx, vy, wz, by at most gain * clip
    sim = Simulator(track, NOISE_OFF, model=model)
    xg = sim.initial_state(vx=1.0)
    clean = np.array([xg := sim.step(xg, [0.0, 0.0]) for _ in range(1)])
    noisy = runs[0][0]
    assert abs(noisy[0] - clean[0, 0]) <= 0.5 * 0.05 + 1e-12
    assert abs(noisy[2] - clean[0, 2]) <= 0.5 * 0.05 + 1e-12


def test_noise_needs_a_generator(tracks):
    with pytest.raises(ValueError, match="rng"):
        Simulator(tracks["l_shape"], Config())


def test_lateral_rate_is_the_e_y_row_of_the_frenet_dynamics():
    """The planner's and the traffic's one-state ``d e_y / dt`` is :func:`frenet_rhs`' last
    row (to rounding), on random states and curvatures (the row does not see the input or
    the curvature)."""
    import casadi as ca
    from racepaper.params import VehicleParams
    x, u, k = ca.SX.sym("x", 6), ca.SX.sym("u", 2), ca.SX.sym("k")
    f = ca.Function("f", [x, u, k], [frenet_rhs(x, u, k, VehicleParams())[5]])
    rng = np.random.default_rng(3)
    for _ in range(200):
        xs = np.array([rng.uniform(0.5, 5.0), rng.uniform(-1.0, 1.0), rng.uniform(-3.0, 3.0),
                       rng.uniform(-1.5, 1.5), rng.uniform(0.0, 20.0), rng.uniform(-0.9, 0.9)])
        us = rng.uniform(-1.0, 1.0, 2)
        assert lateral_rate(xs) == pytest.approx(float(f(xs, us, rng.uniform(-1, 1))),
                                                 rel=1e-14, abs=1e-15)
