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
started from its previous solution shifted.  Each is a backend class behind that one option
(:attr:`MPCCBF.backend`): the condensed DAQP form in
:mod:`racepaper.controllers.mpc_cbf_condensed`, the sparse OSQP form and the problem record in
:mod:`racepaper.controllers.mpc_cbf_sparse`, the ``nlpsol`` ones in
:mod:`racepaper.controllers.mpc_cbf_nlp`.  A failed solve
applies the previous solution shifted, then braking, and is counted.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from ..dynamics import LinearModel, VehicleModel
from ..params import NU, NX, Limits, MPCCBFParams, VehicleParams
from ..results import SolveResult, timed
from .base import Fallback
from .mpc_cbf_condensed import CondensedSQPBackend
from .mpc_cbf_nlp import NLPBackend, NLPProblem
from .mpc_cbf_sparse import SparseSQPBackend

__all__ = ["MPCCBF"]


#: The unit vector of ``s`` in the state (the model written in ``s`` relative to ``s_0``).
_E_S = np.eye(NX)[4]
_E_S.flags.writeable = False
#: ``np.max`` without its Python wrapper (the same reduction).
_max = np.maximum.reduce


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
        if p.solver not in ("sqp", "sqpmethod", "ipopt"):
            raise ValueError(f"MPCCBFParams.solver must be sqp, sqpmethod or ipopt, "
                             f"got {p.solver!r}")
        if p.qp_solver not in ("daqp", "osqp"):
            raise ValueError(f"MPCCBFParams.qp_solver must be daqp or osqp, got {p.qp_solver!r}")
        if p.linearize_on not in ("plan", "previous"):
            raise ValueError(f"MPCCBFParams.linearize_on must be plan or previous, "
                             f"got {p.linearize_on!r}")
        if p.footprint_heading not in ("prediction", "reference"):
            raise ValueError(f"MPCCBFParams.footprint_heading must be prediction or "
                             f"reference, got {p.footprint_heading!r}")
        if len(p.prediction_growth) != 2 or min(p.prediction_growth) < 0:
            raise ValueError(f"MPCCBFParams.prediction_growth must be two rates >= 0 [m/s], "
                             f"got {p.prediction_growth!r}")
        if int(p.max_opponents) < 1:
            raise ValueError(f"MPCCBFParams.max_opponents must be >= 1, got {p.max_opponents}")
        self.N = int(p.N)
        self.max_opponents = int(p.max_opponents)
        self.dt = self.model.dt
        self._tk = np.arange(self.N + 1) * self.dt          # t_k of x_0 .. x_N
        self._tk.flags.writeable = False
        p.barrier_constants(self.vehicle)              # an unknown barrier shape fails here
        p.margin_at(0.0)                               # a bad margin_slow fails here
        self._margin_now = None
        self._set_margin(p.margin)
        if p.solver != "sqp":
            backend = NLPBackend
        else:
            backend = CondensedSQPBackend if p.qp_solver == "daqp" else SparseSQPBackend
        self.backend = backend(self)
        """How eq. (8) is solved (:attr:`MPCCBFParams.solver`, :attr:`MPCCBFParams.qp_solver`):
        :class:`~racepaper.controllers.mpc_cbf_condensed.CondensedSQPBackend` (default),
        :class:`~racepaper.controllers.mpc_cbf_sparse.SparseSQPBackend` or
        :class:`~racepaper.controllers.mpc_cbf_nlp.NLPBackend`."""
        self._problems = {M: self.backend.build(M) for M in range(1, self.max_opponents + 1)}
        self.model.prepare_track_linearization(track, self.N)   # compiled now, not mid-race
        self.fallback = Fallback(self.limits, self.dt)
        self.reset()

    def _set_margin(self, margin: float) -> None:
        """The barrier's clearance from now on (:meth:`MPCCBFParams.margin_at` at the ego's
        speed, set at each :meth:`solve`) and its constant shape (None: heading-dependent)."""
        if margin == self._margin_now:
            return
        self._margin_now = margin
        rho2, r2 = self.params.barrier_constants(self.vehicle, margin=margin)
        self._shape_const = None if self.params.barrier == "footprint" \
            else (float(rho2), float(r2))

    def _shape(self, epsi, grow=None):
        """``(rho^2, r^2)`` of the barrier at the ego's heading errors ``epsi`` (N+1,)
        (:meth:`racepaper.params.MPCCBFParams.barrier_constants`): floats for a shape without
        heading dependence, else (N+1,) arrays; with ``grow`` (``(g_s, g_e)``, each (M, N+1))
        the semi-axes along ``s`` and ``e_y`` grown by them, (M, N+1) arrays."""
        if self._shape_const is not None and grow is None:
            return self._shape_const              # circle, ellipse: no heading dependence
        if self._shape_const is not None:
            rho2, r2 = self._shape_const
        else:
            rho2, r2 = self.params.barrier_constants(self.vehicle, epsi, self._margin_now)
            rho2 = np.broadcast_to(rho2, np.shape(epsi))
            r2 = np.broadcast_to(r2, np.shape(epsi))
            if grow is None:
                return rho2, r2
        a_e = np.sqrt(r2) + grow[1]                # semi-axis along e_y, (M, N+1)
        a_s = np.sqrt(r2 / rho2) + grow[0]         # along s
        return (a_e / a_s) ** 2, a_e * a_e

    @staticmethod
    def _by_step(v):
        """A shape constant as :meth:`_barrier_lin` broadcasts it, against (N+1, M)."""
        v = np.asarray(v)
        return v.T if v.ndim == 2 else (v[:, None] if v.ndim == 1 else v)

    def _barrier_shape(self, epsi, grow=None):
        """``(rho^2, r^2)`` at the heading errors ``epsi`` (N+1,) as :meth:`_barrier_lin`
        broadcasts them against (N+1, M): floats, or arrays of shape (N+1, 1) or (N+1, M)."""
        rho2, r2 = self._shape(epsi, grow)
        if not isinstance(rho2, float):
            rho2, r2 = self._by_step(rho2), self._by_step(r2)
        return rho2, r2

    def _barrier_lin(self, Xp, Wb, ods, oey, oc, on, grow=None):
        """The barrier rows ``h_i(x_{k+1}) - gamma w_ki h_i(x_k) >= 0`` linearized at the
        iterate ``Xp`` (``x_0 .. x_N``, (N+1, 6)) and ``Wb`` (N, M): the gradients on
        ``s_{k+1}, e_y,k+1, s_k, e_y,k, w_ki`` and the rows' values there, each (N, M).
        ``x_0`` is not a variable (its gradients are 0); the opponents not ``on`` get zero
        gradients (their rows are left free by the caller); ``grow`` as :meth:`_shape`."""
        gam = self.params.gamma
        rho2, r2 = self._barrier_shape(Xp[:, 3], grow)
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

    def _cbf_values(self, X, W, ods, oey, oc, grow=None):
        """The barrier ``h`` (M, N+1) along ``X`` (``x_0 .. x_N``) and eq. (8)'s CBF rows
        ``h(x_{k+1}) - gamma w_k h(x_k)`` (M, N) with ``W`` (N, M); ``grow`` as
        :meth:`_shape`."""
        rho2, r2 = self._shape(X[:, 3], grow)
        h = (rho2 * (oc * (ods - X[:, 4][None, :])) ** 2
             + (oey - X[:, 5][None, :]) ** 2 - r2)
        return h, h[:, 1:] - self.params.gamma * W.T * h[:, :-1]

    def reset(self) -> None:
        """Forget the warm starts and the counters (every problem starts cold)."""
        self.fallback.reset()
        for b in self._problems.values():
            b.reset()
        self.n_failures = 0
        self.n_solves = 0
        self.n_relaxed = 0
        # solves by their number of SQP iterations: a cap of m iterations would have changed
        # none of them if none took more than m (RacingStrategy.divergences)
        self.sqp_iterations: Counter = Counter()
        self._last = None

    def stats(self) -> dict[str, int]:
        """Failures (a fallback applied), solves whose barrier was relaxed by its penalized
        slack, and the fallbacks since the last :meth:`reset`."""
        return {"failures": int(self.n_failures), "barrier_relaxed": int(self.n_relaxed),
                **self.fallback.stats()}

    def reset_warm_start(self) -> None:
        """Forget the previous solution (the ``nlpsol`` warm starts and the prediction
        :attr:`MPCCBFParams.linearize_on` uses; keeps the counters)."""
        self._last = None
        for b in self._problems.values():
            if isinstance(b, NLPProblem):
                b.w0 = None
                b.lam_g = None

    @timed
    def solve(self, x, x_ref, u_ref=None, opponents=None, u_prev=None,
              predicted=None) -> SolveResult:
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
        predicted : array_like of bool, shape (n,), optional
            Which opponents' futures are only predicted (:attr:`racepaper.sim.Opponent.predicted`):
            their barriers grow along the horizon by
            :attr:`racepaper.params.MPCCBFParams.prediction_growth`.  Default: none (the paper's
            opponents, whose constant-speed future is exact).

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
        self._set_margin(p.margin_at(float(x[0])))    # the barrier's clearance at this speed
        xr = np.asarray(x_ref, dtype=float)[:N + 1].copy()
        if xr.shape[0] < N + 1:
            xr = np.vstack([xr, np.repeat(xr[-1:], N + 1 - xr.shape[0], axis=0)])
        ur = np.zeros((N, NU)) if u_ref is None else np.asarray(u_ref, dtype=float)[:N]
        if ur.shape[0] < N:
            ur = np.vstack([ur, np.repeat(ur[-1:], N - ur.shape[0], axis=0)])
        xl = xr[:N].copy()
        xl[0] = x
        # the heading of x_1..x_N the footprint bound is linearized at (footprint_heading)
        epsi_bar = xr[1:N + 1, 3].copy()
        if self._last is not None and (p.linearize_on == "previous"
                                       or p.footprint_heading == "prediction"):
            X_last, U_last = self._last            # the last step's prediction, one step on
            # only if it predicted this step (not a step or more skipped in between)
            if abs(X_last[1, 4] - s0) < 0.5 * max(abs(x[0]), 1.0) * self.dt:
                if p.linearize_on == "previous":
                    xl[1:] = X_last[2:N + 1]
                    ur = np.vstack([U_last[1:], U_last[-1:]])
                if p.footprint_heading == "prediction":
                    epsi_bar[:N - 1] = X_last[2:N + 1, 3]
                    epsi_bar[N - 1] = X_last[N, 3]
        # linearize at v_x >= 0.1 m/s: at v_x = vy = wz = 0 the slip angles' atan2 has no
        # derivative (NaN Jacobians; measured: a follow reference at standstill did this)
        xl[:, 0] = np.maximum(xl[:, 0], 0.1)
        # the curvature is evaluated inside every sub-step, as the simulator does; the model is
        # then written in s relative to s0: x+ - s0 e_s = A (x - s0 e_s) + B u + C_rel
        lin = self.model.linearize_on_track(self.track, xl, ur)
        lin = LinearModel(lin.A, lin.B, lin.C + s0 * (lin.A[:, :, 4] - _E_S))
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
        tk = self._tk
        if n:
            ds0 = np.asarray(self.track.signed_ds(o[:, 0], s0), dtype=float)
            ods[:n] = ds0[:, None] + o[:, 2:3] * tk[None, :]
            oey[:n] = o[:, 1:2]
            actv[:n] = 1.0
            if p.metric_ds:
                # arc length at the cars' mean offset: ds (1 - kappa e_y) on a curve
                kap_o = np.asarray(self.track.curvature(s0 + ods[:n]), dtype=float)
                ey_mid = 0.5 * (oey[:n] + xr[:, 5][None, :])
                oc[:n] = np.minimum(np.maximum(1.0 - kap_o * ey_mid, 0.2), 2.0)   # np.clip
        grow = None
        if predicted is not None and n:
            pred = np.asarray(predicted, dtype=bool).reshape(-1)
            if pred.shape != (n,):
                raise ValueError(f"predicted has {pred.size} flags for {n} opponents")
            g_s, g_e = (float(v) for v in p.prediction_growth)
            if pred.any() and (g_s or g_e):
                on_pred = np.zeros((M, 1))
                on_pred[:n, 0] = pred
                tg = np.minimum(tk, float(p.prediction_growth_until))
                grow = (on_pred * (g_s * tg)[None, :], on_pred * (g_e * tg)[None, :])
        u, om, X, info = self.backend.solve(b, x0, lin, ref, ods, oey, oc, actv, ur, up, grow,
                                            epsi_bar=epsi_bar)
        ok = info["success"]
        status, dt, nit, cost = info["status"], info["solve_time"], info["nit"], info["cost"]
        self.n_solves += 1
        self.sqp_iterations[int(nit)] += 1
        res = SolveResult(success=bool(ok), status=status, solve_time=dt, nit=nit,
                          cost=cost if ok else np.nan, fallback="")
        self._last = None
        if X is None:
            res.success = False
            return res
        Xfull = np.vstack([x0, X])
        # the barrier along the prediction, and the worst violation of eq. (8)'s CBF rows
        hv, cbf = info.get("barrier") or self._cbf_values(Xfull, om, ods, oey, oc, grow)
        viol = float(_max(-cbf[actv > 0], axis=None, initial=0.0))   # np.max, unwrapped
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
