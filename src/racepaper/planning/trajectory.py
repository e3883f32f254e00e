"""Trajectory generation and selection of the overtaking planner (the paper's eqs. (6), (7)).

For each of the ``n + 1`` homotopy regions (:func:`racepaper.planning.geometry.region_references`)
one QP, eq. (7), over the planner horizon ``N_p``:

* model: the time-invariant model identified from racing-speed data
  (:func:`racepaper.sysid.identify_curvature_lti`), ``x+ = A x + B u + C + E kappa_k`` with the
  curvature ``kappa_k`` at the constant-speed guess ``s_ck = s_t + v_x,t k dt`` (a known
  feed-forward: ``A`` and ``B`` do not change);
* cost: ``-K_d (s_N - s_0)`` (so progress *lowers* the cost; the paper writes ``+K_d`` with the
  opposite sign convention for ``K_d``) ``+ sum_k Q1 (e_y,k - e_y,R(s_ck))^2 + Q2 (e_y,k -
  e_y,T(s_ck))^2`` (the region's Bezier path and the time-optimal LMPC lap) ``+ sum_k ||x_k -
  x_{k-1}||_R1^2 + ||u_k - u_{k-1}||_R2^2``;
* constraints: the model, ``x_0`` = the measured state (never bounded), input bounds,
  ``0 <= v_x <= min(vx_max, v_x,T(s_ck) + vx_cap_margin)`` (the time-optimal lap's speed:
  the LTI model knows no grip limit), raised to the slowest speed the car can brake to by
  step ``k`` where that is higher (so the QP is feasible whatever the measured speed), soft
  ``|e_y| <= ey_limit`` and the linear separation of eq. (7):
  whenever the guess overlaps opponent ``i`` longitudinally at step ``k``
  (``|s_ck - s_i(t + k dt)| < l + epsilon``, ``s`` differences on the lap circle), the ego
  stays on *the region's side* of that opponent, ``e_y,k >= e_y,i + d + epsilon`` for the
  opponents below the region and ``e_y,k <= e_y,i - d - epsilon`` for those above (``d``
  widened to the ego's footprint turned by the time-optimal lap's heading error at step
  ``k``, :attr:`PlannerParams.separation_heading`; soft,
  with a heavy slack penalty on each step's worst violation -- one slack per step, shared by
  the opponents' rows, so the QP's size does not grow with their number; a candidate that
  needs slack is flagged infeasible).

All regions share the same matrices; each region has its own QP instance, hot-started from
its last solution, and a step only updates the vectors ``q, l, u``.  The instances are built
once, in one bank per count ``M = 1 .. max_opponents`` of opponents with separation rows (a
step uses the bank sized for the opponents it overlaps within the horizon).  The states are
eliminated (``condensed``: the model is LTI so every matrix stays constant) and the QPs are
solved by DAQP, a dual active-set method (:class:`racepaper.qp.DenseQP`; exact, and faster
than OSQP on these small dense QPs, ``make bench``: ``planner_ms_n3_osqp``).

Selection, eq. (6) (:mod:`racepaper.planning.selection`): among the candidates whose solve
succeeded (a failed one is never chosen), preferring those that are feasible (no separation
slack) and whose corridor is open (:mod:`racepaper.planning.corridors`: the ego can drive
through the cars in the order it meets them, on the region's side of each car in range and
either side of the cars ahead beyond it,
:func:`racepaper.planning.geometry.corridor_traversable`; a closed corridor leads into an
opponent, or a deadlock, even while its QP is feasible because no overlap falls inside the
horizon yet), the minimum of
``J_s = -K_s (s_L - s_0) + K_h * #{(k, i): h_ik < 0} + b [region != last region]`` with
``h_ik = ds_ik^2 + de_y,ik^2 - l^2 - d^2`` (the paper's; the racer uses its controller's
barrier shape, :attr:`TrajectoryPlanner.barrier`) and ``s_L`` the progress at the lookahead
horizon: the candidate rolled on from its plan's end, on its side of the cars
(:mod:`racepaper.planning.lookahead`, :attr:`PlannerParams.lookahead_horizon`; the paper's
``s_N``, the plan's end, when it is None); candidates within ``tie_tol`` of the minimum
are ties, decided for the corridor nearest the ego's ``e_y``.  The paper writes the
separation term as ``- sum h``, a reward for distance that is unbounded; we use the authors'
code's penalty on the steps inside the ellipse, which keeps the meaning (safety) without
rewarding detours.
A region is identified across steps by the opponents bounding it, so ``b`` is charged when
the ego changes the side it passes on, not when the numbering changes.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.sparse as sp

from ..controllers.base import footprint_reach
from ..params import NU, NX, Limits, PlannerParams, VehicleParams
from ..qp import DenseQP, SparseQP
from ..sysid import CurvatureLTI
from .corridors import judge_corridors, region_sides
from .geometry import in_overtaking_range, region_references
from .banks import _Region, _RegionBank
from .lookahead import Lookahead
from .reference import TimeOptimalTrajectory, planner_model_from_laps
from .results import Candidate, PlannerResult
from .selection import add_lookahead, corridor_distance, select, selection_pool

__all__ = ["Candidate", "TimeOptimalTrajectory", "TrajectoryPlanner", "PlannerResult",
           "planner_model_from_laps", "WITNESSED_CHANGES"]

#: ``np.max`` without its Python wrapper (the same reduction).
_max = np.maximum.reduce

#: The changes of :class:`racepaper.params.PlannerParams` whose effect a plan witnesses: at
#: every :meth:`TrajectoryPlanner.plan` the planner also judges whether its result would have
#: been another with that one field changed, and counts the steps where it would in
#: :attr:`TrajectoryPlanner.divergences` (0 since the last reset: a planner so changed would
#: have returned every plan of it bit for bit).  ``corridor_rule=width``: some corridor's
#: open flag differs under the width rule; ``corridor_side_horizon=inf``: under fixed sides;
#: ``switch_penalty=0``: the selection without the switch penalty picks another candidate;
#: ``lookahead_horizon=None``: the selection by the progress at the plan's end picks another;
#: ``corridor_lateral_accel=6``: some corridor's open flag differs with the lane change at
#: 6 m/s^2 (:func:`racepaper.planning.corridors.judge_corridors`);
#: ``corridor_ego_rate=False``: some corridor's open flag differs with the ego's lane change
#: from rest.
WITNESSED_CHANGES: tuple[str, ...] = ("corridor_rule=width", "corridor_side_horizon=inf",
                                      "switch_penalty=0", "lookahead_horizon=None",
                                      "corridor_lateral_accel=6", "corridor_ego_rate=False")


class TrajectoryPlanner:
    """The overtaking planner: n+1 homotopic references, n+1 QPs (eq. (7)), selection (eq. (6)).

    Parameters
    ----------
    track : racepaper.track.Track
        The track.
    model : CurvatureLTI
        The planner's model (:func:`planner_model_from_laps`).
    time_optimal : TimeOptimalTrajectory
        The stored fastest LMPC lap.
    params : PlannerParams, optional
        Tuning.
    limits : Limits, optional
        Input bounds.
    vehicle : VehicleParams, optional
        Length and width of the cars.
    """

    def __init__(self, track, model: CurvatureLTI, time_optimal: TimeOptimalTrajectory,
                 params: PlannerParams | None = None, limits: Limits | None = None,
                 vehicle: VehicleParams | None = None):
        self.track = track
        self.model = model
        self.time_optimal = time_optimal
        self.params = p = params or PlannerParams()
        self.limits = limits or Limits()
        self.vehicle = vehicle or VehicleParams()
        self.barrier = (1.0, self.vehicle.length ** 2 + self.vehicle.width ** 2)
        """``(rho^2, r^2)`` of the shape ``rho^2 ds^2 + de_y^2 < r^2`` whose steps the selection
        counts (``K_h``): the paper's circle by default; :func:`racepaper.strategy.make_racer`
        sets the controller's (``MPCCBFParams.barrier_constants``), so that the selection
        penalizes what the barrier forbids."""
        if p.qp_solver not in ("daqp", "osqp"):
            raise ValueError(f"PlannerParams.qp_solver must be 'daqp' or 'osqp', "
                             f"got {p.qp_solver!r}")
        if p.qp_solver == "daqp" and not p.condensed:
            raise ValueError("PlannerParams.qp_solver='daqp' needs condensed=True (DAQP is a "
                             "dense solver); use qp_solver='osqp' for the sparse form")
        if p.corridor_rule not in ("sequence", "width"):
            raise ValueError(f"PlannerParams.corridor_rule must be 'sequence' or 'width', "
                             f"got {p.corridor_rule!r}")
        p.separation_margin_at(0.0)         # a bad separation_margin_slow fails here
        if p.edge_clearance is not None and not (np.isfinite(p.edge_clearance)
                                                 and p.edge_clearance >= 0.0):
            raise ValueError(f"PlannerParams.edge_clearance must be None or a finite "
                             f"clearance >= 0 [m], got {p.edge_clearance!r}")
        if p.parallel not in ("sequential", "threads"):
            raise ValueError(f"PlannerParams.parallel must be 'sequential' or 'threads', "
                             f"got {p.parallel!r}")
        self.N = int(p.n_steps)
        self.M_max = int(p.max_opponents)
        self.dt = float(p.dt)
        # per step, the same: the e_y entries of x_1..x_N in z, and 2 R1, 2 R2 of the rates'
        # linear terms (the frozen params' values)
        self._ey_idx = NX * np.arange(self.N) + 5
        self._steps = (np.arange(1, self.N + 1), np.arange(1, self.N + 1) * self.dt)  # k, k dt
        for a in (*self._steps, self._ey_idx):
            a.flags.writeable = False
        self._rate_weights = (2.0 * np.asarray(p.R_state_rate), 2.0 * np.asarray(p.R_input_rate))
        if p.lookahead_horizon is not None and not (
                np.isfinite(p.lookahead_horizon) and p.lookahead_horizon > self.N * self.dt):
            raise ValueError(f"PlannerParams.lookahead_horizon must be None or a finite time "
                             f"beyond the plan's {self.N * self.dt:g} s, got "
                             f"{p.lookahead_horizon!r}")
        self._lookahead: tuple[object, Lookahead] | None = None
        # one bank of region QPs per count M = 1..max_opponents of opponents with separation
        # rows, all built here: a step solves the QPs sized for the opponents it overlaps
        # within the horizon (fewer rows); each bank holds max_opponents + 1 region QPs
        self._banks: dict[int, _RegionBank] = {}
        for M in range(1, self.M_max + 1):
            self._bank = _RegionBank(M=M)
            self._build()
            self._bank.regions = [self._new_region() for _ in range(self.M_max + 1)]
            self._banks[M] = self._bank
        self._use(self.M_max)
        self._pool = ThreadPoolExecutor(max_workers=2) if p.parallel == "threads" else None
        self.reset()

    @property
    def lookahead(self) -> Lookahead | None:
        """The selection's rollout (:attr:`PlannerParams.lookahead_horizon`; None when off),
        built on first use for the current :attr:`time_optimal` (and again if it is
        replaced)."""
        p = self.params
        if p.lookahead_horizon is None:
            return None
        if self._lookahead is None or self._lookahead[0] is not self.time_optimal:
            self._lookahead = (self.time_optimal, Lookahead(
                self.track, self.time_optimal, p.lookahead_horizon, p.lookahead_dt,
                p.lookahead_lateral_rate, self.limits.a_max, p.ey_limit))
        return self._lookahead[1]

    def _use(self, M: int) -> None:
        """Solve with the bank of region QPs built for ``M`` opponents (:attr:`_bank`)."""
        self._bank = self._banks[M]

    # ------------------------------------------------------------------ structure
    def _build(self) -> None:
        p, N, M = self.params, self.N, self._bank.M
        A, B = self.model.A, self.model.B
        nxv, nuv = NX * N, NU * N
        self._bank.iu = nxv
        self._bank.isg = nxv + nuv
        # one separation slack per step, shared by that step's rows of every opponent: the
        # penalty is on the step's worst violation (exact whenever the hard problem is
        # feasible), and the variable count does not grow with M
        self._bank.ie = self._bank.isg + N
        nz = self._bank.ie + N
        self._bank.nz = nz
        # cost: quadratic part (constant)
        W_ey = p.Q_ref + p.Q_opt
        R1 = np.diag(p.R_state_rate)
        R2 = np.diag(p.R_input_rate)
        Ru = np.diag(p.R_input)
        # state rate: sum_{k=1..N} ||x_k - x_{k-1}||_R1, x_0 fixed -> D x with D = I - shift
        D = sp.eye(N) - sp.eye(N, k=-1)
        H_x = sp.kron(D.T @ D, R1) + sp.kron(sp.eye(N), np.diag([0, 0, 0, 0, 0, W_ey]))
        H_u = sp.kron(D.T @ D, R2) + sp.kron(sp.eye(N), Ru)   # includes u_0 - u_prev
        H = sp.block_diag([H_x, H_u, p.separation_slack_weight * sp.eye(N),
                           p.track_slack_weight * sp.eye(N)], format="csc")
        self._bank.P = 2.0 * H + 1e-6 * sp.eye(nz, format="csc")
        # constraints
        Ax_ = sp.eye(nxv) - sp.kron(sp.eye(N, k=-1), A)
        Bu_ = -sp.kron(sp.eye(N), B)
        dyn = sp.hstack([Ax_, Bu_, sp.csc_matrix((nxv, 2 * N))])
        ubnd = sp.hstack([sp.csc_matrix((nuv, nxv)), sp.eye(nuv), sp.csc_matrix((nuv, 2 * N))])
        sel_vx = sp.kron(sp.eye(N), sp.csr_matrix(([1.0], ([0], [0])), shape=(1, NX)))
        sel_ey = sp.kron(sp.eye(N), sp.csr_matrix(([1.0], ([0], [5])), shape=(1, NX)))
        vxb = sp.hstack([sel_vx, sp.csc_matrix((N, nuv + 2 * N))])
        Z_N = sp.csc_matrix((N, N))
        # soft track bounds: ey + e >= -lim ; ey - e <= lim
        tr_lo = sp.hstack([sel_ey, sp.csc_matrix((N, nuv)), Z_N, sp.eye(N)])
        tr_hi = sp.hstack([sel_ey, sp.csc_matrix((N, nuv)), Z_N, -sp.eye(N)])
        # separation rows, slot-major within each step: row (k, i) -> k * M + i
        sel_ey_rep = sp.kron(sel_ey, np.ones((M, 1)))          # (N M, nxv)
        S = sp.kron(sp.eye(N), np.ones((M, 1)))               # row (k, i) -> slack k
        sep_lo = sp.hstack([sel_ey_rep, sp.csc_matrix((N * M, nuv)), S, sp.csc_matrix((N * M, N))])
        sep_hi = sp.hstack([sel_ey_rep, sp.csc_matrix((N * M, nuv)), -S, sp.csc_matrix((N * M, N))])
        pos = sp.hstack([sp.csc_matrix((2 * N, nxv + nuv)), sp.eye(2 * N)])
        self._bank.A = sp.vstack([dyn, ubnd, vxb, tr_lo, tr_hi, sep_lo, sep_hi, pos], format="csc")
        self._bank.rows = {"dyn": 0, "u": nxv, "vx": nxv + nuv, "tr_lo": nxv + nuv + N,
                      "tr_hi": nxv + nuv + 2 * N, "sep_lo": nxv + nuv + 3 * N,
                      "sep_hi": nxv + nuv + 3 * N + N * M, "pos": nxv + nuv + 3 * N + 2 * N * M}
        self._bank.m = self._bank.A.shape[0]
        lim = self.limits
        self._bank.u_lo = np.tile(lim.u_min, N)
        self._bank.u_hi = np.tile(lim.u_max, N)
        self._bank.q_slack = np.concatenate([np.full(N, 10.0 * p.separation_slack_weight),
                                        np.full(N, 10.0 * p.track_slack_weight)])
        # the rows' bounds that are the same at every step (the inputs', the slacks' >= 0,
        # +-inf elsewhere): a step copies them and sets the rest
        r = self._bank.rows
        self._bank.lo_const = np.full(self._bank.m, -np.inf)
        self._bank.hi_const = np.full(self._bank.m, np.inf)
        self._bank.lo_const[r["u"]:r["u"] + nuv] = self._bank.u_lo
        self._bank.hi_const[r["u"]:r["u"] + nuv] = self._bank.u_hi
        self._bank.lo_const[r["pos"]:] = 0.0
        if p.condensed:
            # eliminate the states: X = T beq + Su U (T = the dynamics rows' inverse), so
            # z = Z w + z0 with w = [U, slacks], z0 = [T beq, 0]; every matrix is constant
            T = np.linalg.inv(Ax_.toarray())
            Su = T @ (-Bu_.toarray())
            nw = nz - nxv
            Z = np.zeros((nz, nw))
            Z[:nxv, :nuv] = Su
            Z[nxv:, :] = np.eye(nw)
            Pd = self._bank.P.toarray()
            G = self._bank.A[nxv:, :].toarray()
            self._bank.T, self._bank.Z = T, Z
            self._bank.Pc = Z.T @ Pd @ Z
            self._bank.Ac = G @ Z
            self._bank.K1 = Z.T @ Pd[:, :nxv] @ T          # q_c = K1 beq + Z' q
            self._bank.K2 = G[:, :nxv] @ T                 # rows shift by K2 beq
            self._bank.Ac[np.abs(self._bank.Ac) < 1e-12] = 0.0

    def _new_region(self) -> _Region:
        bk, p = self._bank, self.params
        if p.condensed:
            mc = bk.m - NX * self.N
            if p.qp_solver == "daqp":
                return _Region(DenseQP(bk.Pc, np.zeros(bk.Pc.shape[0]), bk.Ac,
                                       np.full(mc, -np.inf), np.full(mc, np.inf),
                                       iter_limit=p.max_iter))
            qp = SparseQP(sp.csc_matrix(bk.Pc), np.zeros(bk.Pc.shape[0]),
                          sp.csc_matrix(bk.Ac), np.full(mc, -np.inf), np.full(mc, np.inf),
                          eps_abs=p.eps, eps_rel=p.eps, max_iter=p.max_iter)
            return _Region(qp)
        l0 = np.full(bk.m, -np.inf)
        u0 = np.full(bk.m, np.inf)
        l0[:NX * self.N] = u0[:NX * self.N] = 0.0
        qp = SparseQP(bk.P, np.zeros(bk.nz), bk.A, l0, u0, eps_abs=p.eps, eps_rel=p.eps,
                      max_iter=p.max_iter)
        return _Region(qp)

    def _solve_region(self, j, q, lo, hi, shared):
        """Solve region j's QP; returns ``(z, info)`` in the full variables."""
        qp = self._bank.regions[j].qp
        if not self.params.condensed:
            return qp.solve(q=q, l=lo, u=hi)
        nxv = NX * self.N
        kb, g0, z0 = shared
        w, info = qp.solve(q=kb + self._bank.Z.T @ q, l=lo[nxv:] - g0, u=hi[nxv:] - g0)
        return (None if w is None else self._bank.Z @ w + z0), info

    def reset(self) -> None:
        """Forget the last selection and the region QPs' warm starts (not their structure)."""
        for bank in self._banks.values():
            for reg in bank.regions:
                reg.qp.reset()
        self.last_key = None
        self.n_steps = 0
        self.n_failed_solves = 0
        self.n_no_candidate = 0
        self.divergences = dict.fromkeys(WITNESSED_CHANGES, 0)

    def stats(self) -> dict[str, int]:
        """Region QPs that failed and steps without any candidate since the last
        :meth:`reset`."""
        return {"region_failures": int(self.n_failed_solves),
                "no_candidate": int(self.n_no_candidate)}

    def close(self) -> None:
        """Shut the thread pool down (if any)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    # ------------------------------------------------------------------ one step
    def _opponents(self, x, opps, ids):
        """The opponents in range, brought next to the ego's ``s`` (at most ``M_max``)."""
        o = np.asarray(opps, dtype=float).reshape(-1, 3)
        ids = np.arange(len(o)) if ids is None else np.asarray(ids)
        if len(o) > self.M_max:
            raise ValueError(f"{len(o)} opponents in range, but the planner is built for at most "
                             f"{self.M_max} (PlannerParams.max_opponents)")
        o = o.copy()
        o[:, 0] = x[4] + self.track.signed_ds(o[:, 0], x[4])
        return o, ids

    def _separation(self, s_guess, eps: float | None = None, epsi=None) -> np.ndarray:
        """Lateral separation of eq. (7) at each step [m]: ``d + epsilon``, or with
        :attr:`PlannerParams.separation_heading` the ego's footprint turned by the
        time-optimal lap's heading error there, ``d/2 + l/2 |sin e_psi| + d/2 cos e_psi +
        epsilon`` (the opponents drive along the track); ``eps`` is epsilon (default
        :attr:`PlannerParams.separation_margin`); ``epsi``: the lap's heading error at
        ``s_guess`` when the caller has it."""
        p, veh = self.params, self.vehicle
        eps = p.separation_margin if eps is None else eps
        if not p.separation_heading:
            return np.full(len(s_guess), veh.width + eps)
        if epsi is None:
            epsi = self.time_optimal.epsi_at(s_guess)
        return (0.5 * veh.width + 0.5 * veh.length * np.abs(np.sin(epsi))
                + 0.5 * veh.width * np.cos(epsi) + eps)

    def _lateral_limit(self, s_guess, epsi=None) -> np.ndarray:
        """The soft lateral bound on the ego's centre at each step [m]: ``ey_limit``, or with
        :attr:`PlannerParams.footprint_limit` the bound that keeps the footprint turned by the
        time-optimal lap's heading error within ``ey_limit + d/2``
        (the reach of :func:`racepaper.controllers.base.footprint_reach` at that heading);
        ``epsi`` as in :meth:`_separation`."""
        p, veh = self.params, self.vehicle
        if not p.footprint_limit:
            return np.full(len(s_guess), p.ey_limit)
        if epsi is None:
            epsi = self.time_optimal.epsi_at(s_guess)
        return p.ey_limit + 0.5 * veh.width - footprint_reach(veh, epsi)

    def _horizon(self, x, o, eps: float) -> dict:
        """What one step's problems share: the constant-speed guess ``s_ck``, the time-optimal
        ``e_y`` there, the opponents' predictions and the guess's longitudinal overlaps with
        them, the curvature feed-forward of the model and the speed cap along the horizon;
        ``eps`` is epsilon at the ego's speed (:meth:`PlannerParams.separation_margin_at`)."""
        p, veh = self.params, self.vehicle
        k, kdt = self._steps
        s_guess = float(x[4]) + float(x[0]) * k * self.dt          # s_ck, cumulative
        s_opp = o[None, :, 0] + o[None, :, 2] * kdt[:, None]       # (N, n)
        kap = np.asarray(self.track.curvature(s_guess - float(x[0]) * self.dt), dtype=float)
        vx_T, ey_T, epsi_T = self.time_optimal.columns_at(s_guess, ("vx", "ey", "epsi"))
        cap = vx_T + p.vx_cap_margin
        reach = float(x[0]) + self.limits.a_min * k * self.dt + 1e-3   # slowest reachable
        return {"k": k, "s_guess": s_guess, "ey_T": ey_T,
                "s_opp": s_opp,
                "overlap": np.abs(s_guess[:, None] - s_opp) < veh.length + eps,
                "sep": veh.width + eps,
                "sep_k": self._separation(s_guess, eps, epsi_T),
                "ey_lim": self._lateral_limit(s_guess, epsi_T),
                "c": self.model.C[None, :] + kap[:, None] * self.model.E[None, :],   # (N, 6)
                # never below the slowest speed the car can reach: a measured speed above
                # vx_max (m_shape's straights: 5.5 m/s) must not make the QP infeasible
                "vx_cap": np.maximum(np.minimum(cap, min(p.vx_max, self.limits.vx_max)), reach)}

    def plan(self, x, opps, ids=None, u_prev=None, others=None, beyond=None,
             solve_closed: bool = False, ey_rate=None) -> PlannerResult:
        """Plan from ego state ``x`` around the opponents ``opps`` (rows ``s, e_y, v_x``).

        Parameters
        ----------
        x : array_like, shape (6,)
            Ego state (``s`` cumulative).
        opps : array_like, shape (n, 3)
            The opponents in range at the current time (``s`` cumulative or wrapped): they
            make the homotopy regions.
        ids : array_like of int, optional
            Stable identities of those opponents (for the switching penalty); default
            ``0..n-1``.
        u_prev : array_like, shape (2,), optional
            The input applied at the last step (for the input-rate cost).
        others : array_like, shape (m, 3), optional
            Cars that are not in range but near (e.g. just passed, less than the barrier
            radius behind): they make no region, but every region's QP keeps the ego on the
            side of each it is on now while the constant-speed guess overlaps it
            longitudinally (the same separation rows), and the selection counts the steps
            inside its ellipse.  Without them a region may cut across the nose of a car just
            behind (measured on m_shape_icra2022: 4 of 14 collision races, the ego crossing
            in front of a car 0.4 m behind at a heading of 1.1 rad).
        beyond : array_like, shape (m, 3), optional
            Cars ahead beyond the range: no region, no separation rows, but a corridor is
            open only if the ego can get past them too, on either side
            (``PlannerParams.corridor_rule``).
        solve_closed : bool
            Solve the closed corridors' QPs too at this step (as ``skip_closed=False``), so
            that their candidates can be selected when no open one is usable (the racing
            strategy asks for it when the ego can no longer stop behind the car ahead).
        ey_rate : tuple of three array_like, optional
            The measured lateral rates ``d e_y / dt`` [m/s] of the cars of ``opps``,
            ``others`` and ``beyond`` (each as long as its group; 0 for a car whose future is
            known): the corridor check moves each at its rate for
            :attr:`PlannerParams.corridor_lateral_rate_horizon`
            (:func:`racepaper.planning.geometry.sweep_corridor`).  Default: none moves.

        Returns
        -------
        PlannerResult

        Raises
        ------
        ValueError
            More than ``max_opponents`` cars (in range and others together).
        """
        t_wall = time.perf_counter()
        veh = self.vehicle
        x = np.asarray(x, dtype=float)
        o, ids = self._opponents(x, opps, ids)
        n = len(o)
        oth = np.zeros((0, 3)) if others is None or len(others) == 0 \
            else self._opponents(x, others, None)[0]
        if n + len(oth) > self.M_max:
            raise ValueError(f"{n} opponents in range and {len(oth)} others near, but the "
                             f"planner is built for at most {self.M_max} "
                             "(PlannerParams.max_opponents)")
        p, N = self.params, self.N
        s0 = float(x[4])
        refs = region_references(s0, float(x[5]), float(x[0]), o, self.time_optimal.ey_at,
                                 self.track, p, width=veh.width)
        o_all = np.vstack([o, oth])
        # the side of each other car the ego is on now (True: above it)
        above_other = x[5] >= oth[:, 1]
        eps = p.separation_margin_at(float(x[0]))     # epsilon at the ego's speed
        hz = self._horizon(x, o_all, eps)
        ey_T, s_opp, overlap, sep, sep_k, c = (hz[key] for key in ("ey_T", "s_opp", "overlap",
                                                                   "sep", "sep_k", "c"))
        # separation rows exist only for the opponents the ego overlaps at some step of the
        # horizon (eq. (7) imposes nothing for the others): the QPs of the bank sized for those
        overlapping = overlap.any(axis=0)
        slot = np.cumsum(overlapping) - 1                  # opponent i -> its row slot
        self._use(max(int(np.count_nonzero(overlapping)), 1))
        M = self._bank.M
        # vectors shared by every region
        xr = x.copy()
        xr[4] = 0.0
        beq = c.reshape(-1).copy()
        beq[:NX] += self.model.A @ xr
        R1x2, R2x2 = self._rate_weights                   # 2 R1, 2 R2
        up = np.zeros(NU) if u_prev is None else np.asarray(u_prev, dtype=float)
        q_base = np.zeros(self._bank.nz)
        q_base[:NX] -= R1x2 * xr                           # ||x_1 - x_0||_R1
        q_base[NX * (N - 1) + 4] -= p.K_d                  # -K_d (s_N - s_0)
        q_base[self._bank.iu:self._bank.iu + NU] -= R2x2 * up    # ||u_0 - u_prev||_R2
        q_base[self._bank.isg:] = self._bank.q_slack
        ey_idx = self._ey_idx
        lo_base = self._bank.lo_const.copy()
        hi_base = self._bank.hi_const.copy()
        r = self._bank.rows
        lo_base[:NX * N] = hi_base[:NX * N] = beq
        lo_base[r["vx"]:r["vx"] + N] = self.limits.vx_min
        hi_base[r["vx"]:r["vx"] + N] = hz["vx_cap"]
        lo_base[r["tr_lo"]:r["tr_lo"] + N] = -hz["ey_lim"]
        hi_base[r["tr_hi"]:r["tr_hi"] + N] = hz["ey_lim"]
        order = np.argsort(-o[:, 1], kind="stable")
        far = np.zeros((0, 3)) if beyond is None or len(beyond) == 0 \
            else self._opponents(x, beyond, None)[0]
        seq = np.vstack([o_all, far])
        seq[:, 0] -= float(x[4])                           # ds ahead of the ego
        other_sides = [1 if a else -1 for a in above_other.tolist()]
        differs = judge_corridors(
            refs, x, o, seq, n, order, other_sides,
            sep=sep, lon=veh.length + eps, params=p, ey_rate=ey_rate,
            sizes=(n, len(oth), len(far)))
        for change, d in differs.items():
            self.divergences[change] += int(d)
        ey0 = float(x[5])
        excursion = max(abs(ey0) - p.ey_limit, 0.0)
        if p.single_region and len(refs) > 1:
            dist = [corridor_distance(r_, ey0) + (0.0 if r_.open else 10.0) for r_ in refs]
            refs = [refs[int(np.argmin(dist))]]
        shared = None
        if p.condensed:
            z0 = np.zeros(self._bank.nz)
            z0[:NX * N] = self._bank.T @ beq
            shared = (self._bank.K1 @ beq, self._bank.K2 @ beq, z0)

        # each car's separation rows and their bounds on either side (the same for every
        # region; a region picks the side)
        sep_rows = []
        for i in range(len(o_all)):
            act = np.flatnonzero(overlap[:, i])
            rows = act * M + slot[i]
            sep_rows.append((r["sep_hi"] + rows, o_all[i, 1] - sep_k[act],
                             r["sep_lo"] + rows, o_all[i, 1] + sep_k[act]))
        ey_opt = p.Q_opt * ey_T

        def job(ref):
            j = int(ref.region)
            q = q_base.copy()
            q[ey_idx] -= 2.0 * (p.Q_ref * ref.ey + ey_opt)
            lo, hi = lo_base.copy(), hi_base.copy()
            # region j lies below the opponents sorted before it, above the others
            above_set = set(order[:j].tolist())
            for i, (rows_hi, v_hi, rows_lo, v_lo) in enumerate(sep_rows):
                below = i in above_set if i < n else not above_other[i - n]
                if below:
                    hi[rows_hi] = v_hi
                else:
                    lo[rows_lo] = v_lo
            return j, q, lo, hi

        def solve(idx):
            jobs = [job(refs[i]) for i in idx]
            if self._pool is not None and len(jobs) > 1:
                return list(self._pool.map(lambda jb: self._solve_region(*jb, shared), jobs))
            return [self._solve_region(j, q, lo, hi, shared) for j, q, lo, hi in jobs]

        skipped_info = {"success": False, "status": "skipped (corridor closed)",
                        "solve_time": 0.0, "nit": 0}
        sols: list = [None] * len(refs)
        first = [i for i, ref in enumerate(refs) if ref.open or not p.skip_closed
                 or solve_closed]
        for i, sol in zip(first, solve(first)):
            sols[i] = sol
        rest = [i for i in range(len(refs)) if sols[i] is None]
        if rest and len(rest) < len(refs) and not any(sols[i][1]["success"] for i in first):
            for i, sol in zip(rest, solve(rest)):      # every open corridor's QP failed
                sols[i] = sol
        sols = [(None, dict(skipped_info)) if sol is None else sol for sol in sols]
        n_skipped = sum(sol[1]["status"] == skipped_info["status"] for sol in sols)
        cands = []
        J_unpenalized = {}                 # candidate -> J_s with switch_penalty = 0
        rho2, r2 = self.barrier
        for ref, (z, info) in zip(refs, sols):
            key = (None if ref.above is None else int(ids[ref.above]),
                   None if ref.below is None else int(ids[ref.below]))
            cand = Candidate.of(ref, key=key, success=info["success"], status=info["status"],
                                qp_ms=1e3 * info["solve_time"], nit=info["nit"])
            if z is not None:
                X = np.empty((N + 1, NX))                 # np.vstack([xr, x_1..x_N])
                X[0] = xr
                X[1:] = z[:NX * N].reshape(N, NX)
                X[:, 4] += s0
                U = z[self._bank.iu:self._bank.iu + NU * N].reshape(N, NU)
                # separation slack, and the track-bound slack beyond the excursion the car
                # already has (a car 5 cm past ey_limit needs 5 cm of slack on any plan)
                # np.max(., initial=0.0) without its Python wrapper
                slack = float(max(_max(z[self._bank.isg:self._bank.ie], initial=0.0),
                                  _max(z[self._bank.ie:], initial=0.0) - excursion))
                ds = s_opp - X[1:, 4:5]
                dey = o_all[None, :, 1] - X[1:, 5:6]
                n_inside = int(np.count_nonzero(rho2 * ds ** 2 + dey ** 2 - r2 < 0.0))
                J_free = -p.K_s * (X[-1, 4] - s0) + p.K_h * n_inside    # J without the switch
                J = J_free + (p.switch_penalty if (self.last_key is not None
                                                   and key != self.last_key) else 0.0)
                cand.x, cand.u, cand.max_slack = X, U, slack
                J_unpenalized[len(cands)] = float(J_free)
                cand.feasible, cand.n_inside, cand.J_s = slack <= p.infeasible_tol, n_inside, float(J)
            cands.append(cand)
        ok = [i for i, c_ in enumerate(cands) if c_.success]
        feas = [i for i in ok if cands[i].feasible]
        pool_ = selection_pool(cands)
        look = self.lookahead
        gains, J_plan_end = {}, [c_.J_s for c_ in cands]
        if look is not None and len(pool_) > 1:     # a pool of one compares nothing
            # on the region's side of the cars in range (below those sorted before it), the
            # others' current sides and either side of the cars beyond
            def sides_of(c_):
                return region_sides(order, c_.region, n) + other_sides + [0] * len(far)

            gains = add_lookahead(look, cands, pool_, N * self.dt, np.vstack([o_all, far]),
                                  sides_of, p.K_s, veh.length + eps, veh.width + eps)
        n_failed = len(cands) - len(ok) - n_skipped
        self.n_failed_solves += n_failed
        self.n_steps += 1
        qp_ms = float(sum(c_.qp_ms for c_ in cands))
        if pool_:
            J_now = [c_.J_s for c_ in cands]
            best = select(pool_, J_now, cands, ey0, p.tie_tol)
            # the witnesses (divergences): the selection without the switch penalty, and by
            # the progress at the plan's end
            if self.last_key is not None and p.switch_penalty != 0.0 and best != select(
                    pool_, [J_unpenalized.get(i, J) + gains.get(i, 0.0)
                            for i, J in enumerate(J_plan_end)], cands, ey0, p.tie_tol):
                self.divergences["switch_penalty=0"] += 1
            if gains and best != select(pool_, J_plan_end, cands, ey0, p.tie_tol):
                self.divergences["lookahead_horizon=None"] += 1
            chosen = cands[best]
            self.last_key = chosen.key
            res = PlannerResult(success=True, status="solved" if feas else "no feasible region",
                                solve_time=1e-3 * qp_ms, nit=int(chosen.nit),
                                cost=chosen.J_s, candidates=cands, selected=best,
                                region=int(chosen.region), x=chosen.x, u=chosen.u,
                                n_failed=n_failed, feasible=bool(feas),
                                open=bool(chosen.open),
                                usable=bool(chosen.open and chosen.feasible),
                                opponents=o, ids=ids)
        elif n_skipped == len(cands):
            # every corridor closed: nothing to pass through, the strategy follows
            res = PlannerResult(success=True, status="no open corridor", candidates=cands,
                                opponents=o, ids=ids)
        else:
            self.n_no_candidate += 1
            res = PlannerResult(success=False, status="every region failed",
                                solve_time=1e-3 * qp_ms, candidates=cands,
                                n_failed=n_failed, opponents=o, ids=ids)
        res.n_skipped = n_skipped
        res.wall_ms = 1e3 * (time.perf_counter() - t_wall)
        return res

    def in_range(self, x, opps) -> np.ndarray:
        """Eq. (5) for the ego state ``x`` and opponents' rows ``(s, e_y, v_x)``."""
        o = np.asarray(opps, dtype=float).reshape(-1, 3)
        return in_overtaking_range(x[4], x[0], o[:, 0], o[:, 2], self.track, self.params)

