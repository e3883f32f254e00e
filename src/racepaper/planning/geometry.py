"""Geometric part of the overtaking planner (He, Zeng & Sreenath, ICRA 2022, Sec. III).

Three steps, all in Frenet coordinates ``(s, e_y)`` (``e_y`` positive to the left):

1. :func:`in_overtaking_range` -- which opponents the planner must consider, eq. (5) of the
   paper with the authors' tuning (their public code's values, in
   :class:`racepaper.params.PlannerParams`): an opponent is in range when it is
   ahead by at most ``range_ahead_base + range_gamma * |dv_x|`` or behind by at most
   ``range_behind``; the difference of ``s`` is taken on the lap circle
   (:meth:`racepaper.track.Track.signed_ds`), so it is right across the finish line.
2. :func:`homotopy_regions` -- the ``n + 1`` lateral corridors left by ``n`` opponents in range,
   numbered from the top (``+e_y``, left of everyone) down, as in the paper's Fig. 4.
3. :func:`region_references` -- one cubic Bezier reference path per region (Fig. 5): start at
   the ego, end on the time-optimal trajectory at ``s_ego + bezier_dv_gain * max|dv| +
   bezier_base``, the two inner control points at 1/3 and 2/3 of the way in ``s`` with a common
   ``e_y`` inside the region.  The control points lie in the region, the curve need not
   (Fig. 6, the paper's remark): :func:`curve_conflicts` finds the steps where it does not.

With the inner control points at 1/3 and 2/3 of the way the four control points are equally
spaced in ``s``, so ``s(tau) = s0 + tau (s_end - s0)`` exactly (the cubic in ``tau`` degenerates
to a linear one): ``s`` is monotone and :func:`bezier_ey_at` inverts it in closed form.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..params import PlannerParams, VehicleParams
from ..track import is_scalar

__all__ = [
    "PlannerParams",
    "Region",
    "RegionReference",
    "in_overtaking_range",
    "overlap_windows",
    "homotopy_regions",
    "bezier_control_points",
    "bezier_point",
    "bezier_ey_at",
    "bezier_reference",
    "region_references",
    "curve_conflicts",
    "corridor_traversable",
    "corridor_segments",
    "sweep_corridor",
]


@dataclass(frozen=True)
class Region:
    """One homotopy region (lateral corridor) between opponents or an opponent and the bound."""

    index: int
    """0 for the top region (``+e_y`` side, left of every opponent), n for the bottom one."""
    lo: float
    """Lower lateral bound [m] of the corridor (``-ey_limit`` or an opponent's left edge)."""
    hi: float
    """Upper lateral bound [m] (``+ey_limit`` or an opponent's right edge)."""
    above: int | None
    """Index (into the opponents given) of the opponent bounding the region from above,
    None for the top region."""
    below: int | None
    """Index of the opponent bounding the region from below, None for the bottom region."""
    feasible_width: bool
    """``hi - lo >= width``: the car fits in the corridor (a narrower one is kept, the
    trajectory optimization decides)."""


def in_overtaking_range(s_ego, vx_ego, s_opp, vx_opp, track, params: PlannerParams | None = None):
    """Which opponents are in the ego's range of overtaking, eq. (5) of the paper.

    ``-range_behind <= ds <= range_ahead_base + range_gamma * |vx_ego - vx_opp|`` with
    ``ds = track.signed_ds(s_opp, s_ego)``, the shortest signed difference on the lap circle.

    Parameters
    ----------
    s_ego : float or array_like
        Ego arc length [m] (wrapped or cumulative); an array (one per step) is broadcast
        against ``s_opp``.
    vx_ego : float or array_like
        Ego longitudinal speed [m/s], as ``s_ego``.
    s_opp, vx_opp : array_like, shape (n,)
        Opponents' arc lengths [m] and speeds [m/s].
    track : racepaper.track.Track
        The track (its lap length is used).
    params : PlannerParams, optional
        Range tuning; defaults to ``PlannerParams()``.

    Returns
    -------
    numpy.ndarray of bool, shape (n,) (or the broadcast shape)
        True where the opponent is in range (bounds included).
    """
    p = params or PlannerParams()
    s_opp = np.atleast_1d(np.asarray(s_opp, dtype=float))
    if is_scalar(s_ego) and is_scalar(vx_ego) and s_opp.ndim == 1:
        # one ego, a few cars (every step of a race): the same arithmetic in floats
        s_e, v_e = float(s_ego), float(vx_ego)
        v_o = np.asarray(vx_opp, dtype=float)
        v_o = v_o.tolist() if v_o.shape == s_opp.shape \
            else np.broadcast_to(v_o, s_opp.shape).tolist()
        ds = np.asarray(track.signed_ds(s_opp, s_e), dtype=float).tolist()
        return np.array([-p.range_behind <= d <= p.range_ahead_base + p.range_gamma * abs(v_e - v)
                         for d, v in zip(ds, v_o)], dtype=bool)
    vx_opp = np.broadcast_to(np.asarray(vx_opp, dtype=float), s_opp.shape)
    ds = np.asarray(track.signed_ds(s_opp, np.asarray(s_ego, dtype=float)), dtype=float)
    ahead = p.range_ahead_base + p.range_gamma * np.abs(np.asarray(vx_ego, dtype=float) - vx_opp)
    return (ds >= -p.range_behind) & (ds <= ahead)


def homotopy_regions(ey_opps, track_half_width: float, ey_limit: float, width: float) -> list[Region]:
    """The ``n + 1`` lateral corridors left by ``n`` opponents, from the top down.

    The opponents are sorted by ``e_y`` descending (the paper numbers the top one first, stable
    for ties).  Region 0 runs from the top opponent's left edge ``ey + width / 2`` to
    ``+bound``, region ``j`` (``0 < j < n``) from opponent ``j``'s left edge to opponent
    ``j - 1``'s right edge, region ``n`` from ``-bound`` to the bottom opponent's right edge
    ``ey - width / 2``; ``bound = min(ey_limit, track_half_width)``.  A corridor narrower than the
    car (even with ``hi < lo``) is kept and flagged by ``feasible_width``.

    Parameters
    ----------
    ey_opps : array_like, shape (n,)
        Lateral offsets [m] of the opponents in range, any order.
    track_half_width : float
        Half width of the track [m].
    ey_limit : float
        The planner's lateral bound [m] on the ego's centre.
    width : float
        Vehicle width d [m] (opponents and ego alike).

    Returns
    -------
    list of Region
        ``n + 1`` regions, ``regions[j].index == j``, top (+e_y) first.
    """
    ey = np.atleast_1d(np.asarray(ey_opps, dtype=float)).reshape(-1).tolist()
    bound = min(float(ey_limit), float(track_half_width))
    half = 0.5 * float(width)
    # by decreasing e_y, stable for ties (numpy's stable argsort of -e_y, NaN last): a few
    # cars, plain floats, the same numbers without numpy's per-call cost
    order = sorted(range(len(ey)), key=lambda i: (ey[i] != ey[i], -ey[i]))
    his = [bound] + [ey[i] - half for i in order]      # upper bound of region j
    los = [ey[i] + half for i in order] + [-bound]     # lower bound of region j
    above = [None, *order]
    below = [*order, None]
    return [
        Region(index=j, lo=los[j], hi=his[j], above=above[j], below=below[j],
               feasible_width=bool(his[j] - los[j] >= width))
        for j in range(len(order) + 1)
    ]


def bezier_control_points(s0: float, ey0: float, s_end: float, ey_end: float, ey_mid: float) -> np.ndarray:
    """The four control points of a region's reference path.

    Parameters
    ----------
    s0, ey0 : float
        Start point (the ego) [m].
    s_end, ey_end : float
        End point (on the time-optimal trajectory) [m]; ``s_end > s0``.
    ey_mid : float
        Common lateral offset [m] of the two inner control points.

    Returns
    -------
    numpy.ndarray, shape (4, 2)
        Rows ``(s, e_y)``: ``P0 = (s0, ey0)``, ``P1 = (s0 + (s_end - s0) / 3, ey_mid)``,
        ``P2 = (s0 + 2 (s_end - s0) / 3, ey_mid)``, ``P3 = (s_end, ey_end)``.

    Raises
    ------
    ValueError
        If ``s_end <= s0`` (the curve must advance along the track).
    """
    if not s_end > s0:
        raise ValueError(f"s_end = {s_end!r} must exceed s0 = {s0!r}")
    L = s_end - s0
    return np.array([[s0, ey0], [s0 + L / 3.0, ey_mid], [s0 + 2.0 * L / 3.0, ey_mid], [s_end, ey_end]],
                    dtype=float)


def bezier_point(tau, ctrl) -> tuple[np.ndarray, np.ndarray]:
    """Evaluate the cubic Bezier curve of control points ``ctrl`` at parameters ``tau``.

    Parameters
    ----------
    tau : array_like
        Curve parameters in ``[0, 1]``.
    ctrl : array_like, shape (4, 2)
        Control points ``(s, e_y)``.

    Returns
    -------
    s, ey : numpy.ndarray
        Points of the curve, shaped like ``tau``.
    """
    t = np.asarray(tau, dtype=float)
    c = np.asarray(ctrl, dtype=float)
    u = 1.0 - t
    b = np.stack([u**3, 3.0 * u**2 * t, 3.0 * u * t**2, t**3], axis=-1)  # Bernstein basis
    pts = b @ c
    return pts[..., 0], pts[..., 1]


def bezier_ey_at(s_query, s0: float, ey0: float, s_end: float, ey_end: float, ey_mid: float) -> np.ndarray:
    """Lateral offset of the reference curve at given arc lengths.

    With equally spaced control points ``s(tau) = s0 + tau (s_end - s0)``, so
    ``tau = (s - s0) / (s_end - s0)``; queries beyond ``s_end`` give ``ey_end``, before ``s0``
    give ``ey0``.

    Parameters
    ----------
    s_query : array_like
        Arc lengths [m], in the same (cumulative) frame as ``s0`` and ``s_end``.
    s0, ey0, s_end, ey_end, ey_mid : float
        As in :func:`bezier_control_points`.

    Returns
    -------
    numpy.ndarray
        ``e_y`` [m], shaped like ``s_query``.
    """
    ctrl = bezier_control_points(s0, ey0, s_end, ey_end, ey_mid)
    tau = np.clip((np.asarray(s_query, dtype=float) - s0) / (s_end - s0), 0.0, 1.0)
    return bezier_point(tau, ctrl)[1]


def bezier_reference(s0: float, ey0: float, s_end: float, ey_end: float, ey_mid: float,
                     n=12) -> tuple[np.ndarray, np.ndarray]:
    """Sample the reference curve.

    Parameters
    ----------
    s0, ey0, s_end, ey_end, ey_mid : float
        As in :func:`bezier_control_points`.
    n : int or array_like, optional
        An int: that many points evenly spaced in ``s`` from ``s0`` to ``s_end`` (both included,
        ``n >= 2``).  An array: the arc lengths to sample at (see :func:`bezier_ey_at`).
        Default 12.

    Returns
    -------
    s, ey : numpy.ndarray
        Arc lengths and lateral offsets [m] of the samples.
    """
    if np.ndim(n) == 0 and isinstance(n, (int, np.integer)):
        if n < 2:
            raise ValueError(f"n = {n!r} samples: need at least 2")
        ctrl = bezier_control_points(s0, ey0, s_end, ey_end, ey_mid)
        return bezier_point(np.linspace(0.0, 1.0, int(n)), ctrl)
    s = np.asarray(n, dtype=float)
    return s, bezier_ey_at(s, s0, ey0, s_end, ey_end, ey_mid)


@dataclass(eq=False)
class RegionReference:
    """The reference path of one homotopy region (:func:`region_references`)."""

    region: int
    """Region number, 0 at the top (``+e_y``)."""
    lo: float
    """Lower lateral bound of the region [m]."""
    hi: float
    """Upper lateral bound of the region [m]."""
    above: int | None
    """Row index of the opponent bounding the region from above (None: the track side)."""
    below: int | None
    """Row index of the opponent bounding it from below (None: the track side)."""
    feasible_width: bool
    """The region is wider than the car (:attr:`Region.feasible_width`)."""
    control_points: np.ndarray
    """The Bezier curve's four control points, shape (4, 2), rows ``(s, e_y)``."""
    s_end: float
    """Arc length where the curve ends [m] (cumulative, as the ego's)."""
    ey_mid: float
    """``e_y`` of the two inner control points [m]."""
    k: np.ndarray
    """Steps ``1..N_p``."""
    t: np.ndarray
    """``k dt`` [s]."""
    s: np.ndarray
    """Constant-speed guess ``s_ego + vx_ego k dt`` [m], the paper's ``s_{c_k}``."""
    ey: np.ndarray | None = None
    """The curve's ``e_y`` at ``s`` [m]."""
    corridor: tuple[float, float] | None = None
    """``(lo, hi)`` the ego's centre may use between the bounding opponents and their
    separation [m]; set by the planner (:meth:`TrajectoryPlanner.plan`)."""
    open: bool | None = None
    """The corridor is open (``PlannerParams.corridor_rule``); set by the planner."""


def region_references(s_ego: float, ey_ego: float, vx_ego: float, opps, time_optimal_ey_at: Callable,
                      track, params: PlannerParams | None = None,
                      width: float | None = None) -> list[RegionReference]:
    """Reference path of every homotopy region for the opponents in range.

    Parameters
    ----------
    s_ego, ey_ego, vx_ego : float
        Ego arc length (cumulative) [m], lateral offset [m] and speed [m/s].
    opps : array_like, shape (n, 3)
        ``(s, e_y, vx)`` of the opponents in range (see :func:`in_overtaking_range`; not
        filtered here).  Their ``s`` is brought next to ``s_ego`` on the lap circle
        (``s_ego + signed_ds``).
    time_optimal_ey_at : callable
        ``f(s) -> e_y`` of the time-optimal (LMPC) trajectory; called once with the wrapped
        ``s_end`` in ``[0, lap_length)``.
    track : racepaper.track.Track
        The track.
    params : PlannerParams, optional
        Defaults to ``PlannerParams()``.
    width : float, optional
        Vehicle width d [m]. Default ``VehicleParams().width``.

    Returns
    -------
    list of RegionReference
        One per region, top first (``corridor`` and ``open`` left for the planner).

    Notes
    -----
    ``s_end = s_ego + bezier_dv_gain * max|vx_ego - vx_i| + bezier_base`` (``dv = 0`` with no
    opponent); ``ey_end`` is the time-optimal ``e_y`` there, clipped to ``+-ey_limit``.  Inner
    control points: ``+boundary_fraction * half_width`` for the top region,
    ``-boundary_fraction * half_width`` for the bottom one (clipped to ``ey_limit``), the
    midpoint of the two bounding opponents' ``e_y`` in between; with no opponent the single
    region's inner points take ``ey_end``.  With ``edge_clearance`` (the default) the top and
    bottom regions' inner points are the time-optimal ``e_y`` at ``(s_ego + s_end) / 2``,
    pushed to ``edge_clearance`` beside the bounding opponent when nearer than that, and
    never beyond ``+-boundary_fraction * half_width``.
    """
    p = params or PlannerParams()
    width = VehicleParams().width if width is None else float(width)
    o = np.asarray(opps, dtype=float).reshape(-1, 3)
    n = o.shape[0]
    s_ego = float(s_ego)
    v_e = float(vx_ego)
    dv = max((abs(v_e - v) for v in o[:, 2].tolist()), default=0.0)
    s_end = s_ego + p.bezier_dv_gain * dv + p.bezier_base
    ey_end = min(max(float(time_optimal_ey_at(track.wrap(s_end))), -p.ey_limit),
                 p.ey_limit)
    ey_bnd = min(p.boundary_fraction * track.half_width, p.ey_limit)
    k = np.arange(1, p.n_steps + 1)
    t = k * p.dt
    s_k = s_ego + float(vx_ego) * t
    out = []
    if p.edge_clearance is not None and n:   # the racing line halfway, cleared of the bounding car
        ey_half = float(time_optimal_ey_at(track.wrap(0.5 * (s_ego + s_end))))
    oy = o[:, 1].tolist()
    for reg in homotopy_regions(o[:, 1], track.half_width, p.ey_limit, width):
        if reg.above is None and reg.below is None:
            ey_mid = ey_end
        elif reg.above is None:
            ey_mid = ey_bnd if p.edge_clearance is None else \
                min(max(ey_half, oy[reg.below] + p.edge_clearance), ey_bnd)
        elif reg.below is None:
            ey_mid = -ey_bnd if p.edge_clearance is None else \
                max(min(ey_half, oy[reg.above] - p.edge_clearance), -ey_bnd)
        else:
            ey_mid = 0.5 * (oy[reg.above] + oy[reg.below])
        ctrl = bezier_control_points(s_ego, float(ey_ego), s_end, ey_end, float(ey_mid))
        out.append(RegionReference(
            region=reg.index, lo=reg.lo, hi=reg.hi, above=reg.above, below=reg.below,
            feasible_width=reg.feasible_width, control_points=ctrl, s_end=s_end,
            ey_mid=float(ey_mid), k=k, t=t, s=s_k))
    # every region's curve at the same s_k (as bezier_ey_at): one Bernstein basis, one product
    # (the arrays np.stack would give, filled in place)
    tau = np.minimum(np.maximum((s_k - s_ego) / (s_end - s_ego), 0.0), 1.0)    # np.clip
    u = 1.0 - tau
    basis = np.empty((len(tau), 4))
    basis[:, 0] = u**3
    basis[:, 1] = 3.0 * u**2 * tau
    basis[:, 2] = 3.0 * u * tau**2
    basis[:, 3] = tau**3
    ctrl_ey = np.empty((4, len(out)))
    for j, r in enumerate(out):
        ctrl_ey[:, j] = r.control_points[:, 1]
    ey = basis @ ctrl_ey
    for j, r in enumerate(out):
        r.ey = ey[:, j]
    return out


def curve_conflicts(ref: RegionReference, opps, length: float, width: float, margin: float = 0.15,
                    track=None) -> np.ndarray:
    """Steps where a sampled reference path enters an opponent's footprint plus margin.

    Opponent ``i`` is at ``s_i + vx_i t_k`` and ``e_y,i`` at step ``k`` (constant speed, the
    paper's setup).  Step ``k`` conflicts when, for some opponent,
    ``|s_k - s_i(t_k)| < length + margin`` and ``|e_y,k - e_y,i| < width + margin`` (the two
    ``length x width`` boxes, each grown by ``margin / 2``, overlap).

    Parameters
    ----------
    ref : RegionReference
        One entry of :func:`region_references`.
    opps : array_like, shape (n, 3)
        ``(s, e_y, vx)`` of the opponents at the planning time.
    length, width : float
        Vehicle length l and width d [m].
    margin : float, optional
        Safety margin [m]. Default 0.15 (``PlannerParams.safety_margin``).
    track : racepaper.track.Track, optional
        If given, ``s`` differences are taken on the lap circle; otherwise plain differences.

    Returns
    -------
    numpy.ndarray of int
        The conflicting steps ``k`` (values of ``ref.k``), ascending; empty if none.
    """
    o = np.asarray(opps, dtype=float).reshape(-1, 3)
    k = np.asarray(ref.k)
    if o.shape[0] == 0:
        return k[:0]
    t = np.asarray(ref.t, dtype=float)[:, None]
    s_opp = o[None, :, 0] + o[None, :, 2] * t  # (N, n)
    s_ref = np.asarray(ref.s, dtype=float)[:, None]
    ds = track.signed_ds(s_opp, s_ref) if track is not None else s_opp - s_ref
    dey = np.asarray(ref.ey, dtype=float)[:, None] - o[None, :, 1]
    hit = (np.abs(ds) < length + margin) & (np.abs(dey) < width + margin)
    return k[hit.any(axis=1)]


def _intersect(a: list, b: list) -> list:
    """Intersection of two unions of closed intervals (lists of ``(lo, hi)``)."""
    if len(a) == 1 and len(b) == 1:          # the common case: the same result, directly
        (lo1, hi1), (lo2, hi2) = a[0], b[0]
        lo, hi = max(lo1, lo2), min(hi1, hi2)
        return [(lo, hi)] if lo <= hi else []
    out = []
    for lo1, hi1 in a:
        for lo2, hi2 in b:
            lo, hi = max(lo1, lo2), min(hi1, hi2)
            if lo <= hi:
                out.append((lo, hi))
    out.sort()
    merged = out[:1]
    for lo, hi in out[1:]:
        if lo <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], hi))
        else:
            merged.append((lo, hi))
    return merged


