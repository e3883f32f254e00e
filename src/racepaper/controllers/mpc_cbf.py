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

The problem is a CasADi ``nlpsol`` built once for ``max_opponents`` opponents: the initial
state, the LTV matrices, the reference, the opponents' predictions and an on/off flag per
opponent are parameters, so absent opponents are switched off without a rebuild.  The solver
is configurable (:class:`racepaper.params.MPCCBFParams`): ``sqpmethod`` with an ``osqp`` or
``qrqp`` QP sub-solver (default; the Hessian is convexified, the barrier makes the exact one
indefinite), or ``ipopt``.  Each solve is warm-started from the previous solution shifted.  A
failed solve applies the previous solution shifted, then braking, and is counted.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
import scipy.sparse as sp

from ..dynamics import LinearModel, VehicleModel
from ..params import NU, NX, Limits, MPCCBFParams, VehicleParams
from ..qp import SparseQP
from ..results import SolveResult
from .base import Fallback

__all__ = ["MPCCBF"]


class MPCCBF:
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
        if p.solver not in ("osqp-sqp", "sqpmethod", "ipopt"):
            raise ValueError(f"MPCCBFParams.solver must be osqp-sqp, sqpmethod or ipopt, "
                             f"got {p.solver!r}")
        self.N = int(p.N)
        self.M = int(p.max_opponents)
        self.dt = self.model.dt
        self._r2 = (self.vehicle.length + p.margin) ** 2 + (self.vehicle.width + p.margin) ** 2
        if p.solver == "osqp-sqp":
            self._build_sqp()
        else:
            self._build()
        self.fallback = Fallback(self.limits, self.dt)
        self.reset()

    # ------------------------------------------------------------------ build once: own SQP
    def _build_sqp(self) -> None:
        """Sparse QP of one SQP iteration (OSQP): dynamics and barrier rows change values."""
        p, N, M = self.params, self.N, self.M
        nxv, nuv, nw = NX * N, NU * N, N * M
        self._ix, self._iu, self._iw, self._ie = 0, nxv, nxv + nuv, nxv + nuv + nw
        self._inu = self._ie + N       # barrier slack nu_ki >= 0 (always-feasible QP)
        nz = self._inu + nw
        self.nz = nz
        Q = np.diag(p.Q)
        R = np.diag(p.R)
        D = sp.eye(N) - sp.eye(N, k=-1)        # u_k - u_{k-1}, u_{-1} = the last input
        H_u = sp.kron(sp.eye(N), R) + sp.kron(D.T @ D, np.diag(p.R_rate))
        H = sp.block_diag([sp.kron(sp.eye(N), Q), H_u,
                           p.p_omega * sp.eye(nw), p.track_slack_weight * sp.eye(N),
                           p.barrier_slack_weight * sp.eye(nw)],
                          format="csc")
        self._P = 2.0 * H + 1e-6 * sp.eye(nz, format="csc")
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
                    rows.append(NX * k + i); cols.append(self._iu + NU * k + j)
        self._n_dyn = len(rows)
        # barrier rows (k, i): d/d(s_{k+1}, ey_{k+1}), d/d(s_k, ey_k) (k > 0), d/d omega_ki
        rc = nxv
        for k in range(N):
            for i in range(M):
                r = rc + k * M + i
                rows += [r, r]; cols += [NX * k + 4, NX * k + 5]
                if k > 0:
                    rows += [r, r]; cols += [NX * (k - 1) + 4, NX * (k - 1) + 5]
                rows.append(r); cols.append(self._iw + k * M + i)
                rows.append(r); cols.append(self._inu + k * M + i)
        self._n_cbf = len(rows) - self._n_dyn
        # soft track bounds, then simple bounds on u, vx, omega, eps
        rt = rc + nw
        for k in range(N):
            rows += [rt + 2 * k, rt + 2 * k, rt + 2 * k + 1, rt + 2 * k + 1]
            cols += [NX * k + 5, self._ie + k, NX * k + 5, self._ie + k]
        rb = rt + 2 * N
        simple = list(range(self._iu, self._iu + nuv)) + [NX * k for k in range(N)] + \
            list(range(self._iw, self._iw + nw)) + list(range(self._ie, self._ie + N)) + \
            list(range(self._inu, self._inu + nw))
        for j, c in enumerate(simple):
            rows.append(rb + j); cols.append(c)
        self.m = rb + len(simple)
        self._rows = {"cbf": rc, "track": rt, "bounds": rb}
        nnz = len(rows)
        coo = sp.coo_matrix((np.arange(1, nnz + 1, dtype=float), (rows, cols)), shape=(self.m, nz))
        csc = coo.tocsc()
        csc.sort_indices()
        self._perm = csc.data.astype(int) - 1
        v = np.zeros(nnz)
        idx = 0
        for k in range(N):
            v[idx:idx + NX] = 1.0
            idx += NX + (NX * NX if k > 0 else 0) + NX * NU
        self._vals = v
        tb = self._n_dyn + self._n_cbf
        v[tb:tb + 4 * N] = np.tile([1.0, 1.0, 1.0, -1.0], N)
        v[tb + 4 * N:] = 1.0
        A0 = csc.copy()
        A0.data = v[self._perm]
        lim = self.limits
        ey_lim = self.track.half_width - p.ey_margin
        lo = np.zeros(self.m)
        hi = np.zeros(self.m)
        lo[rc:rt], hi[rc:rt] = -np.inf, np.inf
        lo[rt:rb] = np.tile([-ey_lim, -np.inf], N)
        hi[rt:rb] = np.tile([np.inf, ey_lim], N)
        lo[rb:] = np.concatenate([np.tile(lim.u_min, N), np.full(N, lim.vx_min), np.zeros(nw),
                                  np.zeros(N), np.zeros(nw)])
        hi[rb:] = np.concatenate([np.tile(lim.u_max, N), np.full(N, lim.vx_max), np.ones(nw),
                                  np.full(N, np.inf), np.full(nw, np.inf)])
        self._lo0, self._hi0 = lo, hi
        q = np.zeros(nz)
        self.qp = SparseQP(self._P, q, A0, lo, hi, eps_abs=p.qp_eps, eps_rel=p.qp_eps,
                            max_iter=4000, polishing=p.polish)

    def _solve_sqp(self, x0, lin, ref, ods, oey, oc, actv, ur, u_prev):
        """SQP on OSQP: the barrier linearized at the iterate, the exact-cost Hessian (convex).

        Iterates until the step is below ``tol`` or ``max_iter``; returns (u, omega, X, info).
        """
        p, N, M = self.params, self.N, self.M
        v = self._vals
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
        lo, hi = self._lo0.copy(), self._hi0.copy()
        lo[:NX * N] = hi[:NX * N] = beq
        Q = np.asarray(p.Q)
        q = np.zeros(self.nz)
        q[:NX * N] = -2.0 * (ref * Q).ravel()
        q[self._iu:self._iu + NU] = -2.0 * np.asarray(p.R_rate) * u_prev
        q[self._iw:self._ie] = -2.0 * p.p_omega
        q[self._ie:self._inu] = 10.0 * p.track_slack_weight
        q[self._inu:] = 10.0 * p.barrier_slack_weight
        # iterate: states from the reference, omega = 1
        Xb = ref.copy()
        Wb = np.ones((N, M))
        rc = self._rows["cbf"]
        act_rows = np.flatnonzero(np.tile(actv > 0, N))
        t_total, nit, info = 0.0, 0, {"success": False, "status": "not solved", "nit": 0}
        z = None
        cb = self._n_dyn
        for it in range(max(1, int(p.max_iter))):
            Xprev = np.vstack([x0, Xb])               # x_0..x_N at the iterate
            ds = Xprev[:, 4][None, :] - ods           # (M, N+1): ego - opponent
            de = Xprev[:, 5][None, :] - oey
            hval = (oc * ds) ** 2 + de ** 2 - self._r2  # (M, N+1)
            dhs = 2 * oc ** 2 * ds                     # dh/ds
            # gradients of g_ki = h_i(x_{k+1}) - gamma w_ki h_i(x_k), k = 0..N-1, (N, M) each
            g1s, g1e = dhs[:, 1:].T, 2 * de[:, 1:].T
            gW = p.gamma * Wb
            g0s, g0e = -gW * dhs[:, :-1].T, -gW * 2 * de[:, :-1].T
            gw = -p.gamma * hval[:, :-1].T
            gval = hval[:, 1:].T - gW * hval[:, :-1].T
            rhs = (g1s * Xprev[1:, 4:5] + g1e * Xprev[1:, 5:6] + gw * Wb - gval
                   + g0s * Xprev[:-1, 4:5] + g0e * Xprev[:-1, 5:6])   # k = 0: x_0 is fixed
            rhs[0] -= g0s[0] * Xprev[0, 4] + g0e[0] * Xprev[0, 5]   # x_0 is not a variable
            lin_lo = rhs.ravel()
            off = actv <= 0          # absent opponents: free rows with zero coefficients
            for g_ in (g1s, g1e, g0s, g0e, gw):
                g_[:, off] = 0.0
            ones = np.ones_like(g1s)                                     # barrier slack
            first = np.column_stack([g1s[0], g1e[0], gw[0], ones[0]])    # (M, 4)
            rest = np.stack([g1s[1:], g1e[1:], g0s[1:], g0e[1:], gw[1:], ones[1:]],
                            axis=-1)                                     # (N-1, M, 6)
            vals = np.concatenate([first.ravel(), rest.ravel()])
            v[cb:cb + self._n_cbf] = vals
            lo_i = lo.copy()
            lo_i[rc + act_rows] = lin_lo[act_rows]
            zn, info = self.qp.solve(q=q, l=lo_i, u=hi, Ax=v[self._perm], accept_inaccurate=True)
            t_total += info["solve_time"]
            nit += 1
            if zn is None:
                z = None
                break
            Xn = zn[:NX * N].reshape(N, NX)
            Wn = zn[self._iw:self._ie].reshape(N, M)
            step = max(np.max(np.abs(Xn[:, [4, 5]] - Xb[:, [4, 5]])), np.max(np.abs(Wn - Wb)))
            z, Xb, Wb = zn, Xn, Wn
            if step < p.tol:
                break
        info = dict(info)
        info["solve_time"] = t_total
        info["nit"] = nit
        if z is None:
            return None, None, None, info
        u = z[self._iu:self._iw].reshape(N, NU)
        return u, Wb, Xb, info

    # ------------------------------------------------------------------ build once: nlpsol
    def _build(self) -> None:
        p, N, M = self.params, self.N, self.M
        veh = self.vehicle
        r2 = (veh.length + p.margin) ** 2 + (veh.width + p.margin) ** 2
        # parameters
        x0 = ca.SX.sym("x0", NX)
        Ap = ca.SX.sym("A", NX * NX, N)
        Bp = ca.SX.sym("B", NX * NU, N)
        Cp = ca.SX.sym("C", NX, N)
        xref = ca.SX.sym("xref", NX, N)
        ods = ca.SX.sym("ods", M, N + 1)      # opponents' s relative to the ego's s_0
        oey = ca.SX.sym("oey", M, N + 1)
        oc = ca.SX.sym("oc", M, N + 1)
        act = ca.SX.sym("act", M)
        uprev = ca.SX.sym("uprev", NU)
        # variables, stage-wise: u_k, omega_k (M), eps_k, x_{k+1}
        U, W, E, X = [], [], [], []
        w = []
        for k in range(N):
            U.append(ca.SX.sym(f"u{k}", NU))
            W.append(ca.SX.sym(f"w{k}", M))
            E.append(ca.SX.sym(f"e{k}"))
            X.append(ca.SX.sym(f"x{k + 1}", NX))
            w += [U[k], W[k], E[k], X[k]]
        Q = ca.diag(ca.DM(p.Q))
        R = ca.diag(ca.DM(p.R))
        J = 0
        g, lbg, ubg = [], [], []
        xk = x0
        ey_lim = self.track.half_width - p.ey_margin

        def h(xs, k):
            return (oc[:, k] * (ods[:, k] - xs[4])) ** 2 + (oey[:, k] - xs[5]) ** 2 - r2

        for k in range(N):
            Ak = ca.reshape(Ap[:, k], NX, NX)
            Bk = ca.reshape(Bp[:, k], NX, NU)
            g.append(X[k] - (Ak @ xk + Bk @ U[k] + Cp[:, k]))
            lbg += [0.0] * NX
            ubg += [0.0] * NX
            # CBF: h(x_{k+1}) - gamma omega h(x_k) >= 0, times the on/off flag
            g.append(act * (h(X[k], k + 1) - p.gamma * W[k] * h(xk, k)))
            lbg += [0.0] * M
            ubg += [ca.inf] * M
            # soft track bound
            g.append(ca.vertcat(X[k][5] + E[k], X[k][5] - E[k]))
            lbg += [-ey_lim, -ca.inf]
            ubg += [ca.inf, ey_lim]
            dx = X[k] - xref[:, k]
            J += ca.bilin(Q, dx, dx) + ca.bilin(R, U[k], U[k])
            du = U[k] - (uprev if k == 0 else U[k - 1])
            J += ca.bilin(ca.diag(ca.DM(p.R_rate)), du, du)
            J += p.p_omega * ca.sumsqr(1 - W[k])
            J += p.track_slack_weight * (E[k] ** 2 + 10.0 * E[k])
            xk = X[k]
        wv = ca.vertcat(*w)
        P = ca.vertcat(x0, ca.vec(Ap), ca.vec(Bp), ca.vec(Cp), ca.vec(xref), ca.vec(ods),
                       ca.vec(oey), ca.vec(oc), act, uprev)
        nlp = {"x": wv, "p": P, "f": J, "g": ca.vertcat(*g)}
        opts = {"print_time": False}
        if p.solver == "sqpmethod":
            qp_opts = {"error_on_fail": False}
            if p.qpsol == "osqp":
                qp_opts["osqp"] = {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6,
                                   "max_iter": 4000, "polish": True}
            elif p.qpsol == "qrqp":
                qp_opts["print_iter"] = False
                qp_opts["print_header"] = False
                qp_opts["print_info"] = False
            else:
                raise ValueError(f"MPCCBFParams.qpsol must be osqp or qrqp, got {p.qpsol!r}")
            opts.update({"qpsol": p.qpsol, "qpsol_options": qp_opts, "print_header": False,
                         "print_iteration": False, "print_status": False,
                         "max_iter": int(p.max_iter), "tol_pr": p.tol, "tol_du": p.tol,
                         "convexify_strategy": "regularize", "error_on_fail": False,
                         "hessian_approximation": "exact"})
        elif p.solver == "ipopt":
            opts.update({"ipopt": {"print_level": 0, "max_iter": 100 * int(p.max_iter),
                                   "tol": p.tol, "sb": "yes", "warm_start_init_point": "yes"},
                         "error_on_fail": False})
        else:
            opts.update({"structure_detection": "auto", "expand": True, "error_on_fail": False,
                         "equality": [bool(a == b) for a, b in zip(lbg, ubg)],
                         "fatrop": {"print_level": 0, "max_iter": 100 * int(p.max_iter),
                                    "tol": p.tol}})
        self.solver = ca.nlpsol("mpc_cbf", p.solver, nlp, opts)
        self._nw = wv.numel()
        self._lbg = np.array(lbg, dtype=float)
        self._ubg = np.array(ubg, dtype=float)
        stage = NU + M + 1 + NX
        self._stage = stage
        lbw, ubw = [], []
        lim = self.limits
        for _ in range(N):
            lbw += list(lim.u_min) + [0.0] * M + [0.0] + [lim.vx_min] + [-np.inf] * (NX - 1)
            ubw += list(lim.u_max) + [1.0] * M + [np.inf] + [lim.vx_max] + [np.inf] * (NX - 1)
        self._lbw = np.array(lbw)
        self._ubw = np.array(ubw)

    # ------------------------------------------------------------------ online
    def reset(self) -> None:
        """Forget the warm start and the counters."""
        self.fallback.reset()
        if hasattr(self, "qp"):
            self.qp.reset()
        self._w0 = None
        self._lam_g = None
        self.n_failures = 0
        self.n_solves = 0
        self.n_relaxed = 0

    def reset_warm_start(self) -> None:
        """Forget the previous solution (keeps the counters)."""
        self._w0 = None
        self._lam_g = None

    def _unpack(self, wv):
        st = np.asarray(wv, dtype=float).reshape(self.N, self._stage)
        u = st[:, :NU]
        om = st[:, NU:NU + self.M]
        x = st[:, NU + self.M + 1:]
        return u, om, x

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
            ``(s, e_y, v_x)`` of the opponents in range at the current time (at most
            ``max_opponents``; the nearest are kept); constant-speed predictions.
        u_prev : array_like, shape (2,), optional
            The input applied at the last step (for the input-rate cost); default zeros.

        Returns
        -------
        SolveResult
            With ``x`` ((N+1, 6), cumulative ``s``), ``u`` ((N, 2)), ``omega`` ((N, M)) and
            ``h`` ((N+1, n), the barrier along the prediction).
        """
        p, N, M = self.params, self.N, self.M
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
        if len(o) > M:
            keep = np.argsort(np.abs(self.track.signed_ds(o[:, 0], s0)))[:M]
            o = o[keep]
        n = len(o)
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
        if p.solver == "osqp-sqp":
            u, om, X, info = self._solve_sqp(x0, lin, ref, ods, oey, oc, actv, ur, up)
            ok = info["success"]
            status, dt, nit, cost = info["status"], info["solve_time"], info["nit"], info["cost"]
        else:
            P = np.concatenate([x0, lin.A.transpose(0, 2, 1).reshape(N, -1).T.ravel(order="F"),
                                lin.B.transpose(0, 2, 1).reshape(N, -1).T.ravel(order="F"),
                                lin.C.T.ravel(order="F"), ref.T.ravel(order="F"),
                                ods.ravel(order="F"), oey.ravel(order="F"),
                                oc.ravel(order="F"), actv, up])
            args = dict(x0=self._warm(x0, ref, ur), p=P, lbx=self._lbw, ubx=self._ubw,
                        lbg=self._lbg, ubg=self._ubg)
            if self._lam_g is not None:
                args["lam_g0"] = self._lam_g
            t0 = time.perf_counter()
            sol = self.solver(**args)
            dt = time.perf_counter() - t0
            stats = self.solver.stats()
            wv = np.asarray(sol["x"]).ravel()
            ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(wv)))
            u, om, X = self._unpack(wv)
            status, nit, cost = str(stats.get("return_status", "")), \
                int(stats.get("iter_count", -1)), float(sol["f"])
            self._w0 = wv if ok else None
            self._lam_g = np.asarray(sol["lam_g"]).ravel() if ok else None
        self.n_solves += 1
        res = SolveResult(success=bool(ok), status=status, solve_time=dt, nit=nit,
                          cost=cost if ok else np.nan, fallback="")
        if X is None:
            res.success = False
            return res
        Xfull = np.vstack([x0, X])
        # the barrier along the prediction, and the worst violation of eq. (8)'s CBF rows
        hv = ((oc * (ods - Xfull[:, 4][None, :])) ** 2 + (oey - Xfull[:, 5][None, :]) ** 2
              - self._r2)                                          # (M, N+1)
        cbf = hv[:, 1:] - p.gamma * om.T * hv[:, :-1]
        viol = float(np.max(-cbf[actv > 0], initial=0.0))
        res.constraint_violation = viol
        res.barrier_relaxed = bool(viol > p.barrier_tol)
        if res.barrier_relaxed:
            if p.solver == "osqp-sqp" and res.success:
                self.n_relaxed += 1          # best effort under a penalized barrier slack
                res.status = f"{status}; barrier relaxed by {viol:.2g}"
            else:
                res.success = False
                res.status = f"{status}; barrier violated by {viol:.2g}"
        Xfull[:, 4] += s0
        res.x = Xfull
        res.u = u
        res.omega = om[:, :n]
        res.h = hv[:n].T
        return res

    def _warm(self, x0, ref, ur):
        """Initial guess: the previous solution's inputs and ratios shifted by one stage (its
        states were in the last step's ``s`` frame, so the states come from the reference),
        else the planned inputs."""
        N, M = self.N, self.M
        st = np.zeros((N, self._stage))
        if self._w0 is not None:
            prev = self._w0.reshape(N, self._stage)
            st[:-1, :NU + M + 1] = prev[1:, :NU + M + 1]
            st[-1, :NU + M + 1] = prev[-1, :NU + M + 1]
        else:
            st[:, :NU] = ur
            st[:, NU:NU + M] = 1.0
        st[:, NU + M + 1:] = ref
        return st.ravel()

    def action(self, res: SolveResult, vx: float):
        """The input to apply for a result: its first input, or the counted fallback."""
        if res.success:
            self.fallback.store(res.u)
            return np.clip(res.u[0], self.limits.u_min, self.limits.u_max), ""
        self.n_failures += 1
        u, kind = self.fallback.input(vx)
        res.fallback = kind
        return u, kind
