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
        # adaptive_rho_interval fixed: OSQP's default (0) picks the interval from the measured
        # setup time, which makes the iterates -- and a campaign's table -- depend on the
        # machine's load (measured: 2.5e-10 differences between identical solves)
        opts = dict(verbose=False, warm_starting=True, polishing=False, eps_abs=1e-5,
                    eps_rel=1e-5, max_iter=4000, adaptive_rho=True, adaptive_rho_interval=25)
        opts.update(settings)
        self._setup = (self.P, np.asarray(q, float).copy(), self.A.copy(),
                       np.asarray(l, float).copy(), np.asarray(u, float).copy(), opts)
        self.reset()

    def reset(self) -> None:
        """Cold start: set the solver up again from the construction data, so the next solves
        are bit-for-bit those of a new instance (a campaign case must not depend on what was
        solved before; zeroing the warm start alone leaves round-off differences)."""
        P, q, A, l, u, opts = self._setup
        self._solver = osqp.OSQP()
        # copies: OSQP's update() writes the new values into the arrays it was set up with
        self._solver.setup(P.copy(), q.copy(), A.copy(), l.copy(), u.copy(), **opts)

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
        bad = [k for k, v in upd.items() if k in ("q", "Ax") and not np.all(np.isfinite(v))]
        if bad or any(np.any(np.isnan(v)) for v in upd.values()):
            return None, {"success": False, "status": f"non-finite {', '.join(bad) or 'bounds'}",
                          "solve_time": time.perf_counter() - t0, "nit": 0, "cost": np.nan}
        if upd:
            self._solver.update(**upd)
        res = self._solver.solve(raise_error=False)
        dt = time.perf_counter() - t0
        status = str(res.info.status)
        ok = status in _OK and res.x is not None and np.all(np.isfinite(res.x))
        if not ok and status != "solved inaccurate":
            # never carry a failed state (e.g. a rejected KKT update) into the next solve
            self.reset()
        usable = ok or (accept_inaccurate and status == "solved inaccurate"
                        and res.x is not None and np.all(np.isfinite(res.x)))
        return (res.x.copy() if usable else None), {
            "success": bool(ok), "status": status, "solve_time": dt,
            "nit": int(res.info.iter), "cost": float(res.info.obj_val) if ok else np.nan,
        }
