"""The fastest lap around the opponents: the minimum-lap-time problem with the cars as obstacles.

The physical bound of the campaigns (:func:`racepaper.passing.bound_outcome`) drives the
minimum-lap-time lap *through* the opponents: it says what the car's speed allows, not what
the cars leave room for.  This module answers the second question for one case: the fastest
lap from the race's start with every opponent an obstacle moving as the case draws it (at
constant speed along its lane), judged by the bound's own definitions of passing.  It is a
check of single cases (10 s to 4 min a case on l_shape), not a campaign column.

Formulation
-----------
The space-domain dynamics of :func:`racepaper.ocp.min_lap_time` (the same interval function,
so the same :func:`racepaper.dynamics.frenet_rhs`) over one lap from the minimum-lap-time
lap's start state ``z(0)`` (the state the bound starts in) with the time ``t(s)`` a state, so
that each opponent's position ``s_i(t) = s_i0 + v_i t`` is known at every grid point:

* dynamics ``z_{k+1} = F_z(z_k, u_k)``, ``t_{k+1} = t_k + F_t(z_k, u_k)``, ``t_0 = 0``;
* each opponent ``i`` kept outside the superellipse
  ``((s_k - s_i(t_k)) / (l + margin))^p + ((e_y,k - e_y,i) / (d + margin))^p >= 1``,
  inscribed in the set where two ``l x d`` bodies, grown by ``margin``, overlap: with
  ``margin = 0`` optimistic (corners may touch); with the planner's separation margin it is
  eq. (7)'s separation (``|ds| < l + eps`` and ``|de_y| < d + eps``) rounded at the corners;
* the bounds, the objective ``t_M`` and the input-rate regularisation of the minimum-lap-time
  problem, without its periodicity (the lap ends where it ends).

The problem is non-convex (which side of each car): it is solved from one initial guess per
choice of sides (``2^n`` for ``n`` opponents), the minimum-lap-time lap moved beside each car
where it overlaps it, and the fastest converged solution is kept.  Perfect foresight of the
opponents' motion makes it optimistic against any racer; the margin makes it as cautious
as the planner.

Command line: ``python -m racepaper.avoidance --help``.
"""

from __future__ import annotations

import itertools
import math
import sys
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pandas as pd

from .ocp import (_NZ, _OK_STATUSES, _Z_ROWS, VX_FLOOR, OCPParams, _interval_function,
                  space_grid)
from .params import Limits, VehicleParams
from .results import SolveResult
from .track import Track

__all__ = ["AvoidanceParams", "AvoidanceResult", "AvoidanceOCP", "check_cases"]

#: Columns of :attr:`AvoidanceResult.trajectory` (as the minimum-lap-time lap's).
TRAJECTORY_COLUMNS = ("s", "t", "vx", "vy", "wz", "epsi", "ey", "a", "delta")
#: Its columns of the grid states ``z``.
_Z_COLUMNS = TRAJECTORY_COLUMNS[2:2 + _NZ]


@dataclass(frozen=True)
class AvoidanceParams:
    """Grid, obstacle shape and solver settings of :class:`AvoidanceOCP`."""

    ds: float = OCPParams.ds
    """Largest grid interval [m] (as :attr:`racepaper.ocp.OCPParams.ds`)."""
    margin: float = 0.0
    """[m] Added to the car's length and width in the superellipse: 0 is the optimistic
    shape, 0.15 the planner's separation margin (``PlannerParams.separation_margin``)."""
    exponent: int = 4
    """Even exponent ``p`` of the superellipse (2: an ellipse; larger: nearer the box)."""
    max_opponents: int = 3
    """Most opponents a case may have (the problem is built for this many)."""
    ey_margin: float = OCPParams.ey_margin
    """The lateral bound ``|e_y| <= half_width - ey_margin`` (as the minimum-lap-time lap)."""
    epsi_max: float = OCPParams.epsi_max
    """Bound on ``|e_psi|`` [rad] (as the minimum-lap-time lap)."""
    rate_weight: float = OCPParams.rate_weight
    """Weight [s] of the input-rate regularisation (as the minimum-lap-time lap)."""
    side_offset: float = 0.15
    """[m] The initial guess beside a car: ``e_y,i +- (d + side_offset)`` where the
    minimum-lap-time lap overlaps it (within three car lengths)."""
    max_iter: int = 1500
    """IPOPT iteration cap of each start."""
    tol: float = OCPParams.tol
    """IPOPT convergence tolerance."""

    def __post_init__(self):
        checks = {"ds": self.ds > 0, "margin": self.margin >= 0,
                  "exponent": self.exponent >= 2 and self.exponent % 2 == 0,
                  "max_opponents": self.max_opponents >= 1, "ey_margin": self.ey_margin >= 0,
                  "epsi_max": 0 < self.epsi_max < math.pi / 2, "rate_weight": self.rate_weight >= 0,
                  "side_offset": self.side_offset >= 0, "max_iter": self.max_iter >= 1,
                  "tol": self.tol > 0}
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError("AvoidanceParams: invalid " + ", ".join(
                f"{k}={getattr(self, k)!r}" for k in bad))


