"""Learning MPC for time-optimal laps (Rosolia & Borrelli), the paper's Sec. II-B.

Data.  Every closed-loop step (of the tracking laps too) is stored through :meth:`LMPC.observe`.
A *lap* ``j`` is the stretch of the history between the finish-line crossings ``s = jL`` and
``(j+1)L``; its points carry the cost-to-go ``q`` = number of steps until the first step at or
after the crossing of ``(j+1)L`` (so the time to finish the lap, in steps).  The stored view of
lap ``j`` also includes the points recorded *after* its finish (with ``s`` expressed in lap
``j``'s coordinates, i.e. ``s_rel > L``, and ``q <= 0``), so a terminal state predicted past the
finish line still lands inside the safe set; when the ego crosses the line, its own ``s`` is
re-expressed in the new lap and the safe set follows.

Online.  At each step, from each of the last ``k`` laps the ``n_points`` consecutive stored points
nearest (in ``s``) to the previous plan's terminal state are selected; the terminal constraint
``x_N = sum_j lambda_j x_j + sigma``, ``lambda >= 0``, ``sum lambda = 1`` puts the end of the plan in
their convex hull, and the cost ``sum_j lambda_j q_j + sum ||u_k||_R^2 + sum ||u_k - u_{k-1}||_Rd^2 +
w ||sigma||^2`` (+ soft track bounds) is minimised under the local LTV model: the kinematic rows
from the exact linearization of :class:`racepaper.dynamics.VehicleModel` with the track's
curvature evaluated inside every 1 ms sub-step (:meth:`~racepaper.dynamics.VehicleModel.linearize_on_track`:
a step across a segment boundary is predicted as the simulator drives it; frozen at the step's
start, e_psi was off by up to 0.35 rad there and the laps plateaued 11 % above the OCP; its
derivatives see when a boundary is crossed, :attr:`racepaper.params.LMPCParams.boundary_width`),
the (vx, vy, wz) rows
identified by weighted least squares from the stored data nearest each linearization point (the
paper's eq. (4)); if too few data are near, the exact rows are used instead.  The inputs are kept
in a trust region ``|u_k - ubar_k| <= u_trust`` around the linearization inputs (the shifted
previous plan): the LTV model is only local, and without it the QP exploits its error in the
steering (see :attr:`racepaper.params.LMPCParams.u_trust`).  The QP is built once
for its fixed size and re-solved every step (:attr:`racepaper.params.LMPCParams.qp_solver`): by
default condensed, the states eliminated, on DAQP hot-started from its last working set
(:mod:`racepaper.controllers.lmpc_condensed`); or in the sparse form here, on PIQP (an
interior-point solver) or OSQP, each step updating the matrix values and vectors.  A failed
solve applies the previous plan shifted, then braking, and is counted.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..dynamics import VehicleModel
from ..params import NU, NX, Limits, LMPCParams
from ..qp import InteriorPointQP, SparseQP
from ..results import SolveResult, timed
from ..sim import ControlAction, RaceState
from ..sysid import identify_local
from .base import Fallback, footprint_rows
from .lmpc_condensed import CondensedLMPCQP

__all__ = ["LMPC", "LapData", "LapSchedule"]


class LapData:
    """One stored lap: states with ``s`` relative to the lap's start, inputs, cost-to-go."""

    def __init__(self, x: np.ndarray, u: np.ndarray, q: np.ndarray, lap: int, lap_steps: int):
        self.x = x
        """States, shape (n, 6), ``s`` relative to the lap's start line (may exceed L at the end)."""
        self.u = u
        """Inputs applied at those states, shape (n, 2)."""
        self.q = q
        """Cost-to-go in steps (time to finish the lap / dt), shape (n,)."""
        self.lap = lap
        """Lap index (finish-line crossings before it)."""
        self.lap_steps = lap_steps
        """Steps the lap took (the cost-to-go of its first point)."""


