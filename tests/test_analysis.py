"""What the figures show, chosen on its own: the selection and search functions of
racepaper.analysis on small records built here (no race needed)."""

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from racepaper.analysis import (ShowcaseRace, choose_race, find_corner_case, is_clean,
                                lmpc_terminal_in_hull, overtake_intervals,
                                pick_control_point_regions, pick_planner_step, pick_snapshots,
                                race_summary_row)
from racepaper.planning.results import Candidate, PlannerResult
from racepaper.strategy import StepRecord
from racepaper.track import Track


def _cand(region=0, **outcome):
    k = np.arange(1, 4)
    return Candidate(region=region, lo=-1.0, hi=1.0, above=None, below=None,
                     feasible_width=True, control_points=np.zeros((4, 2)), s_end=1.0,
                     ey_mid=0.0, k=k, t=0.1 * k, s=0.1 * k, ey=np.zeros(3), **outcome)


def _record(s, n_in_range=1, success=True, mode="overtake", candidates=None, selected=0):
    cands = candidates or [_cand(j) for j in range(n_in_range + 1)]
    pr = PlannerResult(success=success, status="", candidates=cands, selected=selected,
                       opponents=np.zeros((n_in_range, 3)))
    return StepRecord(t=0.0, x=np.array([2.0, 0, 0, 0, float(s), 0]),
                      opponents=np.zeros((n_in_range, 3)), in_range=np.arange(n_in_range),
                      planner=pr, mode=mode)


@pytest.fixture(scope="module")
def track():
    return Track.from_name("l_shape")


def test_pick_snapshots_filters_then_spreads_evenly(track):
    recs = [_record(0.1 * i, n_in_range=1 + (i % 2)) for i in range(20)]
    recs[3].planner.success = False
    recs[5].mode = "follow"
    idx = pick_snapshots(recs, 4)
    # kept: 0-2, 4, 6-19 (18); positions 0, 6, 11, 17 of them, ends included
    assert idx == [0, 8, 13, 19]
    assert 3 not in pick_snapshots(recs, 100) and 5 not in pick_snapshots(recs, 100)
    assert 5 in pick_snapshots(recs, 100, mode=None)
    two = pick_snapshots(recs, 100, min_in_range=2)
    assert two and all(len(recs[i].in_range) >= 2 for i in two)
    assert pick_snapshots(recs, 3, s_range=(0.0, 0.45), track=track) == [0, 2, 4]
    # l_shape starts with a 1 m straight, then an arc
    on_curve = [_record(s) for s in (0.5, 2.0, 3.0)]
    assert pick_snapshots(on_curve, 5, track, segment="straight") == [0]
    assert pick_snapshots(on_curve, 5, track, segment="curve") == [1, 2]
    with pytest.raises(ValueError, match="segment"):
        pick_snapshots(recs, 2, track, segment="hairpin")
    with pytest.raises(ValueError, match="needs the track"):
        pick_snapshots(recs, 2, segment="curve")


def test_pick_planner_step_prefers_a_feasible_middle_region_with_the_most_cars():
    ok = {"success": True, "feasible": True, "n_inside": 0}

    def cands(*kinds):
        return [_cand(j, **kind) for j, kind in enumerate(kinds)]

    def _middle(j):
        c = _cand(j, success=True, feasible=True, n_inside=0)
        c.above, c.below = 1, 0
        return c

    two = [_record(1.0, 2, candidates=cands(ok, ok, ok), selected=0),   # a boundary region
           _record(2.0, 2, candidates=[_cand(0, **ok), _middle(1), _cand(2, **ok)],
                   selected=1),                                          # between two cars
           _record(3.0, 1, candidates=[_cand(0, **ok), _middle(1)], selected=1)]  # one car
    assert pick_planner_step(two, min_in_range=2) == 1
    assert pick_planner_step(two, min_in_range=3) is None
    two[1].mode = "follow"                       # following steps rank below overtaking ones
    assert pick_planner_step(two, min_in_range=2) == 0


