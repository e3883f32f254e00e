"""The MPC-CBF's default QP form (``MPCCBFParams.qp_solver = "daqp"``): each SQP iteration's QP
condensed (the states eliminated through the LTV model), scaled so that DAQP's Hessian is the
identity, and solved by DAQP hot-started from its last working set: :class:`CondensedSQPBackend`,
one of the backends of :class:`racepaper.controllers.mpc_cbf.MPCCBF` (the problem record and
the sparse OSQP form: :mod:`racepaper.controllers.mpc_cbf_sparse`)."""

from __future__ import annotations

import time

import numpy as np
from scipy.linalg import lapack as _lapack

from ..params import NU, NX
from ..qp import DAQPWorkspace
from .barrier_rows import BarrierRows
from .base import condense, footprint_rows
from .mpc_cbf_sparse import Backend, sqp_problem

__all__ = ["CondensedSQPBackend"]

#: ``np.max`` and ``np.min`` without their Python wrappers (the same reductions).
_max, _min = np.maximum.reduce, np.minimum.reduce


class CondensedSQPBackend(Backend):
    """Each SQP iteration's QP condensed (the states eliminated) and scaled, on DAQP."""

    def build(self, M: int):
        """The problem for ``M`` opponents (:func:`sqp_problem`) with its condensed form."""
        b = sqp_problem(self.params, self.N, M)
        self._build_condensed(b)
        return b

    def solve(self, b, x0, lin, ref, ods, oey, oc, actv, ur, u_prev, grow=None, *, epsi_bar):
        """The SQP on the condensed QP (:meth:`_solve_sqp_condensed`; ``ur`` is not used:
        the inputs are the variables)."""
        return self._solve_sqp_condensed(b, x0, lin, ref, ods, oey, oc, actv, u_prev, grow,
                                         epsi_bar)

    def _build_condensed(self, b) -> None:
        """The condensed QP of one SQP iteration for DAQP: the states are eliminated through
        the LTV model (``X = X0 + S U``, once per step), the variables are ``w = [U, omega,
        eps, nu]``, the general rows the barrier (``N M``), the soft track bound (``2 N``)
        and the speed bound (``N``) rows.  The cost and rows are those of the sparse form
        (:meth:`_build_sqp`), only the states are gone.

        DAQP is given the QP in scaled variables ``v = [L^T U, d * (omega, eps, nu)]``, with
        ``L L^T`` the inputs' block of the Hessian (dense: it holds ``S^T Q S``) and ``d^2``
        the diagonal of the rest: the Hessian in ``v`` is the identity, the same at every
        step, so DAQP never refactors it, and its rows are only scaled (measured: 40 us per
        update instead of 130 us for new rows and 470 us with a new Hessian).  The input
        bounds become ``2 N`` general rows; the other bounds stay simple."""
        p, N, M = self.params, self.N, b.M
        nuv, nw = NU * N, N * M
        b.n_w = nuv + nw + N + nw
        b.P_dense = b.P.toarray()
        Px = b.P_dense[:NX * N, :NX * N]
        if np.count_nonzero(Px - np.diag(np.diag(Px))):
            raise ValueError("the condensed MPC-CBF needs a diagonal state cost")
        b.n_gen = nw + 2 * N + N
        lim = self.limits
        lo = np.concatenate([np.tile(lim.u_min, N), np.zeros(nw), np.zeros(N), np.zeros(nw)])
        hi = np.concatenate([np.tile(lim.u_max, N), np.ones(nw), np.full(N, np.inf),
                             np.full(nw, np.inf)])
        b.w_lo, b.w_hi = lo, hi
        Pw = b.P_dense[NX * N:, NX * N:]
        rest = np.diag(Pw)[nuv:]
        if np.count_nonzero(Pw[nuv:, :] - np.hstack([np.zeros((b.n_w - nuv, nuv)),
                                                     np.diag(rest)])) or np.any(rest <= 0):
            raise ValueError("the condensed MPC-CBF needs a positive diagonal cost on omega "
                             "and the slacks, uncoupled from the inputs")
        b.d = np.sqrt(rest)
        b.px = np.diag(Px).copy()                      # the (diagonal) state cost
        b.H_uu = Pw[:nuv, :nuv].copy()                 # the inputs' own cost block
        # the general rows in w; their constant entries set here once (the slacks' unit
        # entries), the rest written at every solve
        b.A_c = np.zeros((b.n_gen, b.n_w))
        r_t, r_v, ie, inu = nw, nw + 2 * N, nuv + nw, nuv + nw + N
        b.A_c[r_t:r_v:2, ie:inu] = np.eye(N)           # ... + eps >= -lat
        b.A_c[r_t + 1:r_v:2, ie:inu] = -np.eye(N)      # ... - eps <= lat
        b.rows = np.arange(nw)
        b.A_c[b.rows, inu + b.rows] = 1.0              # + nu_ki
        # persistent DAQP arrays in v: simple bounds first, then the input rows, then the rest
        b.A_v = np.zeros((nuv + b.n_gen, b.n_w))
        b.bl = np.empty(b.n_w + nuv + b.n_gen)
        b.bu = np.empty(b.n_w + nuv + b.n_gen)
        INF = 1e30
        b.bl[:nuv], b.bu[:nuv] = -INF, INF             # v_U: bounded through the input rows
        b.bl[nuv:b.n_w] = np.maximum(lo[nuv:] * b.d, -INF)
        b.bu[nuv:b.n_w] = np.minimum(hi[nuv:] * b.d, INF)
        b.bl[b.n_w:b.n_w + nuv], b.bu[b.n_w:b.n_w + nuv] = lo[:nuv], hi[:nuv]
        # the scaled rows' constant part: the track and speed rows on (omega, eps, nu)
        b.A_v[nuv + nw:, nuv:] = b.A_c[nw:, nuv:] / b.d
        # and the barrier rows' on (omega, nu): constant but the omega entries (gamma h_k),
        # which each iteration writes, scaled (d_w: their columns' scale)
        b.A_v[nuv:nuv + nw, nuv:] = b.A_c[:nw, nuv:] / b.d
        b.d_w = b.d[b.rows].copy()
        b.av_rows = nuv + b.rows                        # the barrier rows in A_v
        b.model = DAQPWorkspace(iter_limit=2000)
        b.barrier_rows = BarrierRows(N, M)              # each iteration's rows, compiled

    def _condense(self, lin, x0):
        """Free response ``X0`` (N, 6) and input sensitivity ``S`` (6 N, 2 N) of the LTV
        model (:func:`racepaper.controllers.base.condense`)."""
        return condense(lin.A, lin.B, lin.C, x0)

    def _barrier_holds(self, x0, X, W, ods, oey, oc, on, tol, grow=None):
        """Whether every guarded car's CBF row ``h(x_{k+1}) - gamma w_k h(x_k)`` is above
        ``tol`` at ``(X, W)``, and the barrier ``(h, rows)`` there
        (:meth:`racepaper.controllers.mpc_cbf.MPCCBF._cbf_values` along ``x_0, X``)."""
        Xp = np.empty((X.shape[0] + 1, NX))
        Xp[0] = x0
        Xp[1:] = X
        hg = self._cbf_values(Xp, W, ods, oey, oc, grow)
        return bool(hg[1][on].min(initial=np.inf) > tol), hg

    def _solve_sqp_condensed(self, b, x0, lin, ref, ods, oey, oc, actv, u_prev, grow,
                             epsi_bar):
        """The SQP of :meth:`_solve_sqp` on the condensed QP (:meth:`_build_condensed`),
        solved by DAQP (a dual active-set method: exact, hot-started from its last working
        set).  Measured on the QPs where OSQP stopped at its 4000-iteration cap (m_shape,
        three opponents at 4-5 m/s; 15-25 ms each): DAQP solves them in 0.2-0.35 ms.

        It stops at a step below ``tol``, or as soon as every barrier row is slack at the
        QP's solution and the barrier holds there (:attr:`MPCCBFParams.inactive_tol`): the
        QP linearized at that point would return it again."""
        p, N, M = self.params, self.N, b.M
        nuv, nw = NU * N, N * M
        iw, ie, inu = nuv, nuv + nw, nuv + nw + N
        X0, S = self._condense(lin, x0)
        X0f = X0.reshape(-1)
        qx = -2.0 * (ref * np.asarray(p.Q)).ravel()
        St_px = S.T * b.px                                  # the state cost is diagonal
        HU = b.H_uu + St_px @ S                             # the inputs' block of the Hessian
        Lc, info_c = _lapack.dpotrf(HU, lower=1)            # HU = L L^T
        Linv, info_i = _lapack.dtrtri(Lc, lower=1)
        if info_c or info_i:
            raise np.linalg.LinAlgError("the MPC-CBF's input Hessian is not positive definite")
        T = Linv.T                                          # U = T v_U, T^T HU T = I
        d = b.d
        f = np.zeros(b.n_w)
        f[:nuv] = St_px @ X0f + S.T @ qx
        f[:NU] += -2.0 * np.asarray(p.R_rate) * u_prev
        f[iw:ie] = -2.0 * p.p_omega
        f[ie:inu] = 10.0 * p.track_slack_weight
        f[inu:] = 10.0 * p.barrier_slack_weight
        Ss, Se, Sv = S[4::NX], S[5::NX], S[0::NX]          # (N, 2N): rows of s, e_y, v_x
        A = b.A_c                  # its constant entries set once (_build_condensed)
        lim = self.limits
        ey_lim = self.track.half_width - p.ey_margin
        r_t, r_v = nw, nw + 2 * N                           # track rows, speed rows
        lo_g = np.empty(b.n_gen)
        hi_g = np.empty(b.n_gen)
        if p.footprint_bound:
            # the footprint's reach, linearized at epsi_bar (MPCCBFParams.footprint_heading):
            # e_y - c e_psi + eps >= -lat and e_y + c e_psi - eps <= lat
            c, lat = footprint_rows(self.vehicle, epsi_bar, ey_lim)
            Sp = S[3::NX]
            A[r_t:r_v:2, :nuv] = Se - c[:, None] * Sp
            A[r_t + 1:r_v:2, :nuv] = Se + c[:, None] * Sp
            y_lo, y_hi = X0[:, 5] - c * X0[:, 3], X0[:, 5] + c * X0[:, 3]
        else:
            A[r_t:r_v:2, :nuv] = Se
            A[r_t + 1:r_v:2, :nuv] = Se
            lat, y_lo, y_hi = ey_lim, X0[:, 5], X0[:, 5]
        A[r_v:, :nuv] = Sv
        lo_g[r_t:r_v:2], hi_g[r_t:r_v:2] = -lat - y_lo, np.inf
        lo_g[r_t + 1:r_v:2], hi_g[r_t + 1:r_v:2] = -np.inf, lat - y_hi
        lo_g[r_v:], hi_g[r_v:] = lim.vx_min - X0[:, 0], lim.vx_max - X0[:, 0]
        hi_g[:nw] = np.inf
        rows = b.rows
        INF = 1e30
        g0 = b.n_w + nuv                                    # first general row in b.bl
        # the rows that do not change between iterations: clipped and scaled once
        # np.clip's values (min(max(.)), the same numbers) without its Python wrapper
        b.bl[g0 + nw:] = np.minimum(np.maximum(lo_g[nw:], -INF), INF)
        b.bu[g0:] = np.minimum(np.maximum(hi_g, -INF), INF)
        Av = b.A_v
        Av[:nuv, :nuv] = T                                  # the input bounds' rows
        Av[nuv + nw:, :nuv] = A[nw:, :nuv] @ T             # (on the rest: constant)
        fv = np.concatenate([T.T @ f[:nuv], f[nuv:] / d])
        cols_w = iw + rows
        on = actv > 0
        # the free response from x_0
        X0p = np.empty((N + 1, NX))
        X0p[0] = x0
        X0p[1:] = X0
        Xp = np.empty((N + 1, NX))
        Xp[0] = x0
        absent = np.flatnonzero(~on)                        # opponents switched off
        off_rows = (np.arange(N)[:, None] * M + absent[None, :]).ravel() if absent.size \
            else None
        Xb = ref.copy()
        Wb = np.ones((N, M))
        t_total, nit = 0.0, 0
        rows_fn = b.barrier_rows
        rows_fn.set_step(ods, oey, oc, X0p, Ss, Se, on, b.d_w, p.gamma)

        def setup():
            return np.eye(b.n_w), fv, Av, b.bu, b.bl, np.zeros(b.bu.size, dtype=np.int32)

        info = {"success": False, "status": "not solved", "nit": 0, "cost": np.nan}
        U, done, barrier = None, False, None
        for it in range(max(1, int(p.max_iter))):
            # the rows h_i(x_{k+1}) - gamma w_ki h_i(x_k) + nu_ki >= 0 linearized at the
            # iterate (MPCCBF._barrier_lin), written in U: X = X0 + S U
            Xp[1:] = Xb
            # (barrier_rows: MPCCBF._barrier_lin and these rows in one compiled function, the
            # same numbers; the right-hand side from the iterate's deviation from the free
            # response)
            rho2, r2 = self._barrier_shape(Xp[:, 3], grow)
            cu, gw_flat, gwd, lo = rows_fn.rows(Xp, Wb, rho2, r2)
            A[:nw, :nuv] = cu
            A[rows, cols_w] = gw_flat
            if off_rows is not None:                        # absent opponents: free rows
                lo[off_rows] = -INF
            lo_g[:nw] = np.minimum(np.maximum(lo, -INF), INF)
            b.bl[g0:g0 + nw] = lo_g[:nw]
            Av[nuv:nuv + nw, :nuv] = cu @ T                 # A[:nw, :nuv] @ T
            Av[b.av_rows, cols_w] = gwd                      # = A[:nw, nuv:] / d
            t0 = time.perf_counter()
            # the cost changes once per step, the rows at every iteration
            vsol, dinfo = b.model.solve(setup, A=Av, bupper=b.bu, blower=b.bl,
                                        **({"f": fv} if it == 0 else {}))
            t_total += time.perf_counter() - t0
            nit += 1
            info = {**dinfo, "nit": nit}
            if vsol is None:             # the workspace is dropped (a cold start next)
                U = None
                break
            wsol = np.concatenate([T @ vsol[:nuv], vsol[nuv:] / d])
            U = wsol[:nuv]
            Xn = (X0f + S @ U).reshape(N, NX)
            Wn = wsol[iw:ie].reshape(N, M)
            step = max(float(_max(np.abs(Xn[:, 4:6] - Xb[:, 4:6]), axis=None)),
                       float(_max(np.abs(Wn - Wb), axis=None)))
            # converged, or every barrier row slack at the solution and the barrier itself
            # holding there (a row linearized at Xn is exact at Xn, so the QP linearized there
            # has this same solution: the iteration that would confirm it is skipped)
            done = step < p.tol
            barrier = None
            if not done and it + 1 < p.max_iter and bool(
                    _min((A[:nw] @ wsol - lo_g[:nw]).reshape(N, M)[:, on], axis=None,
                         initial=np.inf)
                    > p.inactive_tol):
                done, barrier = self._barrier_holds(x0, Xn, Wn, ods, oey, oc, on,
                                                    p.inactive_tol, grow)
            Xb, Wb = Xn, Wn
            if done:
                break
        info["solve_time"] = t_total
        # the barrier at the solution when it was evaluated there (MPCCBF.solve's check
        # reads it instead of computing it again)
        info["barrier"] = barrier if U is not None and done else None
        if U is None:
            return None, None, None, info
        return U.reshape(N, NU), Wb, Xb, info
