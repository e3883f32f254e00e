"""QPs built once and re-solved with new vectors: thin layers over OSQP, PIQP and DAQP.

``min 1/2 z' P z + q' z  s.t.  l <= A z <= u``.

* :class:`SparseQP` (OSQP, ADMM): the sparsity of ``P`` and ``A`` is fixed at construction;
  each solve may change ``q``, ``l``, ``u`` and the *values* of ``A`` (same pattern).  OSQP is
  used directly because it is the fastest of the options measured here for our sparse QPs
  (measured here: 0.26 ms for an N = 10 tracking QP, against 1.4 ms through CasADi).
* :class:`InteriorPointQP` (PIQP, a proximal interior-point method): the same interface as
  :class:`SparseQP` (fixed sparsity, new ``q``, ``l``, ``u`` and ``A`` values each solve).  Its
  iteration count hardly depends on the data (a median 12 on the LMPC's QPs), where ADMM needs
  hundreds on a QP whose safe-set multipliers have (almost) no curvature: measured on 358
  recorded LMPC QPs, 0.45 ms median (p90 0.51) against OSQP's 1.49 (p90 4.37), and exact to
  1e-6 instead of OSQP's 1e-3.
* :class:`DenseQP` (DAQP, a dual active-set method): ``P`` and ``A`` are constant, each solve
  changes ``q``, ``l``, ``u`` and starts from the previous solve's active set (a hot start).
  For the planner's small dense (condensed) QPs it is exact (no ADMM tolerance) and 2-4x
  faster than OSQP (measured on recorded planner QPs: 0.12 against 0.45 ms with one
  opponent, 0.30 against 0.91 ms with three).
* :class:`DAQPWorkspace`: the hot-started DAQP workspace under :class:`DenseQP` and under the
  condensed forms whose rows change every solve (the LMPC's,
  :mod:`racepaper.controllers.lmpc_condensed`, and the MPC-DCBF's SQP,
  :mod:`racepaper.controllers.mpc_cbf_condensed`).
"""

from __future__ import annotations

import importlib
import time

import numpy as np
import daqp
import osqp

# PIQP's portable build, not the AVX2/AVX-512 one ``import piqp`` picks for the CPU: the same
# numbers on every x86-64 machine (a vectorized build rounds differently), and no AVX-512
# clock throttling of the other campaign worker; measured on the recorded LMPC QPs, the
# builds take the same time (0.47-0.77 ms medians each, machine noise).
piqp = importlib.import_module("piqp.piqp_python")
import scipy.sparse as sp

__all__ = ["SparseQP", "InteriorPointQP", "DenseQP", "DAQPWorkspace"]

_OK = {"solved"}


def _updates(t0: float, **vectors):
    """The given vectors as float arrays, and the failed-solve info when one is not usable
    (``q`` or ``Ax`` not finite, a bound NaN; infinite bounds are allowed), else None."""
    upd = {k: np.asarray(v, float) for k, v in vectors.items() if v is not None}
    bad = [k for k, v in upd.items() if k in ("q", "Ax") and not np.isfinite(v).all()]
    if bad or any(np.isnan(v).any() for v in upd.values()):
        return upd, {"success": False, "status": f"non-finite {', '.join(bad) or 'bounds'}",
                     "solve_time": time.perf_counter() - t0, "nit": 0, "cost": np.nan}
    return upd, None


def _as_slice(rows: np.ndarray):
    """``rows`` (sorted indices) as a slice when they are consecutive, else themselves."""
    if rows.size and rows[-1] - rows[0] + 1 == rows.size:
        return slice(int(rows[0]), int(rows[-1]) + 1)
    return rows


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
        t0 = time.perf_counter()
        upd, refused = _updates(t0, q=q, l=l, u=u, Ax=Ax)
        if refused is not None:
            return None, refused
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