def test_overtake_intervals_run_to_the_next_step():
    ego = pd.DataFrame({"s": [0.0, 1.0, 2.0, 3.0, 4.0, 5.0],
                        "mode": ["lmpc", "overtake", "overtake", "lmpc", "overtake", "overtake"]})
    assert overtake_intervals(ego) == [(1.0, 3.0), (4.0, 5.0)]
    assert overtake_intervals(ego, mode="lmpc") == [(0.0, 1.0), (3.0, 4.0)]
    with pytest.raises(ValueError, match="'mode' column"):
        overtake_intervals(ego.drop(columns="mode"))


def test_find_corner_case_needs_a_feasible_trajectory_whose_reference_conflicts():
    assert find_corner_case([]) is None
    bad = [_cand(0), _cand(1)]                      # not solved: no trajectory
    assert find_corner_case([_record(1.0, 1, candidates=bad)]) is None


def test_lmpc_terminal_in_hull():
    ss = np.zeros((4, 6))
    ss[:, 4] = [0.0, 1.0, 1.0, 0.0]
    ss[:, 5] = [0.0, 0.0, 1.0, 1.0]
    lmpc = SimpleNamespace(last_selection={"SS": ss})
    inside = SimpleNamespace(x=np.array([[0, 0, 0, 0, 0.5, 0.5]]))
    edge = SimpleNamespace(x=np.array([[0, 0, 0, 0, 1.0005, 0.5]]))        # within tol
    out = SimpleNamespace(x=np.array([[0, 0, 0, 0, 1.2, 0.5]]))
    assert lmpc_terminal_in_hull(lmpc, inside) and lmpc_terminal_in_hull(lmpc, edge)
    assert not lmpc_terminal_in_hull(lmpc, out)
    flat = SimpleNamespace(last_selection={"SS": np.zeros((3, 6))})        # no area: not inside
    assert not lmpc_terminal_in_hull(flat, inside)


def _race(label, collisions=0, departures=0, overtaken=1, complete=True):
    m = {"complete": complete, "collisions": collisions, "departures": departures,
         "all_overtaken": overtaken == 1, "overtaken": overtaken, "n_opponents": 1,
         "lap_time": 5.0, "overtake_steps": 3}
    res = SimpleNamespace(ego=pd.DataFrame({"mode": ["lmpc", "follow", "overtake"]}))
    return ShowcaseRace(label=label, opponents=[[1.0, 0.0, 0.5]], res=res,
                        metrics=SimpleNamespace(**m),
                        records=[], pass_s=[2.345], planner_failures=0)


def test_choose_race_takes_the_first_clean_one_else_the_least_bad():
    outcomes = iter([_race("a", collisions=2), _race("b"), _race("c")])
    raced = []

    def race(opps, label):
        raced.append(label)
        return next(outcomes)

    best, tried = choose_race([[1], [2], [3]], race, is_clean, label="curve")
    assert best.label == "b" and best.clean and raced == ["curve #0", "curve #1"]
    assert [r.clean for r in tried] == [False, True]
    dirty = iter([_race("a", collisions=2), _race("b", departures=1, overtaken=0),
                  _race("c", departures=1)])
    best, tried = choose_race([[1], [2], [3]], lambda o, l: next(dirty), is_clean)
    assert best.label == "c" and len(tried) == 3 and not any(r.clean for r in tried)
    with pytest.raises(ValueError, match="no candidate"):
        choose_race([], race, is_clean, label="x")


def test_is_clean_and_the_summary_row(track):
    assert is_clean(_race("a")) and not is_clean(_race("a", complete=False))
    assert not is_clean(_race("a"), track, segment="curve", n_snapshots=1)   # no records
    row = race_summary_row(_race("a"))
    assert row["following steps"] == 1 and row["passed at s [m]"] == [2.3]
    assert row["overtaken"] == "1/1"


def test_pick_control_point_regions_a_boundary_one_and_a_middle_one():
    def cand(j, feasible=True, J=0.0):
        return _cand(j, success=True, feasible=feasible, n_inside=0, J_s=J)

    pr = _record(1.0, 2, candidates=[cand(0, J=5.0), cand(1, J=3.0), cand(2, False, 1.0)],
                 selected=1).planner
    assert pick_control_point_regions(pr) == (0, 1)      # region 2 is infeasible
    pr.selected = 2
    assert pick_control_point_regions(pr) == (2, 1)      # the selected one comes first
    with pytest.raises(ValueError, match="need 2"):
        pick_control_point_regions(_record(1.0, 1).planner)
