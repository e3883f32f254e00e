"""Which recorded planner steps the overtaking figures show: evenly spread snapshots, the step
of Fig. 4, the corner case of Fig. 6 and the overtaking intervals of a race."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from .vehicles import _VEHICLE_LENGTH, _VEHICLE_WIDTH

__all__ = ["pick_snapshots", "pick_planner_step", "find_corner_case", "overtake_intervals"]

def pick_snapshots(records: Sequence[dict], n: int = 4, track=None,
                   s_range: tuple[float, float] | None = None, segment: str | None = None,
                   min_in_range: int = 1, mode: str | None = "overtake") -> list[int]:
    """Indices of ``n`` overtaking steps spread evenly in time, for snapshot figures.

    Parameters
    ----------
    records : sequence of dict
        :attr:`racepaper.strategy.RacingStrategy.records` of one race.
    n : int, optional
        How many. Default 4.
    track : racepaper.track.Track, optional
        Needed with ``s_range`` or ``segment``.
    s_range : (float, float), optional
        Keep only steps whose ego ``s`` (wrapped to the lap) lies in ``[lo, hi]``.
    segment : {"curve", "straight"}, optional
        Keep only steps with the ego on a curve (non-zero curvature) or on a straight.
    min_in_range : int, optional
        Keep only steps with at least this many opponents in range. Default 1.
    mode : str, optional
        Keep only steps of this strategy mode (the record's ``mode``; records without one count
        as ``"overtake"``): default ``"overtake"``, the steps that track the selected
        trajectory (``"follow"`` steps stay behind the opponents); None keeps every mode.

    Returns
    -------
    list of int
        Ascending indices into ``records`` of steps whose planner succeeded (fewer than ``n``
        when fewer qualify).
    """
    if segment not in (None, "curve", "straight"):
        raise ValueError(f"segment={segment!r}, expected 'curve', 'straight' or None")
    if (s_range is not None or segment is not None) and track is None:
        raise ValueError("pick_snapshots needs the track with s_range or segment")
    keep = []
    for i, r in enumerate(records):
        if not r["planner"].success or len(r.get("in_range", [])) < min_in_range:
            continue
        if mode is not None and r.get("mode", "overtake") != mode:
            continue
        s = float(r["x"][4])
        if s_range is not None:
            sw = float(track.wrap(s))
            if not s_range[0] <= sw <= s_range[1]:
                continue
        if segment is not None:
            on_curve = abs(float(track.curvature(s))) > 1e-9
            if on_curve != (segment == "curve"):
                continue
        keep.append(i)
    if len(keep) <= n:
        return keep
    pos = np.linspace(0, len(keep) - 1, int(n)).round().astype(int)
    return [keep[p] for p in pos]


def pick_planner_step(records: Sequence[dict], min_in_range: int = 2) -> int | None:
    """Index of the most telling planner step for the paper's Figs. 4 and 5.

    Among the overtaking steps (``mode == "overtake"``, the selected trajectory is tracked)
    with the most opponents in range (at least ``min_in_range``) whose every region QP
    succeeded, the one whose selected trajectory is feasible, keeps out of every opponent's
    ellipse (``n_inside == 0``) and lies between two opponents (a middle region, as in the
    paper's Fig. 4), with the most feasible candidates; ties go to the earliest step.

    Returns
    -------
    int or None
        Index into ``records``; None if no step has ``min_in_range`` opponents in range.
    """
    best, best_key = None, None
    for i, r in enumerate(records):
        pr = r["planner"]
        n = len(pr.candidates) - 1
        if n < min_in_range or not pr.success or int(pr.selected) < 0:
            continue
        cands = pr.candidates
        sel = cands[int(pr.selected)]
        key = (r.get("mode", "overtake") == "overtake", n, all(c.get("success") for c in cands),
               bool(sel.get("feasible")),
               sel.get("n_inside", 1) == 0,
               sel.get("above") is not None and sel.get("below") is not None,
               sum(bool(c.get("feasible")) for c in cands))
        if best_key is None or key > best_key:
            best, best_key = i, key
    return best


def _trajectory_ref(cand: dict) -> dict:
    """An optimized trajectory in the form of a reference (steps, times, s, e_y) for checks."""
    X = np.asarray(cand["x"], dtype=float)
    return {"k": np.asarray(cand["k"]), "t": np.asarray(cand["t"], dtype=float),
            "s": X[1:, 4], "ey": X[1:, 5]}


def _control_points_clear(cand: dict, opps: np.ndarray, vx: float, length: float, width: float,
                          margin: float) -> bool:
    """No control point inside an opponent's footprint plus margin, at the time the ego's
    constant-speed guess reaches the point's ``s`` (the test of ``curve_conflicts``)."""
    cp = np.asarray(cand["control_points"], dtype=float)
    t = (cp[:, 0] - cp[0, 0]) / max(float(vx), 1e-3)
    s_opp = opps[None, :, 0] + opps[None, :, 2] * t[:, None]
    hit = ((np.abs(cp[:, :1] - s_opp) < length + margin)
           & (np.abs(cp[:, 1:2] - opps[None, :, 1]) < width + margin))
    inside = (cp[1:3, 1] >= cand["lo"] - 1e-9) & (cp[1:3, 1] <= cand["hi"] + 1e-9)
    return bool(not hit.any() and inside.all())


def find_corner_case(records: Sequence[dict], length: float = _VEHICLE_LENGTH,
                     width: float = _VEHICLE_WIDTH, margin: float = 0.15,
                     ey_max: float | None = None) -> dict | None:
    """The best example of the paper's Fig. 6 among recorded planner steps.

    A candidate qualifies when its Bezier reference enters an opponent's footprint plus
    ``margin`` (:func:`racepaper.planning.geometry.curve_conflicts`), its control points do not
    (:func:`_control_points_clear`: the inner two lie in the region, none is inside an
    opponent's box when the ego's guess gets there) and its optimized trajectory is feasible,
    free of conflicts and (with ``ey_max``) within ``|e_y| <= ey_max``.  Among those the one
    whose curve enters the opponent's footprint itself (no margin) at the most steps wins, then
    the one with the most conflicting steps, then the largest lateral difference between the
    ego and the opponent (the paper's "approaching with a large lateral difference").

    Parameters
    ----------
    records : sequence of dict
        :attr:`racepaper.strategy.RacingStrategy.records` (or dicts with ``x`` and ``planner``).
    length, width : float, optional
        Vehicle size [m].
    margin : float, optional
        Margin of the conflict test [m] (``PlannerParams.safety_margin``). Default 0.15.
    ey_max : float, optional
        Bound on the optimized trajectory's ``|e_y|`` [m] (e.g. ``half_width - width / 2``: the
        footprint on the track); no bound by default.

    Returns
    -------
    dict or None
        ``record`` (index), ``candidate`` (index), ``opponent`` (row of ``planner.opponents``),
        ``conflicts`` (steps k), ``deep`` (steps inside the bare footprint), ``dey``
        (|e_y ego - e_y opponent| [m]); None if no step qualifies.
    """
    from ..planning.geometry import curve_conflicts

    best, best_key = None, None
    for i, r in enumerate(records):
        pr = r["planner"]
        o = np.asarray(pr.opponents, dtype=float).reshape(-1, 3)
        x = np.asarray(r["x"], dtype=float)
        for j, c in enumerate(pr.candidates):
            if c.get("x") is None or not c.get("success") or not c.get("feasible"):
                continue
            if len(curve_conflicts(_trajectory_ref(c), o, length, width, margin)):
                continue
            if ey_max is not None and np.abs(np.asarray(c["x"], dtype=float)[:, 5]).max() > ey_max:
                continue
            if not _control_points_clear(c, o, float(x[0]), length, width, margin):
                continue
            for m in range(len(o)):
                k = curve_conflicts(c, o[m:m + 1], length, width, margin)
                if not len(k):
                    continue
                dey = abs(float(x[5]) - float(o[m, 1]))
                deep = len(curve_conflicts(c, o[m:m + 1], length, width, 0.0))
                key = (deep, len(k), round(dey, 3))
                if best_key is None or key > best_key:
                    best_key = key
                    best = {"record": i, "candidate": j, "opponent": m, "conflicts": k,
                            "deep": deep, "dey": dey}
    return best


def overtake_intervals(ego_df: pd.DataFrame, column: str = "s", mode: str = "overtake"
                       ) -> list[tuple[float, float]]:
    """Contiguous runs of ``mode`` (default ``"overtake"``) in an ego log, as ``(start, end)`` of
    ``column``; each run extends to the next step (its input acts until then)."""
    if "mode" not in ego_df.columns:
        raise ValueError("ego_df lacks the 'mode' column (expected a RacingStrategy log)")
    on = (ego_df["mode"].astype(str) == mode).to_numpy()
    v = ego_df[column].to_numpy(dtype=float)
    out, start = [], None
    for i, flag in enumerate(on):
        if flag and start is None:
            start = i
        if start is not None and (not flag or i == len(on) - 1):
            end = i if flag else i - 1
            # the interval runs to the next step (the overtaking input acts until then)
            out.append((float(v[start]), float(v[min(end + 1, len(v) - 1)])))
            start = None
    return out
