"""What the figures show, chosen and searched for: the races of the overtaking figures (one
clean race per figure from an ordered list of candidate scenarios, :func:`choose_race`), which
of their recorded planner steps each figure draws (evenly spread snapshots, the step of Fig. 4,
the corner case of Fig. 6), the overtaking intervals of a race and whether an LMPC step ends in
its safe set's hull (Fig. 3).  No drawing here (:mod:`racepaper.figures` draws); every function
is tested on its own (``tests/test_analysis.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from .experiments import RaceMetrics
from .params import VehicleParams
from .planning.results import Candidate
from .strategy import StepRecord

__all__ = ["pick_snapshots", "pick_planner_step", "pick_control_point_regions", "CornerCase", "find_corner_case", "overtake_intervals",
           "lmpc_terminal_in_hull", "ShowcaseRace", "race_showcase", "is_clean", "choose_race",
           "race_summary_row"]

_VEHICLE = VehicleParams()

def pick_snapshots(records: Sequence[StepRecord], n: int = 4, track=None,
                   s_range: tuple[float, float] | None = None, segment: str | None = None,
                   min_in_range: int = 1, mode: str | None = "overtake") -> list[int]:
    """Indices of ``n`` overtaking steps spread evenly in time, for snapshot figures.

    Parameters
    ----------
    records : sequence of StepRecord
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
        Keep only steps of this strategy mode (the record's ``mode``): default
        ``"overtake"``, the steps that track the selected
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
        if not r.planner.success or len(r.in_range) < min_in_range:
            continue
        if mode is not None and r.mode != mode:
            continue
        s = float(r.x[4])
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


def pick_planner_step(records: Sequence[StepRecord], min_in_range: int = 2) -> int | None:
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
        pr = r.planner
        n = len(pr.candidates) - 1
        if n < min_in_range or not pr.success or int(pr.selected) < 0:
            continue
        cands = pr.candidates
        sel = cands[int(pr.selected)]
        key = (r.mode == "overtake", n, all(c.success for c in cands),
               bool(sel.feasible),
               sel.n_inside == 0,
               sel.above is not None and sel.below is not None,
               sum(bool(c.feasible) for c in cands))
        if best_key is None or key > best_key:
            best, best_key = i, key
    return best


def pick_control_point_regions(pr) -> tuple[int, int]:
    """The two candidates of a planner step that the paper's Fig. 5 shows: one region next to
    the track boundary (region ``0`` or ``n``) and one between two opponents, each the selected
    one if it is of that kind, else the feasible one of least selection cost.  A
    ``ValueError`` for a step with fewer than two opponents (no middle region)."""
    n = len(pr.candidates)
    if n < 3:
        raise ValueError(f"pick_control_point_regions: {n - 1} opponent(s) in range, need 2 "
                         "for a region between two opponents")

    def by_cost(j):
        return (j != pr.selected, not pr.candidates[j].feasible, pr.candidates[j].J_s)

    return min((0, n - 1), key=by_cost), min(range(1, n - 1), key=by_cost)


def _trajectory_ref(cand: Candidate) -> Candidate:
    """An optimized trajectory in the form of a reference (its ``s`` and ``e_y`` at the steps)
    for the conflict test."""
    X = np.asarray(cand.x, dtype=float)
    return replace(cand, s=X[1:, 4], ey=X[1:, 5])


def _control_points_clear(cand: Candidate, opps: np.ndarray, vx: float, length: float, width: float,
                          margin: float) -> bool:
    """No control point inside an opponent's footprint plus margin, at the time the ego's
    constant-speed guess reaches the point's ``s`` (the test of ``curve_conflicts``)."""
    cp = np.asarray(cand.control_points, dtype=float)
    t = (cp[:, 0] - cp[0, 0]) / max(float(vx), 1e-3)
    s_opp = opps[None, :, 0] + opps[None, :, 2] * t[:, None]
    hit = ((np.abs(cp[:, :1] - s_opp) < length + margin)
           & (np.abs(cp[:, 1:2] - opps[None, :, 1]) < width + margin))
    inside = (cp[1:3, 1] >= cand.lo - 1e-9) & (cp[1:3, 1] <= cand.hi + 1e-9)
    return bool(not hit.any() and inside.all())


@dataclass(frozen=True)
class CornerCase:
    """The paper's Fig. 6 found among recorded planner steps (:func:`find_corner_case`)."""

    record: int
    """Index into the records searched."""
    candidate: int
    """Index into that step's :attr:`PlannerResult.candidates`."""
    opponent: int
    """Row of the step's ``planner.opponents`` the reference conflicts with."""
    conflicts: np.ndarray
    """The steps ``k`` where the reference enters the opponent's footprint plus margin."""
    deep: int
    """How many of them enter the bare footprint."""
    dey: float
    """Lateral difference between the ego and the opponent [m]."""


def find_corner_case(records: Sequence[StepRecord], length: float = _VEHICLE.length,
                     width: float = _VEHICLE.width, margin: float = 0.15,
                     ey_max: float | None = None) -> CornerCase | None:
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
    records : sequence of StepRecord
        :attr:`racepaper.strategy.RacingStrategy.records` (or records built by hand).
    length, width : float, optional
        Vehicle size [m].
    margin : float, optional
        Margin of the conflict test [m] (``PlannerParams.safety_margin``). Default 0.15.
    ey_max : float, optional
        Bound on the optimized trajectory's ``|e_y|`` [m] (e.g. ``half_width - width / 2``: the
        footprint on the track); no bound by default.

    Returns
    -------
    CornerCase or None
        None if no step qualifies.
    """
    from .planning.geometry import curve_conflicts

    best, best_key = None, None
    for i, r in enumerate(records):
        pr = r.planner
        o = np.asarray(pr.opponents, dtype=float).reshape(-1, 3)
        x = np.asarray(r.x, dtype=float)
        for j, c in enumerate(pr.candidates):
            if c.x is None or not c.success or not c.feasible:
                continue
            if len(curve_conflicts(_trajectory_ref(c), o, length, width, margin)):
                continue
            if ey_max is not None and np.abs(np.asarray(c.x, dtype=float)[:, 5]).max() > ey_max:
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
                    best = CornerCase(record=i, candidate=j, opponent=m, conflicts=k,
                                      deep=deep, dey=dey)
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


def lmpc_terminal_in_hull(lmpc, res, tol: float = 1e-3) -> bool:
    """Whether the predicted terminal state of ``res`` lies in the ``(s, e_y)`` hull of the
    selected safe-set points (the projection of their 6-D convex hull).

    Points within ``tol`` [m] outside an edge count as inside (a terminal state on the hull's
    boundary, a convex combination of two points, is the common case).
    """
    from scipy.spatial import ConvexHull, QhullError

    pts = np.asarray(lmpc.last_selection["SS"], dtype=float)[:, [4, 5]]
    xn = np.asarray(res.x, dtype=float)[-1, [4, 5]]
    try:
        hull = ConvexHull(pts)
    except QhullError:
        return False
    return bool(np.all(hull.equations[:, :2] @ xn + hull.equations[:, 2] <= tol))


# --------------------------------------------------------------------------- figure races
@dataclass
class ShowcaseRace:
    """One race of the overtaking figures: what it raced and what it recorded."""

    label: str
    """Its name in the tables (``"curve #0"``)."""
    opponents: list
    """``[s0, e_y, v_x]`` per opponent."""
    res: object
    """The :class:`racepaper.sim.ClosedLoopResult`."""
    metrics: RaceMetrics
    """:func:`racepaper.experiments.race_metrics` of the race."""
    records: list[StepRecord]
    """The strategy's recorded planned steps (:attr:`RacingStrategy.records`)."""
    pass_s: list
    """Ego ``s`` where each opponent was passed (NaN: not passed in the lap)."""
    planner_failures: int
    """Steps where every region's QP failed."""
    clean: bool = False
    """Set by :func:`choose_race`: complete, no collision, no departure, every opponent
    overtaken (and, for a snapshot figure, enough steps on its segment)."""
    info: dict = field(default_factory=dict)
    """Anything else a caller keeps with it."""