class AvoidanceResult(SolveResult):
    """Outcome of :meth:`AvoidanceOCP.solve` (a :class:`~racepaper.results.SolveResult`).

    Attributes
    ----------
    success : bool
        Some start converged (IPOPT ``Solve_Succeeded`` or ``Solved_To_Acceptable_Level``).
    status : str
        The kept start's IPOPT status; ``"no start converged"`` otherwise.
    lap_time : float
        The kept solution's lap time [s] (NaN without one).
    sides : tuple of int
        The kept start's side of each opponent (+1: the guess passes above it, at larger
        ``e_y``; -1 below).  The solution may have moved to other sides.
    trajectory : pandas.DataFrame
        One row per grid point (columns :data:`TRAJECTORY_COLUMNS`), ``t`` the time it is
        reached; ``a, delta`` held on ``[s_k, s_{k+1})`` (the last row repeats the last
        interval's).  Empty without a solution.
    clearance : float
        The least superellipse value over the grid points and opponents (>= 1 up to the
        solver's tolerance at a solution).
    starts : list of dict
        Every start: ``sides``, ``status``, ``nit``, ``lap_time``, ``solve_time``.
    solve_time : float
        Wall time of every start together [s].
    nit : int
        IPOPT iterations of the kept start.
    """

    def __repr__(self) -> str:
        keys = ("success", "status", "lap_time", "sides", "solve_time")
        items = ", ".join(f"{k}={self.get(k)!r}" for k in keys if k in self)
        return f"AvoidanceResult({items})"


