"""The overtaking controller: MPC with discrete-time control barrier functions, eq. (8).

Over ``N_c`` steps the controller tracks the trajectory selected by the planner,

``min sum_{k=1..N} ||x_k - x*_k||_Q1^2 + sum_{k=0..N-1} ||u_k||_Q2^2 + p_omega (1 - omega_k,i)^2``
(+ an input-rate cost ``||u_k - u_{k-1}||_Rd^2``, not in the paper: without it the steering
chatters between its bounds during passes, see :attr:`racepaper.params.MPCCBFParams.R_rate`,
and a penalized slack on the lateral track bound), subject to

* the LTV model along the planned trajectory, ``x_{k+1} = A_k x_k + B_k u_k + C_k``, the exact
  linearization of :class:`racepaper.dynamics.VehicleModel` at ``(x*_k, u*_k)`` (never re-typed);
* ``x_0`` = the measured state (never bounded), input bounds, ``v_x`` bounds, soft ``|e_y|``;
* for every opponent ``i`` in range, the discrete-time CBF
  ``h_i(x_{k+1}) >= gamma omega_k,i h_i(x_k)``, ``0 <= omega_k,i <= 1``, with
  ``h_i = (c ds)^2 + de_y^2 - l^2 - d^2`` and ``ds`` the shortest signed difference of ``s``
  on the lap circle (computed before the solve, so it is right across the finish line);
  ``c = 1 - kappa e_y`` at the cars' mean offset turns ``ds`` into the arc length between them
  (the paper's ``c = 1``; on the inside of the hairpin 0.55 m of ``s`` are 0.34 m, and the
  paper's ``h`` let the cars touch there: measured, see
  :attr:`racepaper.params.MPCCBFParams.metric_ds`).

One problem is built per number of guarded opponents ``M = 1 .. max_opponents`` (6 by
default), all in the constructor: a step with ``n`` opponents solves the problem built for
``max(n, 1)`` (with none, the one opponent's barrier is switched off by a parameter).  More
opponents than ``max_opponents`` is a ``ValueError``: no car is dropped silently.  The
initial state, the LTV matrices, the reference and the opponents' predictions are parameters
or vectors of the built problem; nothing is rebuilt in the loop.  The solver is configurable
(:class:`racepaper.params.MPCCBFParams`): ``sqp`` (default), our SQP whose every
iteration is one QP (the barrier linearized at the iterate), condensed and solved by DAQP
(default) or sparse on OSQP, or a CasADi
``nlpsol``, ``sqpmethod`` with an ``osqp`` or ``qrqp`` QP sub-solver or ``ipopt``, each warm-
started from its previous solution shifted (:mod:`racepaper.controllers.mpc_cbf_nlp`).  The
condensed DAQP form lives in :mod:`racepaper.controllers.mpc_cbf_condensed`.  A failed solve
applies the previous solution shifted, then braking, and is counted.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..dynamics import LinearModel, VehicleModel
from ..params import NU, NX, Limits, MPCCBFParams, VehicleParams
from ..qp import SparseQP
from ..results import SolveResult, timed
from .base import Fallback
from .mpc_cbf_condensed import CondensedBackend
from .mpc_cbf_nlp import NLPBackend, _NLPProblem

__all__ = ["MPCCBF"]


class MPCCBF(NLPBackend, CondensedBackend):
    """MPC-DCBF tracking controller, eq. (8), built once.

    Parameters
    ----------
    track : racepaper.track.Track
        The track.
    params : MPCCBFParams, optional
        Horizon, weights, CBF rate, solver.
    limits : Limits, optional
        Input and speed bounds.
    model : VehicleModel, optional
        The one vehicle model (LTV linearizations).
    vehicle : VehicleParams, optional
        Car length and width for the barrier.
    """

    def __init__(self, track, params: MPCCBFParams | None = None, limits: Limits | None = None,
                 model: VehicleModel | None = None, vehicle: VehicleParams | None = None):
        self.track = track
        self.params = p = params or MPCCBFParams()
        self.limits = limits or Limits()
        self.model = model or VehicleModel()
        self.vehicle = vehicle or self.model.vehicle
        if not 0.0 <= p.gamma < 1.0:
            raise ValueError(f"CBF gamma must be in [0, 1), got {p.gamma}")
        if p.solver not in ("sqp", "sqpmethod", "ipopt"):
            raise ValueError(f"MPCCBFParams.solver must be sqp, sqpmethod or ipopt, "
                             f"got {p.solver!r}")
        if p.qp_solver not in ("daqp", "osqp"):
            raise ValueError(f"MPCCBFParams.qp_solver must be daqp or osqp, got {p.qp_solver!r}")
        if p.linearize_on not in ("plan", "previous"):
            raise ValueError(f"MPCCBFParams.linearize_on must be plan or previous, "
                             f"got {p.linearize_on!r}")
        if int(p.max_opponents) < 1:
            raise ValueError(f"MPCCBFParams.max_opponents must be >= 1, got {p.max_opponents}")
        self.N = int(p.N)
        self.max_opponents = int(p.max_opponents)
        self.dt = self.model.dt
        rho2, r2 = p.barrier_constants(self.vehicle)   # an unknown barrier shape fails here
        self._shape_const = None if p.barrier == "footprint" else (float(rho2), float(r2))
        build = self._build_sqp if p.solver == "sqp" else self._build_nlp
        self._problems = {M: build(M) for M in range(1, self.max_opponents + 1)}
        self.model.prepare_track_linearization(track, self.N)   # compiled now, not mid-race
        self.fallback = Fallback(self.limits, self.dt)
        self.reset()

    # ------------------------------------------------------------------ build once: own SQP
    def _build_sqp(self, M: int) -> "_SQPProblem":
        """Sparse QP of one SQP iteration (OSQP) for ``M`` opponents: dynamics and barrier
        rows change values, the pattern is fixed."""
        p, N = self.params, self.N
        b = _SQPProblem(M=M)
        nxv, nuv, nw = NX * N, NU * N, N * M
        b.iu, b.iw, b.ie = nxv, nxv + nuv, nxv + nuv + nw
        b.inu = b.ie + N       # barrier slack nu_ki >= 0 (always-feasible QP)
        nz = b.inu + nw
        b.nz = nz
        Q = np.diag(p.Q)
        R = np.diag(p.R)
        D = sp.eye(N) - sp.eye(N, k=-1)        # u_k - u_{k-1}, u_{-1} = the last input
        H_u = sp.kron(sp.eye(N), R) + sp.kron(D.T @ D, np.diag(p.R_rate))
        H = sp.block_diag([sp.kron(sp.eye(N), Q), H_u,
                           p.p_omega * sp.eye(nw), p.track_slack_weight * sp.eye(N),
                           p.barrier_slack_weight * sp.eye(nw)],
                          format="csc")
        b.P = 2.0 * H + 1e-6 * sp.eye(nz, format="csc")
        if p.qp_solver == "daqp":
            self._build_condensed(b)
            return b
        rows, cols = [], []
        # dynamics: x_{k+1} - A_k x_k - B_k u_k = C_k
        for k in range(N):
            for i in range(NX):
                rows.append(NX * k + i); cols.append(NX * k + i)
            if k > 0:
                for i in range(NX):
                    for j in range(NX):
                        rows.append(NX * k + i); cols.append(NX * (k - 1) + j)
            for i in range(NX):
                for j in range(NU):
                    rows.append(NX * k + i); cols.append(b.iu + NU * k + j)
        b.n_dyn = len(rows)
        # barrier rows (k, i): d/d(s_{k+1}, ey_{k+1}), d/d(s_k, ey_k) (k > 0), d/d omega_ki
        rc = nxv
        for k in range(N):
            for i in range(M):
                r = rc + k * M + i
                rows += [r, r]; cols += [NX * k + 4, NX * k + 5]
                if k > 0:
                    rows += [r, r]; cols += [NX * (k - 1) + 4, NX * (k - 1) + 5]
                rows.append(r); cols.append(b.iw + k * M + i)
                rows.append(r); cols.append(b.inu + k * M + i)
        b.n_cbf = len(rows) - b.n_dyn
        # soft track bounds, then simple bounds on u, vx, omega, eps
        rt = rc + nw
        for k in range(N):
            rows += [rt + 2 * k, rt + 2 * k, rt + 2 * k + 1, rt + 2 * k + 1]
            cols += [NX * k + 5, b.ie + k, NX * k + 5, b.ie + k]
        rb = rt + 2 * N
        simple = list(range(b.iu, b.iu + nuv)) + [NX * k for k in range(N)] + \
            list(range(b.iw, b.iw + nw)) + list(range(b.ie, b.ie + N)) + \
            list(range(b.inu, b.inu + nw))
        for j, c in enumerate(simple):
            rows.append(rb + j); cols.append(c)
        b.m = rb + len(simple)
        b.rows = {"cbf": rc, "track": rt, "bounds": rb}
        nnz = len(rows)
        coo = sp.coo_matrix((np.arange(1, nnz + 1, dtype=float), (rows, cols)), shape=(b.m, nz))
        csc = coo.tocsc()
        csc.sort_indices()
        b.perm = csc.data.astype(int) - 1
        v = np.zeros(nnz)
        idx = 0
        for k in range(N):
            v[idx:idx + NX] = 1.0
            idx += NX + (NX * NX if k > 0 else 0) + NX * NU
        b.vals = v
        tb = b.n_dyn + b.n_cbf
        v[tb:tb + 4 * N] = np.tile([1.0, 1.0, 1.0, -1.0], N)
        v[tb + 4 * N:] = 1.0
        A0 = csc.copy()
        A0.data = v[b.perm]
        lim = self.limits
        ey_lim = self.track.half_width - p.ey_margin
        lo = np.zeros(b.m)
        hi = np.zeros(b.m)
        lo[rc:rt], hi[rc:rt] = -np.inf, np.inf
        lo[rt:rb] = np.tile([-ey_lim, -np.inf], N)
        hi[rt:rb] = np.tile([np.inf, ey_lim], N)
        lo[rb:] = np.concatenate([np.tile(lim.u_min, N), np.full(N, lim.vx_min), np.zeros(nw),
                                  np.zeros(N), np.zeros(nw)])
        hi[rb:] = np.concatenate([np.tile(lim.u_max, N), np.full(N, lim.vx_max), np.ones(nw),
                                  np.full(N, np.inf), np.full(nw, np.inf)])
        b.lo0, b.hi0 = lo, hi
        q = np.zeros(nz)
        b.qp = SparseQP(b.P, q, A0, lo, hi, eps_abs=p.qp_eps, eps_rel=p.qp_eps,
                            max_iter=4000, polishing=p.polish)
        return b

    def _solve_sqp(self, b, x0, lin, ref, ods, oey, oc, actv, ur, u_prev):
        """SQP on OSQP (problem ``b``): the barrier linearized at the iterate, the exact-cost
        Hessian (convex).

        Iterates until the step is below ``tol`` or ``max_iter``; returns (u, omega, X, info).
        """
        p, N, M = self.params, self.N, b.M
        if p.qp_solver == "daqp":
            return self._solve_sqp_condensed(b, x0, lin, ref, ods, oey, oc, actv, u_prev)
        v = b.vals
        idx = 0
        for k in range(N):
            idx += NX
            if k > 0:
                v[idx:idx + NX * NX] = -lin.A[k].ravel()
                idx += NX * NX
            v[idx:idx + NX * NU] = -lin.B[k].ravel()
            idx += NX * NU
        beq = lin.C.reshape(-1).copy()
        beq[:NX] += lin.A[0] @ x0
        lo, hi = b.lo0.copy(), b.hi0.copy()
        lo[:NX * N] = hi[:NX * N] = beq
        Q = np.asarray(p.Q)
        q = np.zeros(b.nz)
        q[:NX * N] = -2.0 * (ref * Q).ravel()
        q[b.iu:b.iu + NU] = -2.0 * np.asarray(p.R_rate) * u_prev
        q[b.iw:b.ie] = -2.0 * p.p_omega
        q[b.ie:b.inu] = 10.0 * p.track_slack_weight
        q[b.inu:] = 10.0 * p.barrier_slack_weight
        # iterate: states from the reference, omega = 1
        Xb = ref.copy()
        Wb = np.ones((N, M))
        rc = b.rows["cbf"]
        on = actv > 0
        act_rows = np.flatnonzero(np.tile(on, N))
        Xp = np.empty((N + 1, NX))                      # x_0 .. x_N at the iterate
        Xp[0] = x0
        t_total, nit, info = 0.0, 0, {"success": False, "status": "not solved", "nit": 0}
        z = None
        cb = b.n_dyn
        for it in range(max(1, int(p.max_iter))):
            Xp[1:] = Xb
            g1s, g1e, g0s, g0e, gw, gval = self._barrier_lin(Xp, Wb, ods, oey, oc, on)
            # the row is g . (vars) + nu >= rhs; x_0 (no variable) has zero gradients
            lin_lo = (g1s * Xp[1:, 4:5] + g1e * Xp[1:, 5:6] + gw * Wb - gval
                      + g0s * Xp[:-1, 4:5] + g0e * Xp[:-1, 5:6]).ravel()
            ones = np.ones_like(g1s)                                     # barrier slack
            first = np.column_stack([g1s[0], g1e[0], gw[0], ones[0]])    # (M, 4)
            rest = np.stack([g1s[1:], g1e[1:], g0s[1:], g0e[1:], gw[1:], ones[1:]],
                            axis=-1)                                     # (N-1, M, 6)
            vals = np.concatenate([first.ravel(), rest.ravel()])
            v[cb:cb + b.n_cbf] = vals
            lo_i = lo.copy()
            lo_i[rc + act_rows] = lin_lo[act_rows]
            zn, info = b.qp.solve(q=q, l=lo_i, u=hi, Ax=v[b.perm], accept_inaccurate=True)
            t_total += info["solve_time"]
            nit += 1
            if zn is None:
                z = None
                break
            Xn = zn[:NX * N].reshape(N, NX)
            Wn = zn[b.iw:b.ie].reshape(N, M)
            step = max(np.max(np.abs(Xn[:, [4, 5]] - Xb[:, [4, 5]])), np.max(np.abs(Wn - Wb)))
            z, Xb, Wb = zn, Xn, Wn
            if step < p.tol:
                break
        info = dict(info)
        info["solve_time"] = t_total
        info["nit"] = nit
        if z is None:
            return None, None, None, info
        u = z[b.iu:b.iw].reshape(N, NU)
        return u, Wb, Xb, info

    def _shape(self, epsi):
        """``(rho^2, r^2)`` of the barrier at the ego's heading errors ``epsi`` (N+1,)
        (:meth:`racepaper.params.MPCCBFParams.barrier_constants`)."""
        if self._shape_const is not None:
            return self._shape_const              # circle, ellipse: no heading dependence
        rho2, r2 = self.params.barrier_constants(self.vehicle, epsi)
        n = np.shape(epsi)
        return np.broadcast_to(rho2, n), np.broadcast_to(r2, n)

    def _barrier_lin(self, Xp, Wb, ods, oey, oc, on):
        """The barrier rows ``h_i(x_{k+1}) - gamma w_ki h_i(x_k) >= 0`` linearized at the
        iterate ``Xp`` (``x_0 .. x_N``, (N+1, 6)) and ``Wb`` (N, M): the gradients on
        ``s_{k+1}, e_y,k+1, s_k, e_y,k, w_ki`` and the rows' values there, each (N, M).
        ``x_0`` is not a variable (its gradients are 0); the opponents not ``on`` get zero
        gradients (their rows are left free by the caller)."""
        gam = self.params.gamma
        rho2, r2 = self._shape(Xp[:, 3])
        ocT = oc.T
        oc2 = ocT * ocT
        ds = Xp[:, 4:5] - ods.T                         # (N + 1, M): ego - opponent
        de = Xp[:, 5:6] - oey.T
        h = rho2 * oc2 * ds * ds + de * de - r2
        dhs = 2.0 * rho2 * oc2 * ds                     # dh/ds, dh/de_y = 2 de
        dhe = 2.0 * de
        gW = gam * Wb
        g0s, g0e = -gW * dhs[:-1], -gW * dhe[:-1]
        g0s[0] = g0e[0] = 0.0
        g1s, g1e = dhs[1:], dhe[1:]
        gw = -gam * h[:-1]
        gval = h[1:] - gW * h[:-1]
        off = ~on
        if off.any():
            for g_ in (g1s, g1e, g0s, g0e, gw):
                g_[:, off] = 0.0
        return g1s, g1e, g0s, g0e, gw, gval

    def _cbf_values(self, X, W, ods, oey, oc):
        """The barrier ``h`` (M, N+1) along ``X`` (``x_0 .. x_N``) and eq. (8)'s CBF rows
        ``h(x_{k+1}) - gamma w_k h(x_k)`` (M, N) with ``W`` (N, M)."""
        rho2, r2 = self._shape(X[:, 3])
        h = (rho2 * (oc * (ods - X[:, 4][None, :])) ** 2
             + (oey - X[:, 5][None, :]) ** 2 - r2)
        return h, h[:, 1:] - self.params.gamma * W.T * h[:, :-1]

    # ------------------------------------------------------------------ build once: nlpsol
    def reset(self) -> None:
        """Forget the warm starts and the counters (every problem starts cold)."""
        self.fallback.reset()
        for b in self._problems.values():
            b.reset()
        self.n_failures = 0
        self.n_solves = 0
        self.n_relaxed = 0
        self._last = None

    def stats(self) -> dict[str, int]:
        """Failures (a fallback applied), solves whose barrier was relaxed by its penalized
        slack, and the fallbacks since the last :meth:`reset`."""
        return {"failures": int(self.n_failures), "barrier_relaxed": int(self.n_relaxed),
                "fallback_shifted": int(self.fallback.counts["shifted"]),
                "fallback_brake": int(self.fallback.counts["brake"])}

    def reset_warm_start(self) -> None:
        """Forget the previous solution (the ``nlpsol`` warm starts and the prediction
        :attr:`MPCCBFParams.linearize_on` uses; keeps the counters)."""
        self._last = None
        for b in self._problems.values():
            if isinstance(b, _NLPProblem):
                b.w0 = None
                b.lam_g = None

    @timed
    def solve(self, x, x_ref, u_ref=None, opponents=None, u_prev=None) -> SolveResult:
        """Solve eq. (8) from ``x`` tracking ``x_ref``.

        Parameters
        ----------
        x : array_like, shape (6,)
            Measured ego state (``s`` cumulative).
        x_ref : array_like, shape (>= N + 1, 6)
            Planned trajectory, ``x_ref[0]`` at the current time (cumulative ``s``); the LTV
            model is linearized along it.
        u_ref : array_like, shape (>= N, 2), optional
            Planned inputs (linearization inputs); default zeros.
        opponents : array_like, shape (n, 3), optional
            ``(s, e_y, v_x)`` of the opponents to guard at the current time (at most
            ``max_opponents``, more raise ``ValueError``); constant-speed predictions.
        u_prev : array_like, shape (2,), optional
            The input applied at the last step (for the input-rate cost); default zeros.

        Returns
        -------
        SolveResult
            With ``x`` ((N+1, 6), cumulative ``s``), ``u`` ((N, 2)), ``omega`` ((N, M)) and
            ``h`` ((N+1, n), the barrier along the prediction).
        """
        p, N = self.params, self.N
        x = np.asarray(x, dtype=float)
        up = np.zeros(NU) if u_prev is None else np.asarray(u_prev, dtype=float).reshape(NU)
        s0 = float(x[4])
        xr = np.asarray(x_ref, dtype=float)[:N + 1].copy()
        if xr.shape[0] < N + 1:
            xr = np.vstack([xr, np.repeat(xr[-1:], N + 1 - xr.shape[0], axis=0)])
        ur = np.zeros((N, NU)) if u_ref is None else np.asarray(u_ref, dtype=float)[:N]
        if ur.shape[0] < N:
            ur = np.vstack([ur, np.repeat(ur[-1:], N - ur.shape[0], axis=0)])
        xl = xr[:N].copy()
        xl[0] = x
        if p.linearize_on == "previous" and self._last is not None:
            X_last, U_last = self._last            # the last step's prediction, one step on
            # only if it predicted this step (not a step or more skipped in between)
            if abs(X_last[1, 4] - s0) < 0.5 * max(abs(x[0]), 1.0) * self.dt:
                xl[1:] = X_last[2:N + 1]
                ur = np.vstack([U_last[1:], U_last[-1:]])
        # linearize at v_x >= 0.1 m/s: at v_x = vy = wz = 0 the slip angles' atan2 has no
        # derivative (NaN Jacobians; measured: a follow reference at standstill did this)
        xl[:, 0] = np.maximum(xl[:, 0], 0.1)
        # the curvature is evaluated inside every sub-step, as the simulator does; the model is
        # then written in s relative to s0: x+ - s0 e_s = A (x - s0 e_s) + B u + C_rel
        lin = self.model.linearize_on_track(self.track, xl, ur)
        e_s = np.zeros(NX)
        e_s[4] = 1.0
        lin = LinearModel(lin.A, lin.B, lin.C + s0 * (lin.A[:, :, 4] - e_s))
        x0 = x.copy()
        x0[4] = 0.0
        ref = xr[1:N + 1].copy()
        ref[:, 4] -= s0
        o = np.zeros((0, 3)) if opponents is None else np.asarray(opponents, float).reshape(-1, 3)
        n = len(o)
        if n > self.max_opponents:
            raise ValueError(f"{n} opponents to guard, but the MPC-CBF is built for at most "
                             f"{self.max_opponents} (MPCCBFParams.max_opponents)")
        b = self._problems[max(n, 1)]
        M = b.M
        ods = np.full((M, N + 1), 100.0)
        oey = np.zeros((M, N + 1))
        oc = np.ones((M, N + 1))
        actv = np.zeros(M)
        tk = np.arange(N + 1) * self.dt
        if n:
            ds0 = np.asarray(self.track.signed_ds(o[:, 0], s0), dtype=float)
            ods[:n] = ds0[:, None] + o[:, 2:3] * tk[None, :]
            oey[:n] = o[:, 1:2]
            actv[:n] = 1.0
            if p.metric_ds:
                # arc length at the cars' mean offset: ds (1 - kappa e_y) on a curve
                kap_o = np.asarray(self.track.curvature(s0 + ods[:n]), dtype=float)
                ey_mid = 0.5 * (oey[:n] + xr[:, 5][None, :])
                oc[:n] = np.clip(1.0 - kap_o * ey_mid, 0.2, 2.0)
        backend = self._solve_sqp if p.solver == "sqp" else self._solve_nlp
        u, om, X, info = backend(b, x0, lin, ref, ods, oey, oc, actv, ur, up)
        ok = info["success"]
        status, dt, nit, cost = info["status"], info["solve_time"], info["nit"], info["cost"]
        self.n_solves += 1
        res = SolveResult(success=bool(ok), status=status, solve_time=dt, nit=nit,
                          cost=cost if ok else np.nan, fallback="")
        self._last = None
        if X is None:
            res.success = False
            return res
        Xfull = np.vstack([x0, X])
        # the barrier along the prediction, and the worst violation of eq. (8)'s CBF rows
        hv, cbf = self._cbf_values(Xfull, om, ods, oey, oc)
        viol = float(np.max(-cbf[actv > 0], initial=0.0))
        res.constraint_violation = viol
        res.barrier_relaxed = bool(viol > p.barrier_tol)
        if res.barrier_relaxed:
            if p.solver == "sqp" and res.success:
                self.n_relaxed += 1          # best effort under a penalized barrier slack
                res.status = f"{status}; barrier relaxed by {viol:.2g}"
            else:
                res.success = False
                res.status = f"{status}; barrier violated by {viol:.2g}"
        Xfull[:, 4] += s0
        res.x = Xfull
        res.u = u
        if res.success:
            self._last = (Xfull, u)
        res.omega = om[:, :n]
        res.h = hv[:n].T
        return res

    def action(self, res: SolveResult, vx: float):
        """The input to apply for a result: its first input, or the counted fallback."""
        if res.success:
            self.fallback.store(res.u)
            return np.clip(res.u[0], self.limits.u_min, self.limits.u_max), ""
        self.n_failures += 1
        u, kind = self.fallback.input(vx)
        res.fallback = kind
        return u, kind


@dataclass
class _SQPProblem:
    """The QP of one SQP iteration, built for ``M`` opponents: the sparse form for OSQP
    (fixed pattern, values updated) or the condensed form for DAQP (its workspace)."""

    M: int
    nz: int = 0
    iu: int = 0
    iw: int = 0
    ie: int = 0
    inu: int = 0
    m: int = 0
    n_dyn: int = 0
    n_cbf: int = 0
    P: object = None
    rows: dict | None = None
    perm: np.ndarray | None = None
    vals: np.ndarray | None = None
    lo0: np.ndarray | None = None
    hi0: np.ndarray | None = None
    qp: SparseQP | None = None
    # the condensed form (qp_solver="daqp")
    n_w: int = 0
    n_gen: int = 0
    P_dense: np.ndarray | None = None
    w_lo: np.ndarray | None = None
    w_hi: np.ndarray | None = None
    A_c: np.ndarray | None = None
    bl: np.ndarray | None = None
    bu: np.ndarray | None = None
    model: object = None

    def reset(self) -> None:
        """Cold start (the next solve sets a new workspace up)."""
        if self.qp is not None:
            self.qp.reset()
        self.model = None