class InteriorPointQP:
    """PIQP problem with fixed sparsity; the same interface as :class:`SparseQP`.

    PIQP takes equalities ``A_eq z = b``, general rows ``h_l <= G z <= h_u`` and simple bounds
    ``z_l <= z <= z_u`` apart; the rows of ``l <= A z <= u`` are sorted into these once, from
    the construction data: rows with ``l == u`` are equalities, rows of the pattern with a single
    entry equal to 1 (on distinct variables) are simple bounds, the others general rows.  Each
    solve checks that the sorting still holds (a row that stops being an equality, a changed
    unit entry: ``ValueError``).  Infinite bounds are allowed.  An interior-point method has no
    warm start: every solve starts from PIQP's own initial point (the preconditioner is
    recomputed from each solve's data).  Re-solving through PIQP's ``update`` (half the time of
    a new setup) leaves differences of ~1e-16 that depend on the solves before; after
    :meth:`reset` a sequence of solves is bit-for-bit that of a new instance.

    Parameters
    ----------
    P : scipy.sparse matrix
        Upper-triangular part is used; fixed.
    q, l, u : numpy.ndarray
        Initial vectors.
    A : scipy.sparse matrix
        Constraint matrix; its pattern is fixed, its values may be updated via ``Ax`` (in the
        order of ``A``'s CSC data with sorted indices, as for :class:`SparseQP`).
    **settings
        PIQP settings (``eps_abs``, ``eps_rel``, ``max_iter``, ...), see
        https://predict-epfl.github.io/piqp/interfaces/settings.
    """

    def __init__(self, P, q, A, l, u, **settings):
        self.P = sp.triu(sp.csc_matrix(P), format="csc")
        A = sp.csc_matrix(A, dtype=float)
        A.sort_indices()
        self.A = A
        self.n, self.m = self.P.shape[0], A.shape[0]
        l, u = np.asarray(l, float).copy(), np.asarray(u, float).copy()
        if l.shape != (self.m,) or u.shape != (self.m,):
            raise ValueError(f"InteriorPointQP: l and u must have {self.m} entries, "
                             f"got {l.shape} and {u.shape}")
        csr = A.tocsr()
        per_row = np.diff(csr.indptr)
        eq = l == u
        bound_var = np.full(self.m, -1)
        taken = np.zeros(self.n, bool)
        for i in np.flatnonzero((per_row == 1) & ~eq):
            j = int(csr.indices[csr.indptr[i]])
            if csr.data[csr.indptr[i]] == 1.0 and not taken[j]:
                bound_var[i] = j
                taken[j] = True
        self._eq = np.flatnonzero(eq)
        self._bnd = np.flatnonzero(bound_var >= 0)
        self._bvar = bound_var[self._bnd]
        self._gen = np.flatnonzero(~eq & (bound_var < 0))
        # where each entry of A's data goes: the data of A[eq] and of A[gen] (CSC, same order)
        marker = A.copy()
        marker.data = np.arange(1, A.nnz + 1, dtype=float)
        mcsr = marker.tocsr()
        self._eq_src = self._sub_order(mcsr[self._eq])
        self._gen_src = self._sub_order(mcsr[self._gen])
        bsrc = self._sub_order(mcsr[self._bnd]) if self._bnd.size else np.zeros(0, int)
        self._bnd_src = bsrc
        self._A_eq = self._sub_matrix(A, self._eq)
        self._G = self._sub_matrix(A, self._gen)
        # contiguous row sets as slices (views instead of gathers at every solve)
        self._eq_rows, self._gen_rows, self._bnd_rows = (
            _as_slice(r) for r in (self._eq, self._gen, self._bnd))
        self._zl = np.full(self.n, -np.inf)        # the variables' bounds, refilled per solve
        self._zu = np.full(self.n, np.inf)
        self._settings = dict(eps_abs=1e-6, eps_rel=0.0, num_threads=1, verbose=False)
        self._settings.update(settings)
        self._q0, self._l0, self._u0 = np.asarray(q, float).copy(), l, u
        self._Ax0 = A.data.copy()
        self.reset()

    @staticmethod
    def _sub_order(marked_rows) -> np.ndarray:
        sub = sp.csc_matrix(marked_rows)
        sub.sort_indices()
        return sub.data.astype(int) - 1

    @staticmethod
    def _sub_matrix(A, rows):
        sub = sp.csc_matrix(A.tocsr()[rows])
        sub.sort_indices()
        return sub

    def reset(self) -> None:
        """Set PIQP up again from the construction data (the next solves are those of a new
        instance)."""
        self._solver = piqp.SparseSolver()
        for k, v in self._settings.items():
            setattr(self._solver.settings, k, v)
        self._q, self._l, self._u, self._Ax = self._q0, self._l0, self._u0, self._Ax0
        self._is_setup = False

    def _split(self, l, u, Ax):
        eq, gen, bnd = self._eq_rows, self._gen_rows, self._bnd_rows
        if not np.array_equal(l[eq], u[eq]):
            bad = self._eq[l[self._eq] != u[self._eq]]
            raise ValueError(f"InteriorPointQP: rows {bad[:5].tolist()} were equalities "
                             f"(l == u) at construction and are not any more")
        if self._bnd_src.size and not (Ax[self._bnd_src] == 1.0).all():
            raise ValueError("InteriorPointQP: a simple-bound row's entry changed from 1")
        self._A_eq.data = Ax[self._eq_src]
        self._G.data = Ax[self._gen_src]
        zl, zu = self._zl, self._zu                 # PIQP copies what it is given
        zl[self._bvar] = l[bnd]
        zu[self._bvar] = u[bnd]
        return (u[eq], l[gen], u[gen], zl, zu)

    def solve(self, q=None, l=None, u=None, Ax=None, accept_inaccurate: bool = False):
        """Update the given vectors and solve (same return values as :meth:`SparseQP.solve`;
        ``accept_inaccurate`` is accepted for the interface and has no effect)."""
        t0 = time.perf_counter()
        upd, refused = _updates(t0, q=q, l=l, u=u, Ax=Ax)
        if refused is not None:
            return None, refused
        q, l, u, Ax = (upd.get(k, cur) for k, cur in
                       (("q", self._q), ("l", self._l), ("u", self._u), ("Ax", self._Ax)))
        b, hl, hu, zl, zu = self._split(l, u, Ax)      # raises before anything is changed
        self._q, self._l, self._u, self._Ax = q, l, u, Ax
        if not self._is_setup:
            self._solver.setup(self.P, self._q, self._A_eq, b, self._G, hl, hu, zl, zu)
            self._is_setup = True
        else:
            self._solver.update(c=self._q, A=self._A_eq, b=b, G=self._G, h_l=hl, h_u=hu,
                                x_l=zl, x_u=zu)
        flag = self._solver.solve()
        dt = time.perf_counter() - t0
        res = self._solver.result
        ok = flag == piqp.PIQP_SOLVED and bool(np.isfinite(res.x).all())
        status = _PIQP_STATUS.get(flag, str(flag))
        if not ok:
            self.reset()
        return (np.array(res.x, dtype=float) if ok else None), {
            "success": bool(ok), "status": status, "solve_time": dt,
            "nit": int(res.info.iter), "cost": float(res.info.primal_obj) if ok else np.nan,
        }