def corridor_traversable(ey0: float, vx: float, cars, sides, *, sep: float, lon: float,
                         ey_limit: float, min_width: float, lateral_accel: float,
                         horizon: float, start_tol: float = 0.05, ey_rate=None,
                         rate_horizon: float = 0.0) -> bool:
    """Whether the ego can drive through a sequence of cars on the given sides of each.

    The cars drive at constant speed along constant ``e_y``; the ego at its current speed
    ``vx`` along ``s``.  Car ``i`` constrains the ego's centre while the two overlap
    longitudinally (``|ds| < lon``, the planner's ``l + epsilon``), in the window
    ``[t_in, t_out]`` of that constant-speed guess: side ``+1`` (the ego above it) means
    ``e_y >= e_y,i + sep``, ``-1`` ``e_y <= e_y,i - sep``, ``0`` either (a car beyond the
    planner's range, which makes no region of its own).  Wherever the constraints active at
    the same time leave less than ``min_width`` of ``[-ey_limit, ey_limit]``, that time is
    blocked.  Between two times the ego's centre moves laterally by at most
    ``lateral_accel T^2 / 4`` (a lane change from rest to rest in time ``T``), starting from
    ``ey0 +- start_tol``.  The corridor is *traversable* when some lateral path satisfies
    every window that begins within ``horizon`` [s].

    Two cars side by side reduce this to the corridor's width between them (the planner's
    earlier rule); two cars far apart in ``s`` leave time to move across between them, and
    a car just beyond the one being passed may close the way past it.

    Parameters
    ----------
    ey0, vx : float
        The ego's lateral offset [m] and speed [m/s].
    cars : array_like, shape (n, 3)
        ``(ds, e_y, v_x)`` per car, ``ds`` ahead of the ego along ``s`` [m].
    sides : array_like of int, shape (n,)
        ``+1``, ``-1`` or ``0`` per car, as above.
    sep, lon : float
        Lateral and longitudinal separation [m] (``d + epsilon``, ``l + epsilon``).
    ey_limit, min_width, lateral_accel, horizon, start_tol : float
        The lateral bound [m], the narrowest usable gap [m], the lateral acceleration of a
        lane change [m/s^2], the look-ahead [s] and the tolerance on the start [m].
    ey_rate : array_like, shape (n,), optional
        Lateral rate [m/s] per car, kept for the first ``rate_horizon`` [s]
        (:func:`sweep_corridor`); default: every car keeps its ``e_y``.

    Returns
    -------
    bool
    """
    c = np.asarray(cars, dtype=float).reshape(-1, 3)
    sides = np.asarray(sides, dtype=int).reshape(-1)
    if len(sides) != len(c):
        raise ValueError(f"{len(c)} cars but {len(sides)} sides")
    segments = corridor_segments(vx, c, lon=lon, horizon=horizon)
    rates = None if ey_rate is None else np.asarray(ey_rate, dtype=float).reshape(-1)
    if rates is not None and len(rates) != len(c):
        raise ValueError(f"{len(c)} cars but {len(rates)} lateral rates")
    return sweep_corridor(ey0, segments, c[:, 1].tolist(), sides.tolist(), sep=sep,
                          ey_limit=ey_limit, min_width=min_width,
                          lateral_accel=lateral_accel, start_tol=start_tol,
                          ey_rate=None if rates is None else rates.tolist(),
                          rate_horizon=rate_horizon)


