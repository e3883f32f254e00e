"""The QP layers: DenseQP (DAQP) and InteriorPointQP (PIQP) against SparseQP (OSQP) and KKT conditions, failures, resets."""

import numpy as np
import pytest
import scipy.sparse as sp

from racepaper.qp import DAQPWorkspace, DenseQP, InteriorPointQP, SparseQP


def random_qp(rng, n=12, m_gen=10):
    """A strictly convex QP with bounds on the first n-2 variables and general rows."""
    L = rng.standard_normal((n, n))
    P = L @ L.T + 0.5 * np.eye(n)
    q = rng.standard_normal(n)
    G = rng.standard_normal((m_gen, n))
    A = np.vstack([np.eye(n)[: n - 2], G])          # the last two variables: no bound row
    lo = np.concatenate([np.full(n - 2, -0.3), np.full(m_gen, -1.0)])
    hi = np.concatenate([np.full(n - 2, 0.4), rng.uniform(0.0, 1.0, m_gen)])
    hi[n - 2] = np.inf                               # an infinite bound passes as DAQP's 1e30
    return P, q, A, lo, hi


def kkt_residual(P, q, A, lo, hi, z, active_tol=1e-7):
    """Largest primal violation and the distance of -(P z + q) from the normal cone (by
    non-negative least squares over the rows within ``active_tol`` of a bound)."""
    from scipy.optimize import nnls
    r = A @ z
    viol = max(0.0, np.max(r - hi), np.max(lo - r))
    act_hi = np.flatnonzero(np.abs(r - hi) < active_tol)
    act_lo = np.flatnonzero(np.abs(r - lo) < active_tol)
    M = np.hstack([A[act_hi].T, -A[act_lo].T]) if act_hi.size + act_lo.size else np.zeros((len(z), 0))
    g = -(P @ z + q)
    if M.shape[1] == 0:
        return viol, float(np.linalg.norm(g))
    _, res = nnls(M, g)
    return viol, float(res)


@pytest.mark.parametrize("seed", range(5))
def test_dense_qp_solves_to_the_kkt_conditions_and_agrees_with_osqp(seed):
    rng = np.random.default_rng(seed)
    P, q, A, lo, hi = random_qp(rng)
    dense = DenseQP(P, q, A, lo, hi)
    sparse = SparseQP(sp.csc_matrix(P), q, sp.csc_matrix(A), lo, hi, eps_abs=1e-9,
                      eps_rel=1e-9, polishing=True, max_iter=100000)
    for _ in range(3):                      # re-solved with new vectors (hot start)
        q = rng.standard_normal(len(q))
        z, info = dense.solve(q=q, l=lo, u=hi)
        assert info["success"] and info["status"] == "solved"
        viol, stat = kkt_residual(P, q, A, lo, hi, z)
        assert viol < 1e-9 and stat < 1e-7
        zs, _ = sparse.solve(q=q, l=lo, u=hi)
        np.testing.assert_allclose(z, zs, atol=1e-5)
        assert info["cost"] == pytest.approx(0.5 * z @ P @ z + q @ z, abs=1e-9)


def test_dense_qp_hot_start_and_reset():
    rng = np.random.default_rng(7)
    P, q, A, lo, hi = random_qp(rng, n=20, m_gen=30)
    qp = DenseQP(P, q, A, lo, hi)
    z1, i1 = qp.solve(q=q)
    z2, i2 = qp.solve(q=q)                     # same data: starts at the optimal active set
    np.testing.assert_allclose(z1, z2, atol=1e-12)
    assert i2["nit"] < i1["nit"]
    qp.reset()
    z3, i3 = qp.solve(q=q)                     # after a reset: bit-for-bit a new instance
    assert np.array_equal(z1, z3) and i3["nit"] == i1["nit"]


def test_dense_qp_reports_infeasibility_and_recovers():
    P = np.eye(2)
    A = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    qp = DenseQP(P, np.zeros(2), A, np.array([0.0, 0.0, -np.inf]), np.array([1.0, 1.0, 3.0]))
    z, info = qp.solve(l=np.array([0.0, 0.0, 2.5]))          # x1 + x2 >= 2.5 with x <= 1
    assert z is None and not info["success"] and info["status"] == "primal infeasible"
    z, info = qp.solve(l=np.array([0.0, 0.0, 1.5]), q=np.zeros(2))
    assert info["success"]
    np.testing.assert_allclose(z, [0.75, 0.75], atol=1e-10)


