"""A sparse QP built once and re-solved with new vectors: a thin layer over OSQP.

``min 1/2 z' P z + q' z  s.t.  l <= A z <= u``.  The sparsity of ``P`` and ``A`` is fixed at
construction; each solve may change ``q``, ``l``, ``u`` and the *values* of ``A`` (same pattern).
OSQP is used directly because it is the fastest of the options measured here for our small QPs
(DESIGN.md section 2: 0.26 ms for an N = 10 tracking QP, against 1.4 ms through CasADi).
"""

from __future__ import annotations

import time

import numpy as np
import osqp
import scipy.sparse as sp

__all__ = ["SparseQP"]

_OK = {"solved"}


class SparseQP:
    """OSQP problem with fixed sparsity, warm-started from its previous solution.

    Parameters
    ----------
    P : scipy.sparse matrix
        Upper-triangular part is used; fixed.
    q, l, u : numpy.ndarray
        Initial vectors.
    A : scipy.sparse matrix
        Constraint matrix; its pattern is fixed, its values may be updated via ``Ax``.
    **settings
        OSQP settings (``eps_abs``, ``eps_rel``, ``max_iter``, ...).
    """

    def __init__(self, P, q, A, l, u, **settings):
        self.P = sp.triu(sp.csc_matrix(P), format="csc")
        self.A = sp.csc_matrix(A)
        self.A.sort_indices()
        self.n, self.m = self.P.shape[0], self.A.shape[0]
        opts = dict(verbose=False, warm_starting=True, polishing=False, eps_abs=1e-5,
                    eps_rel=1e-5, max_iter=4000, adaptive_rho=True)
        opts.update(settings)
        self._solver = osqp.OSQP()
        self._solver.setup(self.P, np.asarray(q, float), self.A, np.asarray(l, float),
                           np.asarray(u, float), **opts)

    def solve(self, q=None, l=None, u=None, Ax=None, accept_inaccurate: bool = False):
        """Update the given vectors and solve.

        With ``accept_inaccurate``, OSQP's ``solved inaccurate`` also returns its iterate (and
        ``success`` stays False): an SQP may continue from it.

        Returns
        -------
        z : numpy.ndarray or None
            Primal solution (None when the solver did not report ``solved``).
        info : dict
            ``success, status, solve_time, nit, cost``.
        """
        upd = {}
        if q is not None:
            upd["q"] = np.asarray(q, float)
        if l is not None:
            upd["l"] = np.asarray(l, float)
        if u is not None:
            upd["u"] = np.asarray(u, float)
        if Ax is not None:
            upd["Ax"] = np.asarray(Ax, float)
        t0 = time.perf_counter()
        if upd:
            self._solver.update(**upd)
        res = self._solver.solve(raise_error=False)
        dt = time.perf_counter() - t0
        status = str(res.info.status)
        ok = status in _OK and res.x is not None and np.all(np.isfinite(res.x))
        usable = ok or (accept_inaccurate and status == "solved inaccurate"
                        and res.x is not None and np.all(np.isfinite(res.x)))
        return (res.x.copy() if usable else None), {
            "success": bool(ok), "status": status, "solve_time": dt,
            "nit": int(res.info.iter), "cost": float(res.info.obj_val) if ok else np.nan,
        }