def race_showcase(track, data, opponents, seed: int, label: str = "",
                  planner_params=None) -> ShowcaseRace:
    """Race the strategy once against ``opponents`` (``[s0, e_y, v_x]`` each) with a fresh
    racing stack (so the result depends on nothing raced before), recording every overtaking
    step."""
    from .experiments import Scenario, run_scenario
    from .sim import Opponent
    from .strategy import make_racer
    racer = make_racer(track, data, planner_params=planner_params)
    racer.record = True
    scenario = Scenario(seed=int(seed), label=label,
                        opponents=tuple(Opponent(*map(float, o)) for o in opponents))
    res, metrics = run_scenario(racer, scenario, data)
    ego = res.ego
    pass_s = [float(np.interp(t, ego["t"], ego["s"])) if np.isfinite(t) else np.nan
              for t in metrics.pass_times]
    return ShowcaseRace(label=label, opponents=[list(map(float, o)) for o in opponents],
                        res=res, metrics=metrics, records=list(racer.records), pass_s=pass_s,
                        planner_failures=int(racer.n_planner_failures))


def is_clean(race: ShowcaseRace, track=None, segment: str | None = None,
             n_snapshots: int = 4) -> bool:
    """Complete, no collision, no departure, every opponent overtaken; with ``segment``
    (``"curve"`` or ``"straight"``) also at least ``n_snapshots`` overtaking steps with two
    opponents in range on that kind of segment (:func:`pick_snapshots`)."""
    m = race.metrics
    ok = bool(m.complete and m.collisions == 0 and m.departures == 0 and m.all_overtaken)
    if ok and segment is not None:
        ok = len(pick_snapshots(race.records, 10 ** 6, track, segment=segment,
                                min_in_range=2)) >= n_snapshots
    return ok


def choose_race(candidates: Sequence, race: Callable[[list, str], ShowcaseRace],
                clean: Callable[[ShowcaseRace], bool], label: str = ""
                ) -> tuple[ShowcaseRace, list[ShowcaseRace]]:
    """Race ``candidates`` (opponent lists) in order with ``race(opponents, label)`` until one
    is ``clean``; return it with every race tried.  If none is, the least bad: the fewest
    collision and departure steps, then the most opponents overtaken, then the earliest."""
    if not len(candidates):
        raise ValueError(f"choose_race({label!r}): no candidate scenario")
    tried = []
    for j, opps in enumerate(candidates):
        r = race(opps, f"{label} #{j}")
        r.clean = bool(clean(r))
        tried.append(r)
        if r.clean:
            return r, tried
    best = min(tried, key=lambda r: (r.metrics.collisions + r.metrics.departures,
                                     -r.metrics.overtaken))
    return best, tried


def race_summary_row(race: ShowcaseRace) -> dict:
    """One row of the notebook's race table."""
    m = race.metrics
    return {"race": race.label, "opponents [s0, e_y, v_x]": race.opponents, "clean": race.clean,
            "collisions": m.collisions, "departures": m.departures,
            "overtaken": f"{m.overtaken}/{m.n_opponents}",
            "lap time [s]": round(m.lap_time, 2), "overtaking steps": m.overtake_steps,
            "following steps": int((race.res.ego["mode"] == "follow").sum()),
            "passed at s [m]": [round(v, 1) for v in race.pass_s]}

