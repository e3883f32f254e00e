"""Which of the planner's corridors are open (``PlannerParams.corridor_rule``), one plan at a
time: :func:`judge_corridors`, called by
:meth:`racepaper.planning.trajectory.TrajectoryPlanner.plan` before it solves the regions'
QPs.  The geometry it uses (the cars' overlap windows, the sweep through them) is in
:mod:`racepaper.planning.geometry`."""

from __future__ import annotations

import numpy as np

from ..dynamics import lateral_rate
from .geometry import corridor_segments, overlap_windows, sweep_corridor

__all__ = ["judge_corridors", "region_sides", "SLOW_LANE_CHANGE"]

#: The corridor check's lane change [m/s^2] whose effect it witnesses (variant
#: ``lane_change_6``: ``PlannerParams.corridor_lateral_accel = 6``).
SLOW_LANE_CHANGE = 6.0


def region_sides(order, region: int, n: int) -> list[int]:
    """The ego's side of each of the ``n`` cars in range in region ``region``: below (-1)
    the cars sorted before the region (``order``: by decreasing ``e_y``), above (+1) the
    others."""
    above = set(order[:int(region)].tolist())
    return [-1 if i in above else 1 for i in range(n)]


def judge_corridors(refs, x, o, seq, n: int, order, other_sides, *, sep: float, lon: float,
                    params, ey_rate=None, sizes=None) -> dict[str, bool]:
    """Set each region reference's ``corridor`` (the band eq. (7)'s separation leaves the
    ego's centre between its bounding cars) and ``open`` flag.

    ``corridor_rule="width"``: open when the band is at least ``corridor_min_width`` wide.
    ``"sequence"``: open when the ego can drive through the cars in the order it meets them
    (:func:`racepaper.planning.geometry.sweep_corridor`): on the region's side of each car in
    range (below those sorted before the region, above the others; either side of one reached
    after ``corridor_side_horizon`` that does not bound the region), on its current side of
    each other car near, either side of the cars beyond.

    Parameters
    ----------
    refs : list of RegionReference
        The regions' references (changed in place).
    x : numpy.ndarray
        The ego's state.
    o : numpy.ndarray
        The cars in range, rows ``(s, e_y, v_x)``.
    seq : numpy.ndarray
        Every car the check sees: those in range, the others near, those beyond, in that
        order, ``s`` as the distance ahead of the ego.
    n : int
        How many of ``seq`` are in range.
    order : numpy.ndarray
        The cars in range sorted by decreasing ``e_y`` (the regions' order).
    other_sides : list of int
        The ego's side (+1 above, -1 below) of each other car near.
    sep, lon : float
        Lateral separation ``d + epsilon`` and longitudinal overlap ``l + epsilon`` [m].
    params : PlannerParams
    ey_rate : tuple of three array_like, optional
        The cars' lateral rates, as :meth:`TrajectoryPlanner.plan` takes them.
    sizes : tuple of three int
        How many cars are in range, near and beyond (to check ``ey_rate``).

    Returns
    -------
    dict
        The witnesses, :data:`racepaper.planning.trajectory.WITNESSED_CHANGES` -> bool, each
        True when some corridor's flag would differ with that change:
        ``"corridor_rule=width"`` (the width rule), ``"corridor_side_horizon=inf"`` (fixed
        sides), ``"corridor_lateral_accel=6"`` (the lane change at
        :data:`SLOW_LANE_CHANGE`) and ``"corridor_ego_rate=False"`` (the ego's lane change
        from rest, every corridor swept again).  The lane change at 6 is judged by sweeping
        again only the corridors found open: a slower lane change reaches a subset of the
        offsets at every stretch (each bound moved by less, rounding being monotone; from
        the ego's rate too, :func:`racepaper.planning.geometry.lane_change_reach`), so a
        corridor closed at the faster one is closed at the slower one too.
    """
    p = params
    if p.corridor_rule == "sequence":
        windows = overlap_windows(float(x[0]), seq, lon=lon, horizon=p.corridor_lookahead)
        segments = corridor_segments(float(x[0]), seq, lon=lon, horizon=p.corridor_lookahead,
                                     windows=windows)
        seq_ey = seq[:, 1].tolist()
        seq_rate = None
        if ey_rate is not None and p.corridor_lateral_rate_horizon > 0.0:
            groups = [np.asarray(r_, dtype=float).reshape(-1) if r_ is not None
                      else np.zeros(0) for r_ in ey_rate]
            if len(groups) != 3 or any(len(g) != k for g, k in zip(groups, sizes)):
                raise ValueError(f"ey_rate: expected rates for {sizes} cars (opponents in "
                                 f"range, others, beyond), got "
                                 f"{tuple(len(g) for g in groups)}")
            seq_rate = np.concatenate(groups).tolist()
        base_sides = [1] * n + list(other_sides) + [0] * (len(seq) - n - len(other_sides))
        # the cars in range reached late: either side unless they bound the region
        t_side = p.n_steps * p.dt if p.corridor_side_horizon is None \
            else float(p.corridor_side_horizon)
        late = [t_in > t_side for t_in, _ in windows[:n]]
    # the ego's own lateral rate, where its lane change starts (PlannerParams.corridor_ego_rate;
    # 0: from rest)
    ego_rate = lateral_rate(x) if p.corridor_ego_rate else 0.0
    width_differs = sides_differ = accel_differs = rate_differs = False
    min_width = p.corridor_min_width_at(float(x[0]))
    for ref in refs:   # the corridor the ego's centre may use (eq. (7)'s separation)
        lo_c = -p.ey_limit if ref.below is None else o[ref.below, 1] + sep
        hi_c = p.ey_limit if ref.above is None else o[ref.above, 1] - sep
        ref.corridor = (float(lo_c), float(hi_c))
        by_width = bool(hi_c - lo_c >= min_width)
        if p.corridor_rule == "width":
            ref.open = by_width
            continue
        # the region lies below the opponents sorted before it, above the others; the
        # cars near but out of range keep their side, those beyond the range take any
        fixed = region_sides(order, ref.region, n)
        sides = [0 if late[i] and i != ref.above and i != ref.below
                 else fixed[i] for i in range(n)] + base_sides[n:]

        def sweep(sides_, accel=p.corridor_lateral_accel, rate=ego_rate):
            return sweep_corridor(
                float(x[5]), segments, seq_ey, sides_, sep=sep, ey_limit=p.ey_limit,
                min_width=min_width, lateral_accel=accel,
                ey_rate=seq_rate, rate_horizon=p.corridor_lateral_rate_horizon,
                ey0_rate=rate)

        ref.open = sweep(sides)
        # the witnesses: would the width rule, fixed sides, the slower lane change or the
        # lane change from rest judge this corridor otherwise?
        width_differs |= by_width != ref.open
        if not sides_differ and sides[:n] != fixed:
            sides_differ = sweep(fixed + base_sides[n:]) != ref.open
        if ref.open and not accel_differs and p.corridor_lateral_accel > SLOW_LANE_CHANGE:
            accel_differs = not sweep(sides, accel=SLOW_LANE_CHANGE)
        if ego_rate and not rate_differs:
            rate_differs = sweep(sides, rate=0.0) != ref.open
    # a lane change below the witnessed one is not judged: counted as differing
    accel_differs |= p.corridor_rule == "sequence" and p.corridor_lateral_accel < SLOW_LANE_CHANGE
    return {"corridor_rule=width": width_differs, "corridor_side_horizon=inf": sides_differ,
            "corridor_lateral_accel=6": accel_differs,
            "corridor_ego_rate=False": rate_differs}
