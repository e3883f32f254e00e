"""Minimum-lap-time optimal control problem: the physical limit of the car on a track.

The Learning MPC improves its lap time from lap to lap; this module computes the bound it is
compared against, the fastest periodic ("flying") lap the vehicle model allows, by direct
multiple shooting in the *space* domain, solved with CasADi + IPOPT.

Formulation
-----------
The arc length ``s`` is the independent variable.  The lap ``[0, L)`` is cut into ``M``
intervals; the grid is aligned with the track's segments (every segment of length ``L_i`` gets
``ceil(L_i / ds)`` equal intervals), so segment joins are grid points and the curvature is
exactly constant on every interval (``M ~ L / ds``, each interval at most ``ds`` long).

* States at the grid points ``z = [vx, vy, wz, epsi, ey]`` (``s`` is the independent variable),
  inputs ``u = [a, delta]`` piecewise constant on the intervals.
* Dynamics: the time derivative ``xdot = frenet_rhs(x, u, kappa, vehicle)`` of
  :mod:`racepaper.dynamics` (never re-typed here) is converted to the space domain with its
  5th component ``s_dot = (vx cos epsi - vy sin epsi) / (1 - kappa ey)``:
  ``dz/ds = xdot[z rows] / s_dot`` and ``dt/ds = 1 / s_dot``; the augmented state ``[z, t]`` is
  integrated over each interval with ``OCPParams.rk_steps`` RK4 steps.
* Periodicity: the state after the last interval equals the first grid state (``z_M = z_0``);
  the inputs need not be continuous across the start line.
* Objective: lap time ``T = sum_k dt_k`` plus the input-rate regularisation
  ``rate_weight * sum_k ds_k * sum_j ((u_{k+1,j} - u_{k,j}) / (ds_k * scale_j))^2`` (a Riemann sum
  of ``integral |du/ds|^2 ds`` with each input scaled by its half range ``(a_max - a_min) / 2``
  and ``delta_max``, cyclic over the lap); the pure lap time is reported separately.
* Bounds: ``a_min <= a <= a_max``, ``|delta| <= delta_max``,
  ``max(vx_min, 0.05) <= vx <= vx_max``, ``|ey| <= half_width - ey_margin`` (the LMPC's lateral
  bound), ``|epsi| <= epsi_max = 1`` (keeps ``s_dot > 0``).
* Initial guess: constant speed ``v_init`` on the centre line (``wz = kappa v_init`` and the
  kinematic steering ``delta = atan(kappa (lf + lr))``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pandas as pd

from .dynamics import frenet_rhs
from .params import NX, Limits, VehicleParams
from .results import SolveResult
from .track import Track, make_track

__all__ = ["OCPParams", "OCPResult", "min_lap_time", "lap_time_limits", "space_grid"]

#: Rows of the Frenet state kept as OCP states (all but s, the independent variable).
_Z_ROWS: tuple[int, ...] = (0, 1, 2, 3, 5)
_NZ = len(_Z_ROWS)
#: Lowest longitudinal speed of the OCP [m/s] (keeps the slip angles and s_dot well defined).
VX_FLOOR: float = 0.05
#: IPOPT return statuses counted as success.
_OK_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass(frozen=True)
class OCPParams:
    """Discretisation and solver settings of the minimum-lap-time problem."""

    ds: float = 0.05
    """Largest grid interval [m]; each segment of length L_i gets ceil(L_i / ds) equal intervals."""
    ey_margin: float = 0.2
    """The lateral bound is |e_y| <= half_width - ey_margin (as LMPCParams.ey_margin)."""
    rate_weight: float = 1e-3
    """Weight [s] of the integrated squared, range-scaled input rate |du/ds|^2 (anti-chattering)."""
    max_iter: int = 3000
    """IPOPT iteration cap."""
    v_init: float = 1.5
    """Speed of the initial guess (centre line at constant speed) [m/s]."""
    rk_steps: int = 1
    """RK4 steps of the space-domain dynamics per grid interval."""
    tol: float = 1e-6
    """IPOPT convergence tolerance."""
    epsi_max: float = 1.0
    """Bound on the heading error |e_psi| [rad] (< pi/2 keeps s_dot > 0)."""


class OCPResult(SolveResult):
    """Outcome of :func:`min_lap_time` (a :class:`~racepaper.results.SolveResult`).

    Attributes
    ----------
    success : bool
        IPOPT reported ``Solve_Succeeded`` (or ``Solved_To_Acceptable_Level``).
    status : str
        IPOPT's ``return_status`` (or the exception text if IPOPT aborted).
    solve_time : float
        Wall time of the IPOPT call [s] (problem construction excluded).
    build_time : float
        Wall time of the problem construction [s].
    nit : int
        IPOPT iterations.
    lap_time : float
        Pure lap time of the solution, ``sum_k dt_k`` [s] (regularisation excluded); NaN if the
        solver aborted without an iterate.
    cost : float
        Objective value (lap time + input-rate regularisation).
    trajectory : pandas.DataFrame
        One row per grid point ``s_0 = 0, ..., s_M = L`` with columns
        ``s, t, vx, vy, wz, epsi, ey, a, delta``: ``t`` is the time at which the grid point is
        reached (``t = 0`` at ``s = 0``, ``t = lap_time`` at ``s = L``); ``a, delta`` are the
        inputs held on ``[s_k, s_{k+1})``; the last row (``s = L``) is the start of the next
        lap: state ``z_0`` and inputs of interval 0.
    x : numpy.ndarray
        Frenet states ``[vx, vy, wz, epsi, s, ey]`` at the grid points, shape (M + 1, 6).
    u : numpy.ndarray
        Inputs on the intervals, shape (M, 2).
    s_grid : numpy.ndarray
        Grid points, shape (M + 1,).
    kappa : numpy.ndarray
        Curvature on each interval, shape (M,).
    track : str
        Name of the track.
    """

    def __repr__(self) -> str:
        keys = ("success", "status", "lap_time", "solve_time", "nit")
        items = ", ".join(f"{k}={self.get(k)!r}" for k in keys if k in self)
        return f"OCPResult({items})"


def space_grid(track: Track, ds: float) -> tuple[np.ndarray, np.ndarray]:
    """Segment-aligned grid of one lap.

    Parameters
    ----------
    track : Track
        The track.
    ds : float
        Largest interval [m], > 0.

    Returns
    -------
    s_grid : numpy.ndarray
        Grid points from 0 to ``lap_length`` inclusive, shape (M + 1,); every segment start is a
        grid point and segment ``i`` holds ``ceil(L_i / ds)`` equal intervals.
    kappa : numpy.ndarray
        Curvature of each interval, shape (M,).
    """
    ds = float(ds)
    if not math.isfinite(ds) or ds <= 0.0:
        raise ValueError(f"ds = {ds!r} m must be finite and > 0")
    pts = []
    kap = []
    for (length, _radius), s0, k in zip(track.segments, track.s_start, track.curvatures):
        n = max(1, math.ceil(length / ds - 1e-9))
        pts.append(s0 + length * np.arange(n) / n)
        kap.append(np.full(n, k))
    s_grid = np.concatenate(pts + [np.array([track.lap_length])])
    return s_grid, np.concatenate(kap)


def _validate(track: Track, params: OCPParams, limits: Limits) -> None:
    if not isinstance(params, OCPParams):
        raise ValueError(f"params must be an OCPParams, got {type(params).__name__}")
    ds = float(params.ds)
    if not math.isfinite(ds) or ds <= 0.0:
        raise ValueError(f"ds = {params.ds!r} m must be finite and > 0")
    if ds > track.lap_length:
        raise ValueError(f"ds = {ds!r} m exceeds the lap length {track.lap_length:.4g} m")
    if not (0.0 <= float(params.ey_margin) < track.half_width):
        raise ValueError(
            f"ey_margin = {params.ey_margin!r} m must be in [0, half_width = {track.half_width:g})"
        )
    if not (math.isfinite(float(params.rate_weight)) and params.rate_weight >= 0.0):
        raise ValueError(f"rate_weight = {params.rate_weight!r} must be finite and >= 0")
    if int(params.max_iter) < 1:
        raise ValueError(f"max_iter = {params.max_iter!r} must be >= 1")
    if int(params.rk_steps) < 1:
        raise ValueError(f"rk_steps = {params.rk_steps!r} must be >= 1")
    if not (0.0 < float(params.epsi_max) < 0.5 * math.pi):
        raise ValueError(f"epsi_max = {params.epsi_max!r} rad must be in (0, pi/2)")
    if not (math.isfinite(float(params.tol)) and params.tol > 0.0):
        raise ValueError(f"tol = {params.tol!r} must be finite and > 0")
    vx_lo = max(float(limits.vx_min), VX_FLOOR)
    if not (limits.vx_max > vx_lo):
        raise ValueError(f"vx_max = {limits.vx_max!r} must exceed {vx_lo!r} m/s")
    if not (vx_lo <= float(params.v_init) <= limits.vx_max):
        raise ValueError(f"v_init = {params.v_init!r} must be within [{vx_lo}, {limits.vx_max}] m/s")
    if not (limits.a_min < limits.a_max and limits.delta_max > 0.0):
        raise ValueError("limits need a_min < a_max and delta_max > 0")


def _interval_function(vehicle: VehicleParams, rk_steps: int) -> ca.Function:
    """``(z, u, kappa, h) -> (z_next, dt)``: RK4 of dz/ds, dt/ds over one interval of length h."""
    z = ca.SX.sym("z", _NZ)
    u = ca.SX.sym("u", 2)
    kappa = ca.SX.sym("kappa")
    h = ca.SX.sym("h")

    def space_rhs(zz):
        # Full Frenet state with s = 0 (frenet_rhs does not depend on s; kappa is given).
        x = ca.vertcat(zz[0], zz[1], zz[2], zz[3], 0.0, zz[4])
        xdot = frenet_rhs(x, u, kappa, vehicle)
        s_dot = xdot[4]
        dz = ca.vertcat(*[xdot[i] for i in _Z_ROWS]) / s_dot
        return ca.vertcat(dz, 1.0 / s_dot)

    w = ca.vertcat(z, 0.0)
    hs = h / rk_steps
    for _ in range(rk_steps):
        k1 = space_rhs(w[:_NZ])
        k2 = space_rhs(w[:_NZ] + 0.5 * hs * k1[:_NZ])
        k3 = space_rhs(w[:_NZ] + 0.5 * hs * k2[:_NZ])
        k4 = space_rhs(w[:_NZ] + hs * k3[:_NZ])
        w = w + hs / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return ca.Function("interval", [z, u, kappa, h], [w[:_NZ], w[_NZ]],
                       ["z", "u", "kappa", "h"], ["z_next", "dt"])


def min_lap_time(
    track: Track | str,
    params: OCPParams = OCPParams(),
    vehicle: VehicleParams = VehicleParams(),
    limits: Limits = Limits(),
) -> OCPResult:
    """Minimum lap time of a periodic (flying) lap of the vehicle model on ``track``.

    Parameters
    ----------
    track : Track or str
        The track (or a name of :data:`racepaper.track.TRACK_NAMES`).
    params : OCPParams, optional
        Grid, regularisation and IPOPT settings.
    vehicle : VehicleParams, optional
        Vehicle parameters of :func:`racepaper.dynamics.frenet_rhs`.
    limits : Limits, optional
        Input and speed bounds.

    Returns
    -------
    OCPResult
        ``success``, ``status``, ``solve_time``, ``nit``, ``lap_time``, ``trajectory``, ...
        A solver failure is reported through ``success = False`` and ``status``, never raised.

    Raises
    ------
    ValueError
        On bad arguments (``ds <= 0``, ``ey_margin >= half_width``, ``max_iter < 1``, ...).
    """
    if isinstance(track, str):
        track = make_track(track)
    if not isinstance(track, Track):
        raise ValueError(f"track must be a Track or a track name, got {type(track).__name__}")
    _validate(track, params, limits)
    t_build = time.perf_counter()

    s_grid, kap = space_grid(track, params.ds)
    h = np.diff(s_grid)
    M = h.size
    F = _interval_function(vehicle, int(params.rk_steps)).map(M)

    # Decision variables: grid states z_0..z_{M-1} (z_M = z_0 is eliminated) and inputs.
    # MX graph around the mapped SX interval function: much faster to build than one flat SX
    # graph of the whole lap (CasADi then differentiates the small SX kernel once).
    Z = ca.MX.sym("Z", _NZ, M)
    U = ca.MX.sym("U", 2, M)
    Znext, dt = F(Z, U, ca.DM(kap).T, ca.DM(h).T)
    Zshift = ca.horzcat(Z[:, 1:], Z[:, 0])          # periodic: z_M = z_0
    g = ca.vec(Znext - Zshift)
    lap_time = ca.sum2(dt)
    scale = ca.DM([0.5 * (limits.a_max - limits.a_min), limits.delta_max])
    dU = (ca.horzcat(U[:, 1:], U[:, 0]) - U) / ca.repmat(scale, 1, M)
    reg = ca.sum1(ca.sum2(dU ** 2 / ca.repmat(ca.DM(h).T, 2, 1)))
    J = lap_time + float(params.rate_weight) * reg
    w = ca.vertcat(ca.vec(Z), ca.vec(U))

    # Bounds (column-major vec: per grid point the 5 states, then per interval the 2 inputs).
    ey_max = track.half_width - float(params.ey_margin)
    inf = np.inf
    z_lo = np.array([max(limits.vx_min, VX_FLOOR), -inf, -inf, -float(params.epsi_max), -ey_max])
    z_hi = np.array([limits.vx_max, inf, inf, float(params.epsi_max), ey_max])
    u_lo = np.array([limits.a_min, -limits.delta_max])
    u_hi = np.array([limits.a_max, limits.delta_max])
    lbw = np.concatenate([np.tile(z_lo, M), np.tile(u_lo, M)])
    ubw = np.concatenate([np.tile(z_hi, M), np.tile(u_hi, M)])

    # Initial guess: centre line at constant speed v_init.
    v0 = float(params.v_init)
    z0 = np.zeros((_NZ, M))
    z0[0] = v0
    z0[2] = kap * v0
    u0 = np.zeros((2, M))
    u0[1] = np.clip(np.arctan(kap * (vehicle.lf + vehicle.lr)), -limits.delta_max, limits.delta_max)
    w0 = np.concatenate([z0.ravel(order="F"), u0.ravel(order="F")])

    opts = {
        "expand": False,
        "print_time": False,
        "error_on_fail": False,
        "ipopt": {
            "print_level": 0,
            "sb": "yes",
            "max_iter": int(params.max_iter),
            "tol": float(params.tol),
            "linear_solver": "mumps",
        },
    }
    solver = ca.nlpsol("min_lap_time", "ipopt", {"x": w, "f": J, "g": g}, opts)
    eval_T = ca.Function("T", [w], [lap_time, dt])
    build_time = time.perf_counter() - t_build

    t0 = time.perf_counter()
    try:
        sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=0.0, ubg=0.0)
        stats = solver.stats()
        status = str(stats.get("return_status", "unknown"))
        w_opt = np.asarray(sol["x"]).ravel()
        cost = float(sol["f"])
    except RuntimeError as exc:  # IPOPT aborted (e.g. evaluation error at the guess)
        stats = solver.stats()
        status = str(stats.get("return_status", f"error: {exc}"))
        w_opt = None
        cost = math.nan
    solve_time = time.perf_counter() - t0
    nit = int(stats.get("iter_count", 0))
    success = bool(stats.get("success", False)) or status in _OK_STATUSES

    res = OCPResult(success=success, status=status, solve_time=solve_time, nit=nit,
                    build_time=build_time, cost=cost, track=track.name, s_grid=s_grid, kappa=kap)
    if w_opt is None or not np.all(np.isfinite(w_opt)):
        res.success = False
        res.lap_time = math.nan
        res.trajectory = pd.DataFrame(columns=["s", "t", "vx", "vy", "wz", "epsi", "ey", "a", "delta"])
        return res

    Zs = w_opt[: _NZ * M].reshape(M, _NZ)
    Us = w_opt[_NZ * M:].reshape(M, 2)
    T, dts = eval_T(w_opt)
    dts = np.asarray(dts).ravel()
    t = np.concatenate([[0.0], np.cumsum(dts)])
    Zf = np.vstack([Zs, Zs[:1]])
    Uf = np.vstack([Us, Us[:1]])
    X = np.zeros((M + 1, NX))
    X[:, list(_Z_ROWS)] = Zf
    X[:, 4] = s_grid
    res.lap_time = float(T)
    res.x = X
    res.u = Us
    res.trajectory = pd.DataFrame({
        "s": s_grid, "t": t,
        "vx": Zf[:, 0], "vy": Zf[:, 1], "wz": Zf[:, 2], "epsi": Zf[:, 3], "ey": Zf[:, 4],
        "a": Uf[:, 0], "delta": Uf[:, 1],
    })
    return res


def lap_time_limits(track_names, params: OCPParams = OCPParams()) -> pd.DataFrame:
    """Minimum lap times of several tracks (default vehicle and limits).

    Parameters
    ----------
    track_names : iterable of str
        Names of :data:`racepaper.track.TRACK_NAMES`.
    params : OCPParams, optional
        Settings of every solve.

    Returns
    -------
    pandas.DataFrame
        Columns ``track, lap_time, success, status, solve_time`` (plus ``lap_length``, ``nit``),
        one row per track.
    """
    rows = []
    for name in track_names:
        track = Track.from_name(name)
        res = min_lap_time(track, params)
        rows.append({"track": name, "lap_time": res.lap_time, "success": res.success,
                     "status": res.status, "solve_time": res.solve_time,
                     "lap_length": track.lap_length, "nit": res.nit})
    return pd.DataFrame(rows, columns=["track", "lap_time", "success", "status", "solve_time",
                                       "lap_length", "nit"])