class LMPC:
    """Learning MPC built once for its maximum size, re-solved as a QP every step.

    Parameters
    ----------
    track : racepaper.track.Track
        The track.
    params : LMPCParams, optional
        Horizon, safe-set size, weights.
    limits : Limits, optional
        Input and speed bounds.
    model : VehicleModel, optional
        The vehicle model (linearization and exact rows).
    """

    def __init__(self, track, params: LMPCParams | None = None, limits: Limits | None = None,
                 model: VehicleModel | None = None):
        self.track = track
        self.params = p = params or LMPCParams()
        self.limits = limits or Limits()
        self.model = model or VehicleModel()
        self.dt = self.model.dt
        self.L = float(track.lap_length)
        self.N = int(p.N)
        self.n_ss = int(p.n_laps) * int(p.n_points)
        self.ey_max = track.half_width - p.ey_margin
        self._build_qp()
        # the LTV model's function (compiled on first use): built now, not in the first solve
        self.model.prepare_track_linearization(track, self.N, p.boundary_width)
        self.fallback = Fallback(self.limits, self.dt)
        self._hist_x: list[np.ndarray] = []
        self._hist_u: list[np.ndarray] = []
        self.laps: list[LapData] = []
        self._last_lap, self._since_cross = None, 0
        self.learning = True
        """Store every step driven and let finished laps join the safe set (offline data
        collection).  False: the safe set stays the laps stored so far (racing with the
        offline data, as in the paper)."""
        self.reset()

    # ------------------------------------------------------------------ data
    def observe(self, x, u) -> None:
        """Store one closed-loop step (state with cumulative ``s`` and the applied input)."""
        x = np.asarray(x, dtype=float).copy()
        self._hist_x.append(x)
        self._hist_u.append(np.asarray(u, dtype=float).copy())
        lap = int(np.floor(x[4] / self.L + 1e-12))
        if lap != self._last_lap:
            self._last_lap, self._since_cross = lap, 0
        self._since_cross += 1
        # lap views change only at a crossing and while the last lap's extension grows
        if self._since_cross <= self.N + int(self.params.n_points) + 6:
            self._refresh_laps()

    def observe_many(self, X, U) -> None:
        """Store many closed-loop steps at once: the same data and lap views as :meth:`observe`
        called row by row, the views rebuilt once instead of after each step (building a
        racer from 3,000 stored steps: 0.65 s less).

        Parameters
        ----------
        X : array_like, shape (n, 6)
            States with cumulative ``s``, in the order driven.
        U : array_like, shape (n, 2)
            The inputs applied at those states.
        """
        X = np.array(X, dtype=float, ndmin=2)
        U = np.array(U, dtype=float, ndmin=2)
        if X.shape[1:] != (NX,) or U.shape[1:] != (NU,) or len(X) != len(U):
            raise ValueError(f"observe_many needs X of shape (n, {NX}) and U of shape "
                             f"(n, {NU}) with the same n, got {X.shape} and {U.shape}")
        if len(X) == 0:
            return
        self._hist_x.extend(X)                # rows of fresh arrays: views of X, not aliases
        self._hist_u.extend(U)                # of the caller's data
        for lap in np.floor(X[:, 4] / self.L + 1e-12).astype(int).tolist():
            if lap != self._last_lap:
                self._last_lap, self._since_cross = lap, 0
            self._since_cross += 1
        # what the row-by-row refreshes leave: the views of every lap completed so far (a
        # refresh skipped for a long stretch without a crossing would give the same views)
        self._refresh_laps()

    def _refresh_laps(self, s_now: float | None = None) -> None:
        """(Re)build the lap views: completed laps and their extensions past the finish.

        A lap is complete once the history, or the current position ``s_now``, is in a later lap.
        """
        if not self._hist_x:
            return
        X = np.asarray(self._hist_x)
        U = np.asarray(self._hist_u)
        lap_idx = np.floor(X[:, 4] / self.L + 1e-12).astype(int)
        first = lap_idx[0]
        last = lap_idx[-1] if s_now is None else max(lap_idx[-1],
                                                     int(np.floor(s_now / self.L + 1e-12)))
        completed = [j for j in range(first, last) if np.any(lap_idx == j)]
        laps = []
        for j in completed:
            start = int(np.argmax(lap_idx >= j))
            after = np.flatnonzero(lap_idx >= j + 1)      # first step at/after the crossing
            end = int(after[0]) if after.size else len(X)
            if j == first and X[start, 4] - j * self.L > 0.5:
                continue                                  # started mid-lap: not a full lap
            stop = min(len(X), end + self.N + int(self.params.n_points) + 5)
            xs = X[start:stop].copy()
            xs[:, 4] -= j * self.L
            q = (end - np.arange(start, stop)).astype(float)
            laps.append(LapData(xs, U[start:stop].copy(), q, j, end - start))
        self.laps = laps

    @property
    def ready(self) -> bool:
        """True once ``k`` complete laps are stored."""
        return len(self.laps) >= int(self.params.n_laps)

    # ------------------------------------------------------------------ QP structure
    def _build_qp(self) -> None:
        p, N, M = self.params, self.N, self.n_ss
        nxv, nuv = NX * N, NU * N
        # variable layout: [x_1..x_N | u_0..u_{N-1} | lambda (M) | sigma (6) | eps (N)]
        self._ix = 0
        self._iu = nxv
        self._il = nxv + nuv
        self._isg = self._il + M
        self._ie = self._isg + NX
        nz = self._ie + N
        self.nz = nz
        R = np.diag(p.R)
        Rd = np.diag(p.R_rate)
        # input cost + rate cost (the first rate term uses the last applied input: in q)
        H_u = sp.kron(sp.eye(N), R + 2 * Rd) - sp.kron(sp.eye(N, k=1) + sp.eye(N, k=-1), Rd)
        H_u = H_u.tolil()
        H_u[-NU:, -NU:] = R + Rd          # last input has only one rate term
        blocks = [sp.csc_matrix((nxv, nxv)), H_u.tocsc(), sp.csc_matrix((M, M)),
                  p.slack_weight * sp.eye(NX), p.track_slack_weight * sp.eye(N)]
        self._P = 2.0 * sp.block_diag(blocks, format="csc")
        self._P = self._P + 1e-8 * sp.eye(nz, format="csc")  # strictly convex (lambda, x)
        rows, cols = [], []
        # dynamics rows 0..nxv-1: x_{k+1} - A_k x_k - B_k u_k = C_k
        for k in range(N):
            r0 = NX * k
            for i in range(NX):
                rows.append(r0 + i)
                cols.append(self._ix + r0 + i)                  # I on x_{k+1}
            if k > 0:
                for i in range(NX):
                    for j in range(NX):
                        rows.append(r0 + i)
                        cols.append(self._ix + NX * (k - 1) + j)  # -A_k on x_k
            for i in range(NX):
                for j in range(NU):
                    rows.append(r0 + i)
                    cols.append(self._iu + NU * k + j)           # -B_k on u_k
        self._n_dyn_entries = len(rows)
        # terminal rows: x_N - SS lambda - sigma = 0
        rt = nxv
        for i in range(NX):
            rows.append(rt + i); cols.append(self._ix + NX * (N - 1) + i)
            for j in range(M):
                rows.append(rt + i); cols.append(self._il + j)
            rows.append(rt + i); cols.append(self._isg + i)
        # sum lambda = 1
        rs = rt + NX
        for j in range(M):
            rows.append(rs); cols.append(self._il + j)
        # lambda >= 0
        rl = rs + 1
        for j in range(M):
            rows.append(rl + j); cols.append(self._il + j)
        # input bounds
        ru = rl + M
        for j in range(nuv):
            rows.append(ru + j); cols.append(self._iu + j)
        # speed bounds on vx_k and soft lateral bounds: -ey_max <= ey_k + eps_k, ey_k - eps_k <= ey_max
        rv = ru + nuv
        for k in range(N):
            rows.append(rv + k); cols.append(self._ix + NX * k + 0)
        re_ = rv + N
        for k in range(N):
            rows += [re_ + 2 * k, re_ + 2 * k, re_ + 2 * k + 1, re_ + 2 * k + 1]
            cols += [self._ix + NX * k + 5, self._ie + k, self._ix + NX * k + 5, self._ie + k]
        rep = re_ + 2 * N
        for k in range(N):
            rows.append(rep + k); cols.append(self._ie + k)      # eps >= 0
        # the footprint's reach on the lateral rows: an e_psi entry on each (set every solve)
        n_before_epsi = len(rows)
        for k in range(N):
            rows += [re_ + 2 * k, re_ + 2 * k + 1]
            cols += [self._ix + NX * k + 3, self._ix + NX * k + 3]
        self._epsi_entries = n_before_epsi + np.arange(2 * N)
        m = rep + N
        self.m = m
        self._rows = (rt, rs, rl, ru, rv, re_, rep)
        nnz = len(rows)
        coo = sp.coo_matrix((np.arange(1, nnz + 1, dtype=float), (rows, cols)), shape=(m, nz))
        csc = coo.tocsc()
        csc.sort_indices()
        self._perm = csc.data.astype(int) - 1   # csc.data[i] = value of entry perm[i]
        self._vals = np.zeros(nnz)
        # constant entries
        v = self._vals
        idx = 0
        for k in range(N):
            v[idx:idx + NX] = 1.0
            idx += NX
            if k > 0:
                idx += NX * NX
            idx += NX * NU
        # where the LTV values go in the entry order (the loop above, row by row)
        per_k = [NX + (NX * NX if k > 0 else 0) + NX * NU for k in range(N)]
        starts = np.concatenate([[0], np.cumsum(per_k)[:-1]])
        self._A_entries = np.concatenate([starts[k] + NX + np.arange(NX * NX)
                                          for k in range(1, N)])
        self._B_entries = np.concatenate([starts[k] + NX + (NX * NX if k > 0 else 0)
                                          + np.arange(NX * NU) for k in range(N)])
        ss_entries = []
        for i in range(NX):
            v[idx] = 1.0
            ss_entries.append(np.arange(idx + 1, idx + 1 + M))
            v[idx + M + 1] = -1.0
            idx += M + 2
        self._ss_entries = np.concatenate(ss_entries)
        v[idx:n_before_epsi] = 1.0                    # sum, lambda>=0, bounds: ones
        v[n_before_epsi:] = 0.0                       # e_psi on the lateral rows: per solve
        eps_rows = np.arange(N)
        # soft bounds: ey + eps >= -ey_max ; ey - eps <= ey_max
        base = idx + M + M + nuv + N
        for k in eps_rows:
            v[base + 4 * k + 0] = 1.0
            v[base + 4 * k + 1] = 1.0
            v[base + 4 * k + 2] = 1.0
            v[base + 4 * k + 3] = -1.0
        self._A_template = csc
        A0 = csc.copy()
        A0.data = v[self._perm]
        self._bound_templates()
        lo, hi = self._bounds(np.zeros(nxv), np.zeros(NX))
        q = np.zeros(nz)
        q[self._ie:] = 10.0 * p.track_slack_weight
        self._q_eps = q[self._ie:].copy()
        if p.qp_solver == "daqp":
            self.qp = CondensedLMPCQP(self._P, (N, M, self._iu, self._il, self._isg, self._ie),
                                      self._q_eps, self.limits, p.lambda_reg,
                                      p.daqp_max_iter)
        elif p.qp_solver == "piqp":
            self.qp = InteriorPointQP(self._P, q, A0, lo, hi, eps_abs=p.ipm_eps,
                                      max_iter=p.ipm_max_iter)
        elif p.qp_solver == "osqp":
            self.qp = SparseQP(self._P, q, A0, lo, hi, eps_abs=p.eps, eps_rel=p.eps,
                               max_iter=p.max_iter)
        else:
            raise ValueError(f"LMPCParams.qp_solver must be 'daqp', 'piqp' or 'osqp', "
                             f"got {p.qp_solver!r}")

    def _bound_templates(self) -> None:
        """The constant parts of the row bounds (built once)."""
        N, M, lim = self.N, self.n_ss, self.limits
        self._u_lo, self._u_hi = np.tile(lim.u_min, N), np.tile(lim.u_max, N)
        self._lo_template = np.concatenate([
            np.zeros(NX * N), np.zeros(NX), [1.0], np.zeros(M), self._u_lo,
            np.full(N, lim.vx_min), np.tile([-self.ey_max, -np.inf], N), np.zeros(N)])
        self._hi_template = np.concatenate([
            np.zeros(NX * N), np.zeros(NX), [1.0], np.full(M, np.inf), self._u_hi,
            np.full(N, lim.vx_max), np.tile([np.inf, self.ey_max], N), np.full(N, np.inf)])
        tr = self.params.u_trust
        self._u_trust = None if tr is None else np.tile(np.asarray(tr, float), N)
        self._ru = self._rows[3]

    def _footprint_rows(self, epsi_bar):
        """The lateral rows' e_psi coefficients and bounds for the footprint (LMPCParams.
        footprint_bound): the reach ``r(e_psi) = l/2 |sin e_psi| + d/2 cos e_psi`` of the
        body beyond its centre, linearized at ``epsi_bar`` (N,), ``r ~ r0 + c e_psi``, gives
        ``e_y + c e_psi <= H - r0`` and ``e_y - c e_psi >= -(H - r0)`` with ``H =
        half_width - ey_margin + d/2`` (at ``e_psi = 0`` the bound of the centre alone)."""
        return footprint_rows(self.model.vehicle, epsi_bar, self.ey_max)

    def _bounds(self, beq, x0, ubar=None, lateral=None):
        N = self.N
        lo, hi = self._lo_template.copy(), self._hi_template.copy()
        lo[:NX * N] = beq
        hi[:NX * N] = beq
        if lateral is not None:
            re_ = self._rows[5]
            lo[re_:re_ + 2 * N:2] = -lateral
            hi[re_ + 1:re_ + 2 * N:2] = lateral
        if ubar is not None and self._u_trust is not None:
            sl = slice(self._ru, self._ru + NU * N)
            lo[sl], hi[sl] = self._input_bounds(ubar)
        return lo, hi

    def _input_bounds(self, ubar):
        """The inputs' bounds (2N,): the limits, inside the trust region around the
        linearization inputs ``ubar`` (N, 2) if there is one (the LTV model is only local)."""
        if self._u_trust is None:
            return self._u_lo, self._u_hi
        lim = self.limits
        ub = np.clip(np.asarray(ubar, float)[:self.N], lim.u_min, lim.u_max).reshape(-1)
        return np.maximum(self._u_lo, ub - self._u_trust), np.minimum(self._u_hi,
                                                                      ub + self._u_trust)

    def _ss_order(self, which):
        """The multipliers' slots for :class:`CondensedLMPCQP`: each safe-set point at the slot
        of its index modulo ``n_points`` within its lap's block, so that a point keeps its
        slot (and DAQP's hot start its bound) while it stays in the window.  None (the
        selection's order) if two points would share a slot."""
        npts = int(self.params.n_points)
        slot = np.concatenate([i * npts + np.asarray(sel) % npts
                               for i, (_, sel) in enumerate(which)])
        order = np.full(slot.size, -1)
        order[slot] = np.arange(slot.size)
        return None if (order < 0).any() else order

    # ------------------------------------------------------------------ online
    def reset(self) -> None:
        """Forget the previous plan and the solver's warm start (the stored data are kept)."""
        self.fallback.reset()
        self.qp.reset()
        self._x_plan = None      # previous plan, lap-relative s, shape (N+1, 6)
        self._u_plan = None
        self._plan_lap = None
        self._ss_stack = None     # the safe set's laps stacked (_ss_points)
        self._u_last = np.zeros(NU)
        self.n_failures = 0
        self.n_data_fallback = 0
        self.last_selection = None

    def stats(self) -> dict[str, int]:
        """Failures and fallbacks since the last :meth:`reset`."""
        return {"failures": int(self.n_failures), **self.fallback.stats()}

    def forget_plan(self) -> None:
        """Drop the previous plan (after another controller drove): the next solve starts
        from the stored lap nearest the state."""
        self._x_plan = self._u_plan = self._plan_lap = None
        self.fallback.store(np.zeros((0, NU)))

    def _ss_points(self, s_term: float):
        """Selected safe-set points (M, 6), their cost-to-go (M,), and (lap, index) pairs.

        From each of the last ``n_laps`` laps, the ``n_points`` consecutive points starting
        ``ss_offset`` before the point nearest ``s_term`` (kept inside the lap's points).  The
        laps are stacked once per list of laps (:meth:`_refresh_laps` makes a new one;
        padded with ``inf``, never nearest), so one step selects from all of them in a few
        array operations."""
        npts = int(self.params.n_points)
        laps = self.laps[-int(self.params.n_laps):]
        if self._ss_stack is None or self._ss_stack[0] is not self.laps:
            n_max = max(len(lap.x) for lap in laps)
            S = np.full((len(laps), n_max), np.inf)
            X = np.zeros((len(laps), n_max, NX))
            Qs = np.zeros((len(laps), n_max))
            for i, lap in enumerate(laps):
                S[i, :len(lap.x)] = lap.x[:, 4]
                X[i, :len(lap.x)] = lap.x
                Qs[i, :len(lap.x)] = lap.q
            n = np.array([len(lap.x) for lap in laps])
            self._ss_stack = (self.laps, S, X, Qs, n, np.maximum(n - npts, 0),
                              [lap.lap for lap in laps], np.arange(len(laps))[:, None],
                              np.arange(npts)[None, :])
        _, S, X, Qs, n, lo_max, lap_ids, rows, cols = self._ss_stack
        i0 = np.abs(S - s_term).argmin(axis=1)
        lo = np.minimum(np.maximum(i0 - int(self.params.ss_offset), 0), lo_max)
        sel = np.minimum(lo[:, None] + cols, n[:, None] - 1)
        which = list(zip(lap_ids, sel))
        return X[rows, sel].reshape(-1, NX), Qs[rows, sel].reshape(-1), which

    def _ltv(self, xbar, ubar):
        """Local LTV model at each (xbar_k, ubar_k), k = 0..N-1 (lap-relative s)."""
        lin = self.model.linearize_on_track(self.track, xbar, ubar,
                                            boundary_width=self.params.boundary_width)
        if not self.params.data_model:
            return lin.A, lin.B, lin.C           # fresh arrays of this call
        A, B, C = lin.A.copy(), lin.B.copy(), lin.C.copy()
        Xd = np.vstack([lap.x[:-1] for lap in self.laps[-int(self.params.n_laps):]])
        Ud = np.vstack([lap.u[:-1] for lap in self.laps[-int(self.params.n_laps):]])
        Xn = np.vstack([lap.x[1:] for lap in self.laps[-int(self.params.n_laps):]])
        if len(Xd) < 4 * (3 + NU + 1):
            self.n_data_fallback += 1
            return A, B, C
        scale = np.hstack([Xd[:, :3], Ud]).std(axis=0)
        for k in range(self.N):
            loc = identify_local(xbar[k, :3], ubar[k], Xd[:, :3], Ud, Xn[:, :3],
                                 n_neighbors=int(self.params.n_neighbors), scale=scale,
                                 ridge=1e-6, max_distance=3.0)
            if loc is None:           # no data near this point: keep the exact rows
                self.n_data_fallback += 1
                continue
            A[k, :3, :] = 0.0
            A[k, :3, :3] = loc.A
            B[k, :3, :] = loc.B
            C[k, :3] = loc.C
        return A, B, C

    @timed
    def solve(self, x) -> SolveResult:
        """Solve the LMPC QP from ``x`` (``s`` cumulative); requires :attr:`ready`."""
        if self.learning and not self.ready and self._hist_x:
            self._refresh_laps(s_now=float(np.asarray(x)[4]))
        if not self.ready:
            raise RuntimeError(f"LMPC needs {self.params.n_laps} complete laps of data, "
                               f"has {len(self.laps)}")
        N = self.N
        x = np.asarray(x, dtype=float)
        lap_now = int(np.floor(x[4] / self.L + 1e-12))
        if self.learning and self._last_lap is not None and lap_now != self._last_lap:
            self._refresh_laps(s_now=x[4])    # the lap just finished joins the safe set
        xr = x.copy()
        xr[4] -= lap_now * self.L
        # linearization trajectory and predicted terminal state
        if self._x_plan is not None and self._plan_lap is not None:
            xp = self._x_plan.copy()
            xp[:, 4] -= (lap_now - self._plan_lap) * self.L
            xbar = np.vstack([xr, xp[2:], xp[-1:]])
            ubar = np.vstack([self._u_plan[1:], self._u_plan[-1:]])
            s_term = xp[-1, 4]
        else:
            lap = self.laps[-1]
            i0 = int(np.argmin(np.abs(lap.x[:, 4] - xr[4])))
            sel = np.arange(i0, i0 + N + 1).clip(max=len(lap.x) - 1)
            xbar = lap.x[sel[:-1]].copy()
            xbar[0] = xr
            ubar = lap.u[sel[:-1]]
            s_term = lap.x[sel[-1], 4]
        A, B, C = self._ltv(xbar[:N], ubar[:N])
        SS, Q, which = self._ss_points(s_term)
        self.last_selection = {"lap_now": lap_now, "SS": SS, "Q": Q, "which": which,
                               "s_term": s_term}
        c = lateral = None
        if self.params.footprint_bound:
            # e_psi of x_1..x_N along the linearization trajectory (the shifted plan)
            c, lateral = self._footprint_rows(np.append(xbar[1:N, 3], xbar[N - 1, 3]))
        q_u0 = -2.0 * np.asarray(self.params.R_rate, float) * self._u_last
        if isinstance(self.qp, CondensedLMPCQP):
            u_lo, u_hi = self._input_bounds(ubar[:N])
            z, info = self.qp.solve(A, B, C, xr, SS, Q, self.params.q_weight, q_u0, u_lo, u_hi,
                                    c, self.ey_max if lateral is None else lateral,
                                    order=self._ss_order(which))
        else:
            # fill matrix values in entry order
            v = self._vals
            v[self._A_entries] = -A[1:].reshape(-1)
            v[self._B_entries] = -B.reshape(-1)
            v[self._ss_entries] = -SS.T.reshape(-1)
            if c is not None:
                v[self._epsi_entries[0::2]] = -c      # right edge: e_y - c e_psi + eps >= -.
                v[self._epsi_entries[1::2]] = c       # left edge: e_y + c e_psi - eps <= .
            beq = C.reshape(-1).copy()
            beq[:NX] += A[0] @ xr
            lo, hi = self._bounds(beq, xr, ubar[:N], lateral)
            q = np.zeros(self.nz)
            q[self._il:self._il + self.n_ss] = self.params.q_weight * Q
            q[self._iu:self._iu + NU] = q_u0
            q[self._ie:] = self._q_eps
            z, info = self.qp.solve(q=q, l=lo, u=hi, Ax=v[self._perm])
        res = SolveResult(**info, fallback="", lap=lap_now)
        if z is not None:
            Xp = np.vstack([xr, z[:NX * N].reshape(N, NX)])
            res.x = Xp            # lap-relative s
            res.u = z[self._iu:self._iu + NU * N].reshape(N, NU)
            res.lam = z[self._il:self._il + self.n_ss]
            res.sigma = z[self._isg:self._isg + NX]
            res.cost_to_go = float(res.lam @ Q)
        return res

    def control(self, state: RaceState) -> ControlAction:
        """One LMPC step (or a counted fallback); stores the step's data."""
        res = self.solve(state.x)
        if res.success:
            u = np.clip(res.u[0], self.limits.u_min, self.limits.u_max)
            self._x_plan, self._u_plan, self._plan_lap = res.x, res.u, res.lap
            self.fallback.store(res.u)
        else:
            self.n_failures += 1
            u, kind = self.fallback.input(state.x[0])
            res.fallback = kind
            if self._x_plan is not None:   # keep shifting the old plan for the linearization
                self._x_plan = np.vstack([self._x_plan[1:], self._x_plan[-1:]])
                self._u_plan = np.vstack([self._u_plan[1:], self._u_plan[-1:]])
        self._u_last = u
        if self.learning:
            self.observe(state.x, u)
        return ControlAction(u=u, mode="lmpc", solve_ms=1e3 * res.solve_time,
                             success=res.success, info={"result": res})


class LapSchedule:
    """Drive lap ``i`` with ``controllers[i]`` (the last one for every later lap).

    Steps driven by a controller other than ``learner`` are passed to ``learner.observe`` so the
    LMPC's data include the tracking laps.  Laps are counted at the finish line from the lap
    the run starts in.
    """

    def __init__(self, track, controllers, learner: LMPC | None = None):
        if not controllers:
            raise ValueError("LapSchedule needs at least one controller")
        self.track = track
        self.controllers = list(controllers)
        self.learner = learner
        self._lap0 = None

    def reset(self) -> None:
        """Reset every controller (the learner keeps its data)."""
        self._lap0 = None
        for c in self.controllers:
            c.reset()

    def control(self, state: RaceState) -> ControlAction:
        """Delegate to the controller of the current lap."""
        lap = int(np.floor(state.x[4] / self.track.lap_length + 1e-12))
        if self._lap0 is None:
            self._lap0 = lap
        i = min(lap - self._lap0, len(self.controllers) - 1)
        ctrl = self.controllers[i]
        act = ctrl.control(state)
        if self.learner is not None and ctrl is not self.learner:
            self.learner.observe(state.x, np.clip(act.u, self.learner.limits.u_min,
                                                  self.learner.limits.u_max))
        return act