def test_daqp_workspace_reports_a_refused_setup_and_starts_cold_after_it():
    # three equality rows on two variables that contradict each other: DAQP's setup refuses
    # them (exit flag -6) and never sets the model up; the solve must come back failed (the
    # caller's fallback takes over), not raise, and the next solve set up afresh
    H, f = np.eye(2), np.zeros(2)
    A = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    eq = np.full(3, 5, dtype=np.int32)                      # active and immutable: equalities
    ws = DAQPWorkspace(iter_limit=100)
    bad = np.array([1.0, 1.0, 3.0])
    x, info = ws.solve(lambda: (H, f, A, bad, bad.copy(), eq))
    assert x is None and not info["success"] and not ws.is_setup
    assert info["status"] == "setup: initial working set overdetermined"
    good = np.array([1.0, 1.0, 2.0])
    x, info = ws.solve(lambda: (H, f, A, good, good.copy(), eq))
    assert info["success"] and ws.is_setup
    np.testing.assert_allclose(x, [1.0, 1.0], atol=1e-12)


def test_dense_qp_rejects_bad_input():
    with pytest.raises(ValueError, match="P must be"):
        DenseQP(np.eye(3), np.zeros(3), np.ones((2, 2)), np.zeros(2), np.ones(2))
    qp = DenseQP(np.eye(2), np.zeros(2), np.eye(2), -np.ones(2), np.ones(2))
    z, info = qp.solve(q=np.array([np.nan, 0.0]))
    assert z is None and info["status"] == "non-finite data"
    z, info = qp.solve(q=np.array([3.0, 0.0]))                # the instance still works
    np.testing.assert_allclose(z, [-1.0, 0.0], atol=1e-12)


def qp_with_equalities(rng, n=14, m_gen=8, m_eq=3):
    """random_qp plus equality rows and a positive-semidefinite block (two variables without
    curvature, as the LMPC's safe-set multipliers), the rows in a mixed order."""
    P, q, A, lo, hi = random_qp(rng, n=n, m_gen=m_gen)
    P[:2, :] = 0.0
    P[:, :2] = 0.0
    E = rng.standard_normal((m_eq, n))
    z_feas = rng.uniform(-0.2, 0.2, n)                 # inside the bounds: the QP is feasible
    b = E @ z_feas
    hi[n - 2 + np.flatnonzero(A[n - 2:] @ z_feas > hi[n - 2:])] = np.inf
    A = np.vstack([E[:1], A, E[1:]])
    lo = np.concatenate([b[:1], lo, b[1:]])
    hi = np.concatenate([b[:1], hi, b[1:]])
    return P, q, A, lo, hi


@pytest.mark.parametrize("seed", range(5))
def test_interior_point_qp_solves_to_the_kkt_conditions_with_new_matrix_values(seed):
    rng = np.random.default_rng(seed)
    P, q, A, lo, hi = qp_with_equalities(rng)
    qp = InteriorPointQP(sp.csc_matrix(P), q, sp.csc_matrix(A), lo, hi, eps_abs=1e-9)
    Acsc = sp.csc_matrix(A)
    Acsc.sort_indices()
    unit = np.isin(Acsc.data, [1.0])
    for _ in range(3):
        q = rng.standard_normal(len(q))
        Ax = Acsc.data.copy()
        Ax[~unit] *= rng.uniform(0.8, 1.2, (~unit).sum())       # new values, same pattern
        An = Acsc.copy()
        An.data = Ax
        Ad = An.toarray()
        b = Ad[[0, -2, -1]] @ rng.uniform(-0.2, 0.2, len(q))
        lo[[0, -2, -1]] = hi[[0, -2, -1]] = b
        z, info = qp.solve(q=q, l=lo, u=hi, Ax=Ax)
        assert info["success"] and info["status"] == "solved", info
        # an interior point ends within about the tolerance of its active bounds
        viol, stat = kkt_residual(P, q, Ad, lo, hi, z, active_tol=1e-6)
        assert viol < 1e-7 and stat < 1e-6
        assert info["cost"] == pytest.approx(0.5 * z @ P @ z + q @ z, abs=1e-6)
        ref = SparseQP(sp.csc_matrix(P), q, An, lo, hi, eps_abs=1e-10, eps_rel=1e-10,
                       polishing=True, max_iter=200000)
        zs, _ = ref.solve()
        assert 0.5 * zs @ P @ zs + q @ zs == pytest.approx(info["cost"], abs=1e-5)