class AvoidanceOCP:
    """The minimum-lap-time lap with up to ``max_opponents`` moving obstacles, built once.

    Parameters
    ----------
    track : racepaper.track.Track
        The track.
    lap : pandas.DataFrame
        The minimum-lap-time lap (``data/<track>/ocp.csv``, or
        :func:`racepaper.ocp.min_lap_time`'s ``trajectory``): its first row is the start state
        and the lap is the initial guess.
    params : AvoidanceParams, optional
    vehicle : VehicleParams, optional
    limits : Limits, optional
    """

    def __init__(self, track: Track, lap: pd.DataFrame, params: AvoidanceParams | None = None,
                 vehicle: VehicleParams | None = None, limits: Limits | None = None):
        if not isinstance(track, Track):
            raise ValueError(f"track must be a Track, got {type(track).__name__}")
        missing = [c for c in TRAJECTORY_COLUMNS if c not in lap.columns]
        if missing:
            raise ValueError(f"the lap has no column(s) {missing}")
        self.track = track
        self.params = p = params or AvoidanceParams()
        self.vehicle = veh = vehicle or VehicleParams()
        self.limits = lim = limits or Limits()
        if p.ey_margin >= track.half_width:
            raise ValueError(f"AvoidanceParams.ey_margin {p.ey_margin} leaves no track "
                             f"(half width {track.half_width})")
        t_build = time.perf_counter()
        s_grid, kap = space_grid(track, p.ds)
        h = np.diff(s_grid)
        M = h.size
        F = _interval_function(veh, 1).map(M)
        Z = ca.MX.sym("Z", _NZ, M + 1)
        U = ca.MX.sym("U", 2, M)
        T = ca.MX.sym("T", 1, M + 1)
        P = ca.MX.sym("P", 4, p.max_opponents)        # rows: s0, e_y, v, active
        Zn, dt = F(Z[:, :M], U, ca.DM(kap).T, ca.DM(h).T)
        g = [ca.vec(Zn - Z[:, 1:]), ca.vec(T[:, 1:] - T[:, :M] - dt)]
        scale = ca.DM([0.5 * (lim.a_max - lim.a_min), lim.delta_max])
        dU = (U[:, 1:] - U[:, :-1]) / ca.repmat(scale, 1, M - 1)
        reg = ca.sum1(ca.sum2(dU ** 2 / ca.repmat(ca.DM(h[1:]).T, 2, 1)))
        J = T[M] + float(p.rate_weight) * reg
        sg = ca.DM(s_grid).T
        L_, W_ = veh.length + p.margin, veh.width + p.margin
        shape = []
        for i in range(p.max_opponents):
            d = (sg - (P[0, i] + P[2, i] * T)) / L_
            e = (Z[4, :] - P[1, i]) / W_
            shape.append(d ** p.exponent + e ** p.exponent)
        # an inactive slot's rows are 0 >= 0
        g += [ca.vec(P[3, i] * (shape[i] - 1.0)) for i in range(p.max_opponents)]
        w = ca.vertcat(ca.vec(Z), ca.vec(U), ca.vec(T))
        n_dyn = _NZ * M + M
        ey_max = track.half_width - p.ey_margin
        z_lo = np.array([max(lim.vx_min, VX_FLOOR), -np.inf, -np.inf, -p.epsi_max, -ey_max])
        z_hi = np.array([lim.vx_max, np.inf, np.inf, p.epsi_max, ey_max])
        z_start = lap[list(_Z_COLUMNS)].iloc[0].to_numpy(float)
        lbz, ubz = np.tile(z_lo, M + 1), np.tile(z_hi, M + 1)
        lbz[:_NZ] = ubz[:_NZ] = z_start
        lbt, ubt = np.zeros(M + 1), np.full(M + 1, np.inf)
        ubt[0] = 0.0
        self._lbw = np.concatenate([lbz, np.tile([lim.a_min, -lim.delta_max], M), lbt])
        self._ubw = np.concatenate([ubz, np.tile([lim.a_max, lim.delta_max], M), ubt])
        self._lbg = np.zeros(n_dyn + p.max_opponents * (M + 1))
        self._ubg = np.concatenate([np.zeros(n_dyn), np.full(p.max_opponents * (M + 1), np.inf)])
        opts = {"expand": True, "print_time": False, "error_on_fail": False,
                "ipopt": {"print_level": 0, "sb": "yes", "max_iter": int(p.max_iter),
                          "tol": float(p.tol), "linear_solver": "mumps"}}
        self._solver = ca.nlpsol("avoidance", "ipopt", {"x": w, "f": J, "g": ca.vertcat(*g),
                                                        "p": ca.vec(P)}, opts)
        self._eval = ca.Function("avoid_eval", [w, ca.vec(P)],
                                 [T, ca.vertcat(*shape)])
        # the initial guess: the minimum-lap-time lap on this grid
        ls = lap["s"].to_numpy(float)
        self._zg = np.vstack([np.interp(s_grid, ls, lap[c].to_numpy(float))
                              for c in _Z_COLUMNS])
        self._ug = np.vstack([np.interp(s_grid[:-1], ls, lap[c].to_numpy(float))
                              for c in ("a", "delta")])
        self._tg = np.interp(s_grid, ls, lap["t"].to_numpy(float))
        self.s_grid, self.M, self.ey_max = s_grid, M, ey_max
        self.build_time = time.perf_counter() - t_build

    def _check(self, opponents) -> np.ndarray:
        o = np.asarray(opponents, dtype=float)
        if o.size == 0:
            return np.zeros((0, 3))
        if o.ndim != 2 or o.shape[1] != 3:
            raise ValueError(f"opponents must be rows (s0, e_y, v_x), got shape {o.shape}")
        if len(o) > self.params.max_opponents:
            raise ValueError(f"{len(o)} opponents, but the problem is built for at most "
                             f"{self.params.max_opponents} (AvoidanceParams.max_opponents)")
        if not np.all(np.isfinite(o)):
            raise ValueError(f"opponents must be finite, got {o.tolist()}")
        if np.any(o[:, 2] < 0):
            raise ValueError(f"opponents' speeds must be >= 0, got {o[:, 2].tolist()}")
        return o

    def solve(self, opponents) -> AvoidanceResult:
        """The fastest lap around ``opponents``.

        Parameters
        ----------
        opponents : array_like, shape (n, 3)
            Each opponent's ``(s0, e_y, v_x)``: its arc length at ``t = 0`` ahead of the
            ego's start (``s = 0``, cumulative: a car 1 m behind the line is at
            ``lap_length - 1``), its lane and its constant speed, as the campaigns'
            cases draw them.

        Returns
        -------
        AvoidanceResult
            A start that does not converge is counted in ``starts``, never raised.
        """
        o = self._check(opponents)
        p, veh, M = self.params, self.vehicle, self.M
        P = np.zeros((4, p.max_opponents))
        P[:3, :len(o)] = o.T
        P[3, :len(o)] = 1.0
        pv = P.ravel(order="F")
        starts, best = [], None
        t0 = time.perf_counter()
        for sides in itertools.product((-1, 1), repeat=len(o)):
            ey = self._zg[4].copy()
            for (s0, eyo, v), side in zip(o, sides):
                near = np.abs(self.s_grid - (s0 + v * self._tg)) < 3.0 * veh.length
                ey[near] = np.clip(eyo + side * (veh.width + p.side_offset), -self.ey_max,
                                   self.ey_max)
            z = self._zg.copy()
            z[4] = ey
            w0 = np.concatenate([z.ravel(order="F"), self._ug.ravel(order="F"), self._tg])
            t1 = time.perf_counter()
            sol = self._solver(x0=w0, p=pv, lbx=self._lbw, ubx=self._ubw, lbg=self._lbg,
                               ubg=self._ubg)
            st = self._solver.stats()
            status = str(st.get("return_status", "unknown"))
            ok = bool(st.get("success", False)) or status in _OK_STATUSES
            wopt = np.asarray(sol["x"]).ravel()
            ok = ok and bool(np.all(np.isfinite(wopt)))
            T = np.asarray(self._eval(wopt, pv)[0]).ravel() if ok else None
            start = {"sides": tuple(int(s) for s in sides), "status": status,
                     "nit": int(st.get("iter_count", 0)),
                     "lap_time": float(T[-1]) if ok else math.nan,
                     "solve_time": time.perf_counter() - t1}
            starts.append(start)
            if ok and (best is None or start["lap_time"] < best[0]["lap_time"]):
                best = (start, wopt)
        res = AvoidanceResult(success=best is not None, starts=starts,
                              solve_time=time.perf_counter() - t0, track=self.track.name)
        if best is None:
            res.update(status="no start converged", lap_time=math.nan, sides=(), nit=0,
                       clearance=math.nan,
                       trajectory=pd.DataFrame(columns=list(TRAJECTORY_COLUMNS)))
            return res
        start, wopt = best
        T, shape = (np.asarray(a) for a in self._eval(wopt, pv))
        Z = wopt[:_NZ * (M + 1)].reshape(M + 1, _NZ)
        Us = wopt[_NZ * (M + 1):_NZ * (M + 1) + 2 * M].reshape(M, 2)
        Uf = np.vstack([Us, Us[-1:]])
        traj = pd.DataFrame({"s": self.s_grid, "t": T.ravel(),
                             **{c: Z[:, k] for k, c in enumerate(_Z_COLUMNS)},
                             "a": Uf[:, 0], "delta": Uf[:, 1]})
        x = np.zeros((M + 1, 6))
        x[:, list(_Z_ROWS)] = Z
        x[:, 4] = self.s_grid
        res.update(status=start["status"], lap_time=start["lap_time"], sides=start["sides"],
                   nit=start["nit"], trajectory=traj, x=x, u=Us,
                   clearance=float(shape.reshape(p.max_opponents, -1)[:len(o)].min(
                       initial=np.inf)))
        return res