def overlap_windows(vx: float, cars, *, lon: float, horizon: float) -> list:
    """When the ego, at constant speed ``vx`` along ``s``, overlaps each car longitudinally
    (``|ds| < lon``) under the constant-speed guess: ``[(t_in, t_out), ...]`` per row of
    ``cars`` (``ds, e_y, v_x``), ``t_out`` at most ``horizon``; ``(inf, inf)`` for a car
    behind and apart or ahead and not being caught up."""
    c = np.asarray(cars, dtype=float).reshape(-1, 3)
    inf = float("inf")
    out = []
    for ds, v in zip(c[:, 0].tolist(), c[:, 2].tolist()):
        v_rel = vx - v
        if abs(ds) < lon:
            t_in = 0.0
        elif ds > 0 and v_rel > 1e-6:
            t_in = (ds - lon) / v_rel
        else:
            out.append((inf, inf))
            continue
        if v_rel > 1e-6:
            t_out = (ds + lon) / v_rel
        elif v_rel < -1e-6:
            t_out = (ds - lon) / v_rel
        else:
            t_out = horizon
        out.append((t_in, min(t_out, horizon)))
    return out


def corridor_segments(vx: float, cars, *, lon: float, horizon: float,
                      windows: list | None = None) -> list:
    """The time line of :func:`corridor_traversable`, shared by every region of a step:
    ``[(duration, active), ...]`` from ``t = 0``, ``active`` the tuple of the cars (row
    indices) whose overlap window covers that stretch.  ``windows``: the cars'
    :func:`overlap_windows` when the caller has them."""
    if windows is None:
        windows = overlap_windows(vx, cars, lon=lon, horizon=horizon)
    windows = [(t_in, t_out, i) for i, (t_in, t_out) in enumerate(windows) if t_in < horizon]
    if not windows:
        return []
    times = sorted({0.0, *[w[0] for w in windows], *[w[1] for w in windows]})
    out = []
    ta = times[0]
    for tb in times[1:]:
        out.append((tb - ta, tuple([i for t_in, t_out, i in windows
                                    if t_in <= ta and t_out >= tb])))
        ta = tb
    return out