def test_interior_point_qp_resets_to_a_new_instance():
    rng = np.random.default_rng(3)
    P, q, A, lo, hi = qp_with_equalities(rng)
    q2 = rng.standard_normal(len(q))
    qp = InteriorPointQP(sp.csc_matrix(P), q, sp.csc_matrix(A), lo, hi)
    first = [qp.solve(q=v) for v in (q, q2, q)]
    np.testing.assert_allclose(first[2][0], first[0][0], atol=1e-12)   # no warm start
    qp.reset()
    again = [qp.solve(q=v) for v in (q, q2, q)]
    fresh = InteriorPointQP(sp.csc_matrix(P), q, sp.csc_matrix(A), lo, hi)
    other = [fresh.solve(q=v) for v in (q, q2, q)]
    for (z1, i1), (z2, i2), (z3, _) in zip(first, again, other):
        assert np.array_equal(z1, z2) and np.array_equal(z1, z3) and i1["nit"] == i2["nit"]


def test_interior_point_qp_reports_infeasibility_bad_data_and_recovers():
    A = sp.csc_matrix(np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]))
    qp = InteriorPointQP(sp.eye(2, format="csc"), np.zeros(2), A,
                         np.array([0.0, 0.0, -np.inf]), np.array([1.0, 1.0, 3.0]))
    z, info = qp.solve(l=np.array([0.0, 0.0, 2.5]))          # x1 + x2 >= 2.5 with x <= 1
    assert z is None and not info["success"] and info["status"] == "primal infeasible"
    z, info = qp.solve(q=np.array([np.nan, 0.0]))
    assert z is None and info["status"] == "non-finite q"
    z, info = qp.solve(l=np.array([0.0, 0.0, 1.5]), q=np.zeros(2))
    assert info["success"]
    np.testing.assert_allclose(z, [0.75, 0.75], atol=1e-6)


def test_interior_point_qp_refuses_a_changed_row_kind():
    A = sp.csc_matrix(np.array([[1.0, 1.0], [1.0, 0.0], [1.0, -1.0]]))
    lo, hi = np.array([1.0, 0.0, -1.0]), np.array([1.0, 2.0, 1.0])
    qp = InteriorPointQP(sp.eye(2, format="csc"), np.zeros(2), A, lo, hi)
    with pytest.raises(ValueError, match=r"rows \[0\] were equalities"):
        qp.solve(u=np.array([1.5, 2.0, 1.0]))
    Ax = A.data.copy()
    Ax[1] = 2.0                             # the simple bound's entry (row 1, column 0)
    with pytest.raises(ValueError, match="simple-bound row"):
        qp.solve(Ax=Ax)
    z, info = qp.solve()                    # the refused data changed nothing
    assert info["success"]
    np.testing.assert_allclose(z, [0.5, 0.5], atol=1e-6)
    with pytest.raises(ValueError, match="l and u must have 3 entries"):
        InteriorPointQP(sp.eye(2, format="csc"), np.zeros(2), A, lo[:2], hi)


def test_dense_qp_without_rows_is_unconstrained():
    """No constraint rows at all: every variable free, the minimizer of the cost."""
    qp = DenseQP(np.diag([1.0, 4.0]), np.zeros(2), np.zeros((0, 2)), np.zeros(0), np.zeros(0))
    z, info = qp.solve(q=np.array([1.0, -2.0]))
    assert info["success"]
    np.testing.assert_allclose(z, [-1.0, 0.5], atol=1e-12)