def check_cases(cases, data_dir, params: AvoidanceParams | None = None,
                progress=sys.stderr) -> pd.DataFrame:
    """Each case's bound against the fastest lap around its opponents.

    Parameters
    ----------
    cases : sequence of racepaper.cases.Case
        Cases of one track with ``stop="lap"`` (Table III's, :func:`racepaper.cases.table3_cases`).
    data_dir : str or os.PathLike
        The data folder (the track's ``ocp.csv``).
    params : AvoidanceParams, optional
    progress : file-like or None
        Where a line per case goes (None: silent).

    Returns
    -------
    pandas.DataFrame
        One row per case: ``case``, ``n_opponents``, ``speed_lo``, ``speed_hi``,
        ``bound_success`` (the bound's, through the opponents), ``avoid_success`` (the fastest
        lap around them, judged by the same :func:`racepaper.passing.bound_outcome`; False
        without a converged start), ``avoid_lap``, ``unobstructed_lap`` [s], ``sides``,
        ``status``, ``solve_s``.
    """
    from .offline import load_offline
    from .params import PlannerParams
    from .passing import UnobstructedEgo, bound_outcome
    cases = list(cases)
    if not cases:
        return pd.DataFrame()
    tracks = {c.track for c in cases}
    stops = {c.stop for c in cases}
    if len(tracks) != 1 or stops != {"lap"}:
        raise ValueError(f"check_cases takes cases of one track with stop='lap', got tracks "
                         f"{sorted(tracks)} and stops {sorted(stops)}")
    track = Track.from_name(tracks.pop())
    lap = load_offline(data_dir, track.name, require_ocp=True).ocp
    ocp = AvoidanceOCP(track, lap, params)
    pp, length = PlannerParams(), ocp.vehicle.length
    ego = UnobstructedEgo(lap, track.lap_length)
    rows = []
    for j, case in enumerate(cases):
        sc = case.scenario()
        bound = bound_outcome(ego, sc.opponents, track, length, pp, stop="lap")
        res = ocp.solve(np.array([o[:3] for o in case.opponents], dtype=float))
        avoid = bound_outcome(UnobstructedEgo(res.trajectory, track.lap_length), sc.opponents,
                              track, length, pp, stop="lap")["success"] if res.success else False
        rows.append({"case": case.index, "n_opponents": len(case.opponents),
                     "speed_lo": case.speed_bin[0], "speed_hi": case.speed_bin[1],
                     "bound_success": bool(bound["success"]), "avoid_success": bool(avoid),
                     "avoid_lap": res.lap_time, "unobstructed_lap": ego.lap_time,
                     "sides": " ".join(f"{s:+d}" for s in res.sides), "status": res.status,
                     "solve_s": res.solve_time})
        if progress is not None:
            r = rows[-1]
            print(f"[{j + 1}/{len(cases)}] case {r['case']}: bound {r['bound_success']}, "
                  f"around the cars {r['avoid_success']} (lap {r['avoid_lap']:.3f} s, "
                  f"{r['status']}, {r['solve_s']:.0f} s)", file=progress, flush=True)
    return pd.DataFrame(rows)