def sweep_corridor(ey0: float, segments: list, ey: list, sides: list, *, sep: float,
                   ey_limit: float, min_width: float, lateral_accel: float,
                   start_tol: float = 0.05, ey_rate: list | None = None,
                   rate_horizon: float = 0.0, ey0_rate: float = 0.0) -> bool:
    """The reachability sweep of :func:`corridor_traversable` over ``segments``
    (:func:`corridor_segments`), with the cars' ``e_y`` and the sides as plain lists.

    With ``ey_rate`` (per car, [m/s]) a car moves across at that rate for the first
    ``rate_horizon`` seconds (its offset clipped to ``+-ey_limit``), and over a stretch of
    the time line it takes the whole interval it covers there: the ego must stay above its
    highest offset (side ``+1``) or below its lowest (``-1``).

    ``ey0_rate``: the ego's own lateral rate [m/s] now; over the first stretch its lane
    change starts at that rate (:func:`lane_change_reach`), at rest at the end of it as every
    later one.  0: from rest (the rule before)."""
    if not segments:
        return True
    e0 = min(max(float(ey0), -ey_limit), ey_limit)
    reach = [(max(e0 - start_tol, -ey_limit), min(e0 + start_tol, ey_limit))]
    inf = float("inf")
    moving = ey_rate is not None and rate_horizon > 0.0 and any(ey_rate)
    ta = 0.0
    rate = float(ey0_rate)       # the ego's, over the first stretch only
    for dt, active in segments:
        tb = ta + dt
        allowed = [(-ey_limit, ey_limit)]
        for i in active:
            side = sides[i]
            lo_i = hi_i = ey[i]
            if moving and ey_rate[i]:
                a = min(max(ey[i] + ey_rate[i] * min(ta, rate_horizon), -ey_limit), ey_limit)
                b = min(max(ey[i] + ey_rate[i] * min(tb, rate_horizon), -ey_limit), ey_limit)
                lo_i, hi_i = min(a, b), max(a, b)
            if side > 0:
                allowed = _intersect(allowed, [(hi_i + sep, inf)])
            elif side < 0:
                allowed = _intersect(allowed, [(-inf, lo_i - sep)])
            else:
                allowed = _intersect(allowed, [(-inf, lo_i - sep), (hi_i + sep, inf)])
        ta = tb
        if active:
            allowed = [(lo, hi) for lo, hi in allowed if hi - lo >= min_width]
        reach = _intersect(reach, allowed)
        if not reach:
            return False
        if rate:
            down, up = lane_change_reach(rate, lateral_accel, dt)
            rate = 0.0
        else:
            down = up = 0.25 * lateral_accel * dt * dt
        reach = _intersect([(lo - down, hi + up) for lo, hi in reach], allowed)
    return True