class DAQPWorkspace:
    """One DAQP workspace: set up at its first solve, then hot-started from its last working
    set with only the data given updated; dropped after a failed solve (a failed working set
    is never carried on), after a setup DAQP refuses (a failed solve too, its status
    ``"setup: ..."``) and by :meth:`reset`, so the next solve starts cold.

    Parameters
    ----------
    **settings
        DAQP settings applied at each setup (``iter_limit``, ``primal_tol``, ...), see
        https://darnstrom.github.io/daqp/parameters.
    """

    def __init__(self, **settings):
        self._settings = dict(settings)
        self._model = None

    def reset(self) -> None:
        """Cold start: the next solve sets a new workspace up."""
        self._model = None

    @property
    def is_setup(self) -> bool:
        """A workspace is set up (the next solve is hot-started)."""
        return self._model is not None

    def solve(self, setup, **update):
        """Solve: set up with ``setup`` when cold, else update with ``update`` first.

        Parameters
        ----------
        setup : callable
            Returns DAQP's setup arguments ``(H, f, A, bupper, blower, sense)``; called only
            for a cold start.
        **update
            The data changed since the last solve (``f``, ``A``, ``bupper``, ``blower``), as
            ``daqp.Model.update`` takes them.

        Returns
        -------
        x : numpy.ndarray or None
            The solution (None unless DAQP reports an optimal, finite one).
        info : dict
            ``success``, ``status``, ``nit`` (DAQP's iterations) and ``cost``.
        """
        if self._model is None:
            self._model = daqp.Model()
            flag, _ = self._model.setup(*setup())
            if flag < 0:
                # DAQP refuses the data at setup (bounds crossing, equality rows that
                # contradict each other: -6): a failed solve, and the next one starts cold
                self._model = None
                return None, {"success": False, "status": "setup: " + _DAQP_STATUS.get(
                    int(flag), f"exitflag {int(flag)}"), "nit": 0, "cost": np.nan}
            settings = self._model.settings
            settings.update(self._settings)
            self._model.settings = settings
        else:
            self._model.update(**update)
        x, fval, flag, info = self._model.solve()
        ok = flag == 1 and x is not None and bool(np.isfinite(x).all())
        if not ok:
            self._model = None
        return (np.array(x, dtype=float) if ok else None), {     # a copy: DAQP's may be reused
            "success": bool(ok), "status": _DAQP_STATUS.get(int(flag), f"exitflag {int(flag)}"),
            "nit": int(info["iterations"]), "cost": float(fval) if ok else np.nan}


