"""Tracking controllers for the first laps: a PID and an LTI-MPC on the centre line.

Both drive at a target speed along a constant lateral offset (the centre line by default);
their closed-loop laps are the initial data of the Learning MPC.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..dynamics import VehicleModel
from ..params import NU, NX, Limits, PIDParams, TrackingMPCParams
from ..qp import SparseQP
from ..results import SolveResult, timed
from ..sim import ControlAction, RaceState
from .base import Fallback

__all__ = ["PIDController", "TrackingMPC"]


class PIDController:
    """Proportional steering and speed control: ``delta = -k_ey (e_y - e_y,t) - k_epsi e_psi``,
    ``a = k_v (v_t - v_x)``, both clipped to the input bounds.

    Parameters
    ----------
    params : PIDParams, optional
        Gains and targets.
    limits : Limits, optional
        Input bounds.
    """

    def __init__(self, params: PIDParams | None = None, limits: Limits | None = None):
        self.params = params or PIDParams()
        self.limits = limits or Limits()

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    def control(self, state: RaceState) -> ControlAction:
        """Input for the current state."""
        p, x = self.params, state.x
        delta = -p.k_ey * (x[5] - p.ey_target) - p.k_epsi * x[3]
        a = p.k_v * (p.v_target - x[0])
        u = np.clip([a, delta], self.limits.u_min, self.limits.u_max)
        return ControlAction(u=u, mode="pid")


class TrackingMPC:
    """LTI-MPC that tracks the target speed and lateral offset, solved by OSQP.

    Model: the exact linearization of one control period of
    :class:`racepaper.dynamics.VehicleModel` at straight driving at the target speed,
    ``x+ = A x + B u + c(kappa_k)``, where the affine term is evaluated at the curvature
    ``kappa_k`` the prediction reaches at step ``k`` (a curvature feed-forward; ``A`` and ``B``
    stay constant, so the problem is an LTI-MPC).  ``s`` is expressed relative to the current
    position inside the QP.

    Cost: ``sum_{k=1..N} ||x_k - r||_Q^2 + sum_{k=0..N-1} ||u_k||_R^2`` with
    ``r = [v_t, 0, 0, 0, *, e_y,t]``; constraints: dynamics, ``x_0 = x``, input bounds.
    The QP is built once; each step only updates the initial state and the affine terms.

    Parameters
    ----------
    track : racepaper.track.Track
        The track (for the curvature along the prediction).
    params : TrackingMPCParams, optional
        Horizon, weights, target.
    limits : Limits, optional
        Input bounds.
    model : VehicleModel, optional
        The vehicle model to linearize.
    """

    def __init__(self, track, params: TrackingMPCParams | None = None, limits: Limits | None = None,
                 model: VehicleModel | None = None):
        self.track = track
        self.params = p = params or TrackingMPCParams()
        self.limits = lim = limits or Limits()
        self.model = model or VehicleModel()
        self.dt = self.model.dt
        N = self.N = int(p.N)
        self.x_bar = np.array([p.v_target, 0, 0, 0, 0, 0], dtype=float)
        self.u_bar = np.zeros(NU)
        lin = self.model.linearize(self.x_bar, self.u_bar, 0.0)
        self.A, self.B = lin.A, lin.B
        nxv, nuv = NX * N, NU * N
        self._nxv = nxv
        Q = np.diag(p.Q)
        R = np.diag(p.R)
        P = sp.block_diag([sp.kron(sp.eye(N), Q), sp.kron(sp.eye(N), R)], format="csc")
        self.r = np.array([p.v_target, 0, 0, 0, 0, p.ey_target], dtype=float)
        q = np.concatenate([np.tile(-Q @ self.r, N), np.zeros(nuv)])
        # Equalities: x_{k+1} - A x_k - B u_k = c_k  (x_0 given: moved to the right-hand side)
        Ax_ = sp.eye(nxv) - sp.kron(sp.eye(N, k=-1), self.A)
        Bu_ = -sp.kron(sp.eye(N), self.B)
        Aeq = sp.hstack([Ax_, Bu_])
        Aineq = sp.hstack([sp.csc_matrix((nuv, nxv)), sp.eye(nuv)])
        Acon = sp.vstack([Aeq, Aineq], format="csc")
        self._ulo = np.tile(lim.u_min, N)
        self._uhi = np.tile(lim.u_max, N)
        beq = np.zeros(nxv)
        self.qp = SparseQP(P, q, Acon, np.concatenate([beq, self._ulo]),
                           np.concatenate([beq, self._uhi]), eps_abs=p.eps, eps_rel=p.eps,
                           max_iter=p.max_iter)
        # affine term as a function of curvature: c(kappa) = F(x_bar, u_bar, kappa) - A x_bar - B u_bar
        self._c_cache: dict[float, np.ndarray] = {}
        self.fallback = Fallback(lim, self.dt)
        self.reset()

    def reset(self) -> None:
        """Forget the previous solution, the solver's warm start and the fallback counters."""
        self.fallback.reset()
        self.qp.reset()
        self._s_pred = None
        self.n_failures = 0

    def _affine_terms(self, s0: float) -> np.ndarray:
        """Affine terms c_k for k = 0..N-1 at the curvature along the predicted path."""
        if self._s_pred is None:
            s_k = s0 + self.params.v_target * self.dt * np.arange(self.N)
        else:
            s_k = s0 + self._s_pred
        kap = np.asarray(self.track.curvature(s_k), dtype=float)
        c = np.empty((self.N, NX))
        for k, kk in enumerate(kap):
            ck = self._c_cache.get(float(kk))
            if ck is None:   # a track has a handful of curvatures: evaluate each once
                ck = self._c_cache[float(kk)] = (self.model.discrete(self.x_bar, self.u_bar, kk)
                                                 - self.A @ self.x_bar)
            c[k] = ck
        return c

    @timed
    def solve(self, x) -> SolveResult:
        """Solve the tracking QP from state ``x`` (``s`` may be cumulative)."""
        x = np.asarray(x, dtype=float)
        s0 = x[4]
        xr = x.copy()
        xr[4] = 0.0
        c = self._affine_terms(s0)
        beq = c.reshape(-1).copy()
        beq[:NX] += self.A @ xr
        lo = np.concatenate([beq, self._ulo])
        hi = np.concatenate([beq, self._uhi])
        z, info = self.qp.solve(l=lo, u=hi)
        res = SolveResult(**info, fallback="")
        if z is not None:
            X = np.vstack([xr, z[: self._nxv].reshape(self.N, NX)])
            X[:, 4] += s0
            res.x = X
            res.u = z[self._nxv:].reshape(self.N, NU)
        return res

    def control(self, state: RaceState) -> ControlAction:
        """Solve and return the first input (or a fallback input, counted, on failure)."""
        res = self.solve(state.x)
        if res.success:
            u = np.clip(res.u[0], self.limits.u_min, self.limits.u_max)
            self.fallback.store(res.u)
            # predicted s relative to the next state's s, for the next curvature lookup
            self._s_pred = res.x[1:, 4] - res.x[1, 4]
        else:
            self.n_failures += 1
            u, kind = self.fallback.input(state.x[0])
            res.fallback = kind
            self._s_pred = None
        return ControlAction(u=u, mode="mpc", solve_ms=1e3 * res.solve_time, success=res.success,
                             info={"result": res})