def lane_change_reach(rate: float, accel: float, T: float) -> tuple[float, float]:
    """How far ``(down, up)`` [m] a lateral motion starting at ``rate`` [m/s] can go down and
    up in time ``T`` and be at rest there, its acceleration bounded by ``accel`` (one switch
    of a bang-bang acceleration): ``r T / 2 + a T^2 / 4 - r^2 / (4 a)`` the way it moves,
    ``-r T / 2 + a T^2 / 4 - r^2 / (4 a)`` the other way (negative: it cannot help moving on
    by that much); ``a T^2 / 4`` either way at rest.  A motion too fast to stop in ``T``
    (``|r| > a T``) gets ``a T^2 / 2`` the way it moves (as from ``a T``) and at least
    ``|r| T - a T^2 / 2`` on, braking all the way.  Both grow with ``accel`` (a slower lane
    change reaches a subset)."""
    a, T = float(accel), float(T)
    if not (a > 0.0 and T > 0.0):
        return 0.0, 0.0
    r = abs(float(rate))
    if r <= a * T:
        rest = a * T * T / 4 - r * r / (4 * a)
        along, against = r * T / 2 + rest, rest - r * T / 2
    else:
        along, against = a * T * T / 2, a * T * T / 2 - r * T
    return (against, along) if rate >= 0.0 else (along, against)
