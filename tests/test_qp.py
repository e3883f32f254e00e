"""The QP layers: DenseQP (DAQP) against SparseQP (OSQP) and KKT conditions, failures, resets."""

import numpy as np
import pytest
import scipy.sparse as sp

from racepaper.qp import DenseQP, SparseQP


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


def kkt_residual(P, q, A, lo, hi, z):
    """Largest primal violation and the distance of -(P z + q) from the normal cone (by
    non-negative least squares over the active rows)."""
    from scipy.optimize import nnls
    r = A @ z
    viol = max(0.0, np.max(r - hi), np.max(lo - r))
    act_hi = np.flatnonzero(np.abs(r - hi) < 1e-7)
    act_lo = np.flatnonzero(np.abs(r - lo) < 1e-7)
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


def test_dense_qp_rejects_bad_input():
    with pytest.raises(ValueError, match="P must be"):
        DenseQP(np.eye(3), np.zeros(3), np.ones((2, 2)), np.zeros(2), np.ones(2))
    qp = DenseQP(np.eye(2), np.zeros(2), np.eye(2), -np.ones(2), np.ones(2))
    z, info = qp.solve(q=np.array([np.nan, 0.0]))
    assert z is None and info["status"] == "non-finite data"
    z, info = qp.solve(q=np.array([3.0, 0.0]))                # the instance still works
    np.testing.assert_allclose(z, [-1.0, 0.0], atol=1e-12)