class DenseQP:
    """DAQP problem with constant matrices, hot-started from its previous active set.

    Rows of ``A`` that are unit vectors on distinct variables become DAQP's simple bounds
    (cheaper: no row products); the others are general constraints.  Infinite bounds are
    passed as ``+-1e30`` (DAQP's infinity).

    Parameters
    ----------
    P : array_like or scipy.sparse matrix, shape (n, n)
        Full symmetric, positive definite Hessian; constant.
    q, l, u : numpy.ndarray
        Initial vectors.
    A : array_like or scipy.sparse matrix, shape (m, n)
        Constant constraint matrix.
    **settings
        DAQP settings (``primal_tol``, ``iter_limit``, ...), see
        https://darnstrom.github.io/daqp/parameters.
    """

    INF = 1e30

    def __init__(self, P, q, A, l, u, **settings):
        P = P.toarray() if sp.issparse(P) else np.asarray(P, float)
        A = A.toarray() if sp.issparse(A) else np.asarray(A, float)
        self.n, self.m = P.shape[0], A.shape[0]
        if P.shape != (self.n, self.n) or A.shape[1] != self.n:
            raise ValueError(f"DenseQP: P must be (n, n) and A (m, n), got {P.shape}, {A.shape}")
        # simple bounds: the first unit row of each variable, in variable order (DAQP takes
        # the first n bounds as bounds on z itself); a variable without one gets +-inf
        self._bound_row = np.full(self.n, -1)
        nz = A != 0
        for i in np.flatnonzero(nz.sum(axis=1) == 1):
            j = int(np.flatnonzero(nz[i])[0])
            if A[i, j] == 1.0 and self._bound_row[j] < 0:
                self._bound_row[j] = i
        self._general = np.setdiff1d(np.arange(self.m), self._bound_row[self._bound_row >= 0])
        self._has_bound = self._bound_row >= 0
        self._H = np.ascontiguousarray(0.5 * (P + P.T))
        self._A = np.ascontiguousarray(A[self._general])
        # persistent arrays: each solve writes into them and hands the same arrays to DAQP
        self._q0 = np.asarray(q, float).copy()
        self._f = self._q0.copy()
        # the bounds DAQP sees, both in one array (one clip for both): row 0 lower, row 1
        # upper; entry i comes from row _gather[i] of l and u (a variable without a bound
        # row: any row, then +-inf, _free; no rows at all: None)
        self._b = np.empty((2, self.n + self._general.size))
        self._bl, self._bu = self._b[0], self._b[1]
        self._gather = np.concatenate([np.where(self._has_bound, self._bound_row, 0),
                                       self._general]) if self.m else None
        self._free = np.flatnonzero(~self._has_bound)
        self._sense = np.zeros(self._bu.size, dtype=np.int32)
        self._ws = DAQPWorkspace(**settings)
        self._l0, self._u0 = np.asarray(l, float).copy(), np.asarray(u, float).copy()
        self.reset()

    def _set_bounds(self, l, u) -> None:
        if self._gather is None:                    # no rows: every variable free
            self._bl[:], self._bu[:] = -self.INF, self.INF
            return
        np.take(l, self._gather, out=self._bl)
        np.take(u, self._gather, out=self._bu)
        if self._free.size:
            self._bl[self._free] = -self.INF
            self._bu[self._free] = self.INF
        # np.clip's values (min(max(.))) without its Python wrapper
        b = self._b
        np.minimum(np.maximum(b, -self.INF, out=b), self.INF, out=b)

    def reset(self) -> None:
        """Cold start: the next solve sets a new DAQP workspace up (bit-for-bit the solves of
        a new instance; set up then, not now, so that resetting a bank of QPs that will not
        all be solved costs nothing: a racer's reset touches 42 of them)."""
        self._f[:] = self._q0
        self._l_cur, self._u_cur = self._l0, self._u0
        self._bounds_stale = True
        self._ws.reset()

    def _setup_args(self) -> tuple:
        if self._bounds_stale:
            self._set_bounds(self._l_cur, self._u_cur)
            self._bounds_stale = False
        self._sense[:] = 0
        return self._H, self._f, self._A, self._bu, self._bl, self._sense

    def solve(self, q=None, l=None, u=None):
        """Update the given vectors and solve (same return values as :meth:`SparseQP.solve`).

        Returns
        -------
        z : numpy.ndarray or None
            Primal solution (None unless DAQP reports an optimal solution).
        info : dict
            ``success, status, solve_time, nit, cost``.
        """
        t0 = time.perf_counter()
        if q is not None:
            q = np.asarray(q, float)
        if l is not None:
            l = np.asarray(l, float)
        if u is not None:
            u = np.asarray(u, float)
        if (q is not None and not np.isfinite(q).all()
                or l is not None and np.isnan(l).any() or u is not None and np.isnan(u).any()):
            return None, {"success": False, "status": "non-finite data",
                          "solve_time": time.perf_counter() - t0, "nit": 0, "cost": np.nan}
        if q is not None:
            self._f[:] = q
        if l is not None or u is not None or self._bounds_stale:
            if l is not None:
                self._l_cur = l
            if u is not None:
                self._u_cur = u
            self._set_bounds(self._l_cur, self._u_cur)
            self._bounds_stale = False
        x, info = self._ws.solve(self._setup_args, f=self._f, bupper=self._bu, blower=self._bl)
        info["solve_time"] = time.perf_counter() - t0
        if x is None:
            self.reset()     # the initial vectors again, and a cold start
        return x, info


# DAQP's exit flags (https://darnstrom.github.io/daqp/parameters)
_DAQP_STATUS = {1: "solved", 2: "solved (soft constraints violated)", -1: "primal infeasible",
                -2: "cycling", -3: "unbounded", -4: "iteration limit", -5: "nonconvex",
                -6: "initial working set overdetermined", -7: "time limit"}

# PIQP's exit status (https://predict-epfl.github.io/piqp/interfaces/settings)
_PIQP_STATUS = {piqp.PIQP_SOLVED: "solved", piqp.PIQP_MAX_ITER_REACHED: "iteration limit",
                piqp.PIQP_PRIMAL_INFEASIBLE: "primal infeasible",
                piqp.PIQP_DUAL_INFEASIBLE: "dual infeasible", piqp.PIQP_NUMERICS: "numerics",
                piqp.PIQP_UNSOLVED: "unsolved", piqp.PIQP_INVALID_SETTINGS: "invalid settings"}