def main(argv=None) -> int:
    import argparse
    from .cases import table3_cases
    ap = argparse.ArgumentParser(
        prog="python -m racepaper.avoidance",
        description="Table III cases: the bound (through the opponents) against the fastest "
                    "lap around them (docs/tuning.md). A case takes 10 s to 4 min.")
    ap.add_argument("--track", default="l_shape")
    ap.add_argument("--seed", type=int, required=True,
                    help="the cases' seed (development seeds only for tuning)")
    ap.add_argument("--per-cell", type=int, default=100)
    ap.add_argument("--counts", default="1,2,3", help="opponent counts, e.g. 2,3")
    ap.add_argument("--bins", default=None,
                    help="speed bins, e.g. 0.8-1.2,1.2-1.6 (default: Table III's)")
    ap.add_argument("--cases", default=None, help="case indices, e.g. 1,27 (default: all)")
    ap.add_argument("--margin", type=float, default=AvoidanceParams.margin)
    ap.add_argument("--data-dir", default="data")
    ap.add_argument("--out", default=None, help="CSV of the rows (default: print only)")
    a = ap.parse_args(argv)
    kw = {}
    try:
        counts = tuple(int(c) for c in a.counts.split(","))
        if a.bins:
            kw["bins"] = tuple(tuple(float(v) for v in b.split("-")) for b in a.bins.split(","))
        idx = None if a.cases is None else [int(i) for i in a.cases.split(",")]
    except ValueError as exc:
        ap.error(f"cannot read --counts/--bins/--cases: {exc}")
    cases = table3_cases(a.per_cell, a.seed, counts=counts, track=a.track,
                         data_dir=a.data_dir, **kw)
    if idx is not None:
        bad = [i for i in idx if not 0 <= i < len(cases)]
        if bad:
            ap.error(f"--cases {bad} not in 0..{len(cases) - 1}")
        cases = [cases[i] for i in idx]
    df = check_cases(cases, a.data_dir, AvoidanceParams(margin=a.margin))
    if a.out:
        df.to_csv(a.out, index=False)
    print(df.to_string(index=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
