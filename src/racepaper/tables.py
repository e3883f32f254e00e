"""The paper's tables (I, II, III), the planner solve times and the ablation, from the campaigns.

Every builder is a pure function of the per-case campaign tables written by
``notebooks/04_campaign.ipynb`` (one row per case, the columns of
:func:`racepaper.campaign.run_case` and :func:`racepaper.experiments.race_metrics`) and returns
a new :class:`pandas.DataFrame`; :func:`racepaper.table_writers.write_table` writes one as
CSV (the data), Markdown (for reading) and LaTeX.  The paper's own numbers
(:mod:`racepaper.paper`, ``PAPER_*``) are put beside ours in every table; both are
re-exported here.

Definitions (those of :mod:`racepaper.passing`, written there once and stated in every
caption):

* every gap between two cars is taken on the circle of the lap (an opponent drawn more than
  one lap ahead is where it physically is);
* an overtake of opponent ``i`` *starts* at the first step the opponent is in the overtaking
  range (eq. (5)) and *ends* at the first later step the ego's rear is ahead of the
  opponent's front; the overtaking time is end minus start;
* a case *succeeds* after one lap when the lap is complete with 0 collisions (oriented-
  rectangle check), 0 track departures and every opponent overtaken, and still behind, at the
  ego's finish line;
* a *deadlock* is more than 10 s in a row behind an opponent in range;
* the *physical bound* of a cell is the share of its cases that an unobstructed ego on the
  minimum-lap-time lap (``data/<track>/ocp.csv``) passes by its finish line, the opponents at
  constant speed (per case: ``bound_success``, ``bound_overtake_time_0``).  No racer exceeds
  it; a published rate above it cannot be reproduced under these definitions.

Every table has one block of rows per track (column ``track``; the paper's track,
:data:`racepaper.track.PAPER_TRACK`, first).

Tables II, III and the ablation hold only deterministic columns (counts, rates, overtaking
times; never a solve time or a wall time), so the same campaign seed gives the same CSV
bytes.  The solve-time table and Table I hold measured times and change from run to run.

Speed bins are matched on the per-case ``speed_lo``/``speed_hi`` columns (to 1e-9); a case
whose bin is not one of ``bins`` is an error, not silently dropped.
The checked reads of the per-case columns live in :mod:`racepaper.campaign_rows`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from .campaign import SPEED_BINS
from .campaign_rows import (_BASE_COLS, _bin_index, _count, _flag, _numeric, _outcomes,
                            _per_track, _rate, _require, _success_block, _wilson, bin_label)
from .paper import PAPER_CASES, PAPER_SOLVE_MS, PAPER_TABLE1, PAPER_TABLE2, PAPER_TABLE3
from .sim import COLLISION_CAUSES
from . import registry
from .table_writers import DECIMALS, latex_table, markdown_table, write_table
from .track import PAPER_TRACK

__all__ = [
    "PAPER_CASES", "PAPER_TABLE2", "PAPER_TABLE3", "PAPER_SOLVE_MS", "PAPER_TABLE1",
    "CAMPAIGN_NAMES", "ABLATION_VARIANTS", "DEFINITIONS", "CAPTIONS", "DECIMALS",
    "load_campaigns", "stack_tracks", "check_table", "table2", "table3", "solve_time_table", "table1", "ablation_table",
    "markdown_table", "latex_table", "write_table", "bin_label",
]

#: The ablation variants, in table order (``full`` is the Table III campaign), from the
#: registry (:data:`racepaper.registry.ABLATION_VARIANTS`).
ABLATION_VARIANTS = ("full",) + registry.ABLATION_VARIANTS
#: The campaign CSVs the tables read on the paper's track (``make campaigns``), from the
#: registry (:func:`racepaper.registry.campaign_names`).
CAMPAIGN_NAMES = registry.campaign_names(PAPER_TRACK)

DEFINITIONS = (
    "Every gap between two cars is taken on the circle of the lap (an opponent drawn more than "
    "one lap ahead is where it physically is). An overtake starts at the first step the "
    "opponent is in the overtaking range (eq. (5)) and ends at the first later step the ego's "
    "rear is ahead of the opponent's front; the overtaking time is end minus start. Success "
    "after one lap: the lap completed with 0 collisions (oriented-rectangle check), 0 track "
    "departures and every opponent overtaken, and still behind, at the ego's finish line. "
    "Deadlock: more than 10 s in a row behind an opponent in range. Collision/departure "
    "cases: cases with at least one such step. Bound: the same definitions applied to an "
    "unobstructed ego on the minimum-lap-time lap, on the same cases (no racer can exceed "
    "it). CI: Wilson 95 % score interval."
)
#: Captions of the tables, each stating the definitions.
CAPTIONS = {
    "table2": ("Table II: time taken to overtake one leading vehicle per speed bin of the "
               "opponent (one opponent starting 10-30 m ahead of the ego at the origin; "
               "the race runs until the overtake is done), per track. Mean/median/min/max "
               "over the cases whose overtake completed (overtakes); bound_time_*: the "
               "overtaking time of the unobstructed ego on the minimum-lap-time lap on the "
               "same cases; paper_*: the paper's Table II (100 cases per bin, run on "
               "m_shape_icra2022). " + DEFINITIONS),
    "table3": ("Table III: success rate of overtaking 1-3 leading vehicles after one lap "
               "(opponents starting 5-15 m ahead), per track, number of opponents and speed "
               "bin, with its Wilson 95 % CI; bound: the physical bound of the cell (with its "
               "Wilson interval), success_over_bound = success_rate / bound; "
               "paper_success_rate: the paper's Table III (100 cases per cell, run on "
               "m_shape_icra2022; paper_in_ci: the paper's rate lies in our CI; "
               "paper_exceeds_bound: it lies above the bound's CI). " + DEFINITIONS),
    "solve_time": ("Planner solve time per track and number of opponents over the overtaking "
                   "steps (modes overtake and follow) of the Table III campaign. planner_ms_mean "
                   "and controller_ms_mean are exact per-step means (per-case means weighted "
                   "by the case's overtaking steps); per-step samples are not stored, so "
                   "planner_ms_median_cases and planner_ms_p90_cases are the median and the "
                   "90th percentile of the per-case medians; *_max the largest step. "
                   "planner_rate_hz = 1000 / planner_ms_mean, step_rate_hz = 1000 / "
                   "(planner + MPC-CBF mean). paper_planner_ms_mean: the paper's 39.21 / 39.41 "
                   "/ 40.23 ms (IPOPT, i7-9850). Wall-clock times: not reproducible to the "
                   "byte. " + DEFINITIONS),
    "table1": ("Table I: the paper's comparison of recent work on autonomous racing (rows "
               "taken from the paper), plus this reimplementation with the update frequency "
               "the measured mean planner solve time allows at the worst number of opponents "
               "(1-3). Update frequency: the optimization update frequency; N/A for "
               "learning-based approaches. Dynamics accuracy: Yes/No/N/A for a dynamic, "
               "kinematic, no model in the controller."),
    "ablation": ("Ablation: the Table III scenarios (1-3 opponents 5-15 m ahead, one lap) "
                 "raced by the full strategy and by variants without the planner "
                 "(mpc_cbf_only, the MPC-CBF alone as in [zeng2021safety]), with one region "
                 "only (single_region), without the region-switch penalty "
                 "(no_switch_penalty), with the paper's engagement (paper_range: the "
                 "planner started by the range of eq. (5) only, seeing only the cars in it) "
                 "and with the paper's barrier (paper_barrier: a circle of radius "
                 "sqrt(l^2 + d^2) around each opponent, the planner's lateral separation "
                 "0.5 m), with the MPC-DCBF linearized along the plan as in the paper "
                 "instead of along its last prediction (plan_linearization), bounding the "
                 "car's centre instead of its footprint (centre_bound), following at the "
                 "planner's overlap distance (no_follow_margin), with corridors judged by "
                 "the gap between their bounding cars (width_corridor), without the racing "
                 "line's heading in eq. (7)'s separation (no_separation_heading), with the "
                 "barrier's ds in plain Frenet s (frenet_ds), with the corridor check "
                 "keeping the ego on the region's side of every car in range however late "
                 "it reaches it (fixed_sides), with the MPC-DCBF's SQP stopped after 5 "
                 "iterations (sqp_max_iter_5), leaving a pass that is not exactly "
                 "feasible for following at once (no_keep_pass), with the planner's "
                 "separation margin and the barrier's clearance the same at every speed "
                 "(constant_margins), with the top and bottom regions' references bulging "
                 "to the track's edge as the paper's (boundary_reference), with the "
                 "MPC-DCBF's steering-rate weight 5 instead of 20 (steering_rate_5), with "
                 "a corridor open from 0.10 m at every speed instead of 0.15 m at racing "
                 "speed (narrow_corridors), with the selection comparing the candidates' "
                 "progress at the end of their plans as the paper's instead of 3 s ahead "
                 "(no_lookahead), with the corridor check's lane change at 6 m/s^2 "
                 "instead of 9 (lane_change_6), with the corridor check's lane change "
                 "from rest instead of from the ego's lateral rate (no_ego_rate), with "
                 "eq. (7)'s weight on the region's Bezier path at the authors' 20 instead of "
                 "5 (bezier_weight_20) and with all of the paper's choices at once "
                 "(paper: its engagement, barrier and separation, corridors judged by their "
                 "width, no commit rule, plain Frenet "
                 "ds in the barrier, the centre's bound, the plan's linearization, the "
                 "progress at the plan's end, the Bezier weight 20), on the "
                 "paper's track. overtake_time_mean_s: the mean of each race's longest "
                 "overtake [s], over the races with one. collision_<cause>: collision "
                 "cases by the cause of their first contact (ego_into_opponent: the ego's "
                 "front into the opponent's rear; opponent_from_behind: the opponent's front "
                 "into the ego's rear; side_contact). shared_scenarios: cases whose opponents "
                 "are identical "
                 "to a case of the full campaign; shared_success_rate and "
                 "reference_success_rate_on_shared: the variant's and the full strategy's "
                 "success rates on those same races (a paired comparison), "
                 "reference_overtake_time_on_shared_s the full strategy's "
                 "overtake_time_mean_s on them. " + DEFINITIONS),
}

# --------------------------------------------------------------------------- loading
def load_campaigns(campaign_dir, names: Sequence[str] = CAMPAIGN_NAMES) -> dict[str, pd.DataFrame]:
    """Read the campaign CSVs ``campaign_dir/<name>.csv``.

    Parameters
    ----------
    campaign_dir : str or os.PathLike
        Folder written by ``make campaigns`` (``notebooks/04_campaign.ipynb``).
    names : sequence of str
        Campaigns to read (default: every campaign the registry runs on the paper's track).

    Returns
    -------
    dict of str to pandas.DataFrame
        Campaign name -> its per-case table, in the order of ``names``.

    Raises
    ------
    FileNotFoundError
        If a file is missing; the message lists them and names ``make campaigns``.
    ValueError
        If a file holds no case.
    """
    folder = Path(campaign_dir)
    missing = [n for n in names if not (folder / f"{n}.csv").is_file()]
    if missing:
        raise FileNotFoundError(
            f"campaign table(s) {', '.join(m + '.csv' for m in missing)} not found in "
            f"{folder.resolve()}: run `make campaigns` (PROFILE=full or smoke) first")
    out = {}
    for n in names:
        df = pd.read_csv(folder / f"{n}.csv")
        if len(df) == 0:
            raise ValueError(f"{folder / (n + '.csv')}: the campaign has no case")
        out[n] = df
    return out


def stack_tracks(campaigns: Mapping[str, Mapping[str, pd.DataFrame]], name: str) -> pd.DataFrame:
    """The campaign ``name`` of every track of ``campaigns`` (track -> :func:`load_campaigns`),
    one table, the tracks in their order; a track without it is a ``KeyError`` naming both."""
    missing = [tr for tr, c in campaigns.items() if name not in c]
    if missing:
        raise KeyError(f"campaign {name!r} not loaded for track(s) {missing}")
    return pd.concat([c[name] for c in campaigns.values()], ignore_index=True)


def check_table(name: str, df: pd.DataFrame, n_rows: int, rate_cols: Sequence[str]) -> None:
    """Every cell present (``cases > 0``) and every rate in ``rate_cols`` a proportion in
    [0, 1]: a ``ValueError`` naming the table, the rows or the column otherwise (the tables
    notebook checks each table with it before writing)."""
    if len(df) != n_rows:
        raise ValueError(f"{name}: {len(df)} rows, expected {n_rows}")
    empty = df.index[df["cases"] <= 0].tolist()
    if empty:
        raise ValueError(f"{name}: no case in row(s) {empty}:\n{df.loc[empty].iloc[:, :5]}")
    for c in rate_cols:
        v = df[c].to_numpy(float)
        if not (np.all(np.isfinite(v)) and np.all((v >= 0) & (v <= 1))):
            raise ValueError(f"{name}: {c} outside [0, 1] or undefined: {v}")


# --------------------------------------------------------------------------- Table II
def table2(df: pd.DataFrame, bins=SPEED_BINS, tracks: Sequence[str] | None = None
           ) -> pd.DataFrame:
    """Table II: overtaking time of one opponent per track and speed bin, with the paper's.

    Parameters
    ----------
    df : pandas.DataFrame
        The ``table2`` campaign(s), one row per case (one opponent each), with ``track``,
        ``overtake_time_0`` and the bound's ``bound_overtake_time_0``.
    bins : sequence of (float, float)
        Speed bins [m/s]; one row each, in this order (default: the paper's four).
    tracks : sequence of str, optional
        The tracks, one block each, in this order (default: the paper's first, then by
        name); every case must be on one of them.

    Returns
    -------
    pandas.DataFrame
        One row per track and bin: ``track, speed_bin, speed_lo, speed_hi, cases,
        overtakes`` (cases whose overtake completed, i.e. ``overtake_time_0`` is defined),
        ``overtake_rate``, ``clean_overtakes`` (completed with no collision and no
        departure), ``overtake_time_{mean,median,min,max}_s`` (over the overtakes; NaN with
        none), ``bound_overtakes, bound_time_mean_s, bound_time_min_s`` (the unobstructed ego
        on the minimum-lap-time lap, same cases), ``collision_cases, departure_cases,
        deadlocks`` and the paper's ``paper_cases, paper_mean_s, paper_min_s, paper_max_s``
        (NaN for a bin the paper does not have).  No timing column: deterministic for a
        given seed.

    Raises
    ------
    ValueError
        Empty table, a missing or malformed column (named), a duplicated case, a case with
        other than one opponent or outside every bin or track.
    """
    what = "table2"
    _require(df, (*_BASE_COLS, "overtake_time_0", "bound_overtake_time_0"), what,
             unique=("track", "campaign", "case"))
    return _per_track(df, tracks, what, lambda d, tr: _table2_block(d, bins, what))


def _table2_block(df, bins, what) -> pd.DataFrame:
    n_opp = _count(df, "n_opponents", what)
    if np.any(n_opp != 1):
        raise ValueError(f"{what}: Table II has one opponent per case; found n_opponents "
                         f"{sorted(set(n_opp.tolist()))}")
    idx = _bin_index(df, bins, what)
    o = _outcomes(df, what)
    t_ot = _numeric(df, "overtake_time_0", what)
    t_b = _numeric(df, "bound_overtake_time_0", what)
    rows = []
    for k, b in enumerate(tuple((float(a), float(c)) for a, c in bins)):
        m = idx == k
        n = int(m.sum())
        done = m & np.isfinite(t_ot)
        t = t_ot[done]
        tb = t_b[m & np.isfinite(t_b)]
        clean = done & (o["collisions"] == 0) & (o["departures"] == 0)
        paper = PAPER_TABLE2.get(b, (math.nan,) * 3)
        rows.append({
            "speed_bin": bin_label(b), "speed_lo": b[0], "speed_hi": b[1], "cases": n,
            "overtakes": int(done.sum()), "overtake_rate": _rate(int(done.sum()), n),
            "clean_overtakes": int(clean.sum()),
            "overtake_time_mean_s": float(t.mean()) if t.size else math.nan,
            "overtake_time_median_s": float(np.median(t)) if t.size else math.nan,
            "overtake_time_min_s": float(t.min()) if t.size else math.nan,
            "overtake_time_max_s": float(t.max()) if t.size else math.nan,
            "bound_overtakes": int(tb.size),
            "bound_time_mean_s": float(tb.mean()) if tb.size else math.nan,
            "bound_time_min_s": float(tb.min()) if tb.size else math.nan,
            "collision_cases": int((m & (o["collisions"] > 0)).sum()),
            "departure_cases": int((m & (o["departures"] > 0)).sum()),
            "deadlocks": int((m & o["deadlock"]).sum()),
            "paper_cases": PAPER_CASES if b in PAPER_TABLE2 else 0,
            "paper_mean_s": paper[0], "paper_min_s": paper[1], "paper_max_s": paper[2],
        })
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- Table III
def table3(df: pd.DataFrame, counts: Sequence[int] = (1, 2, 3), bins=SPEED_BINS,
           tracks: Sequence[str] | None = None) -> pd.DataFrame:
    """Table III: success rate after one lap per (track, number of opponents, speed bin).

    Parameters
    ----------
    df : pandas.DataFrame
        The ``table3`` campaign(s) (or an ablation's), one row per case, with ``track`` and
        the bound's ``bound_success``.
    counts : sequence of int
        Numbers of opponents; one block of rows each (default 1, 2, 3).
    bins : sequence of (float, float)
        Speed bins [m/s] (default: the paper's four).
    tracks : sequence of str, optional
        As :func:`table2`.

    Returns
    -------
    pandas.DataFrame
        One row per cell, tracks outer, then counts, then bins: ``track, n_opponents,
        speed_bin, speed_lo, speed_hi, cases, successes, success_rate, ci_low, ci_high``
        (Wilson 95 %, NaN for an empty cell), ``collision_cases, departure_cases, deadlocks,
        incomplete_cases`` (the lap not completed: error or time limit), ``bound,
        bound_ci_low, bound_ci_high`` (the physical bound: the share of the cell's cases the
        unobstructed ego on the minimum-lap-time lap passes, with its Wilson interval),
        ``success_over_bound`` (NaN for a bound of 0), ``paper_success_rate, paper_cases,
        paper_in_ci`` (the paper's rate lies in ``[ci_low, ci_high]``; NA if either is
        missing) and ``paper_exceeds_bound`` (the paper's rate lies above
        ``bound_ci_high``).  Deterministic.

    Raises
    ------
    ValueError
        Empty table, a missing or malformed column (named), a duplicated case, a case whose
        number of opponents is not in ``counts``, whose bin is not in ``bins`` or whose track
        is not in ``tracks``.
    """
    what = "table3"
    _require(df, (*_BASE_COLS, "bound_success"), what, unique=("track", "campaign", "case"))
    return _per_track(df, tracks, what, lambda d, tr: _table3_block(d, counts, bins, what))


def _table3_block(df, counts, bins, what) -> pd.DataFrame:
    counts = tuple(int(c) for c in counts)
    n_opp = _count(df, "n_opponents", what)
    bad = sorted(set(n_opp.tolist()) - set(counts))
    if bad:
        raise ValueError(f"{what}: cases with n_opponents {bad} not in counts {list(counts)}")
    idx = _bin_index(df, bins, what)
    o = _outcomes(df, what)
    bound_ok = _flag(df, "bound_success", what)
    rows = []
    for c in counts:
        for k, b in enumerate(tuple((float(a), float(h)) for a, h in bins)):
            m = (n_opp == c) & (idx == k)
            row = {"n_opponents": c, "speed_bin": bin_label(b), "speed_lo": b[0],
                   "speed_hi": b[1], **_success_block(o, m)}
            n, kb = int(m.sum()), int((m & bound_ok).sum())
            bound = _rate(kb, n)
            row["bound"] = bound
            row["bound_ci_low"], row["bound_ci_high"] = _wilson(kb, n)
            row["success_over_bound"] = (row["success_rate"] / bound
                                         if np.isfinite(bound) and bound > 0 else math.nan)
            paper = PAPER_TABLE3.get(c, {}).get(b, math.nan)
            row["paper_success_rate"] = paper
            row["paper_cases"] = PAPER_CASES if np.isfinite(paper) else 0
            row["paper_in_ci"] = (
                pd.NA if not (np.isfinite(paper) and np.isfinite(row["ci_low"]))
                else bool(row["ci_low"] - 1e-12 <= paper <= row["ci_high"] + 1e-12))
            row["paper_exceeds_bound"] = (
                pd.NA if not (np.isfinite(paper) and np.isfinite(row["bound_ci_high"]))
                else bool(paper > row["bound_ci_high"] + 1e-12))
            rows.append(row)
    out = pd.DataFrame(rows)
    out["paper_in_ci"] = out["paper_in_ci"].astype("boolean")
    out["paper_exceeds_bound"] = out["paper_exceeds_bound"].astype("boolean")
    return out


# --------------------------------------------------------------------------- solve times
def _weighted_mean(values, weights) -> tuple[float, int]:
    ok = np.isfinite(values) & (weights > 0)
    w = weights[ok]
    if w.sum() == 0:
        return math.nan, 0
    return float(np.sum(values[ok] * w) / w.sum()), int(w.sum())


def solve_time_table(df: pd.DataFrame, counts: Sequence[int] = (1, 2, 3),
                     tracks: Sequence[str] | None = None) -> pd.DataFrame:
    """Planner and MPC-CBF solve times per track and number of opponents, beside the paper's.

    Parameters
    ----------
    df : pandas.DataFrame
        The ``table3`` campaign (one row per case) with ``planner_ms_{mean,median,max}``,
        ``controller_ms_{mean,max}`` (statistics over the case's overtaking steps, modes
        ``overtake`` and ``follow``) and ``overtake_steps, follow_steps``.
    counts : sequence of int
        Numbers of opponents; one row each (default 1, 2, 3).
    tracks : sequence of str, optional
        As :func:`table2`: one block of rows per track.

    Returns
    -------
    pandas.DataFrame
        One row per track and count: ``track, n_opponents, cases, cases_with_planner,
        planner_steps``,
        ``planner_ms_mean`` -- the exact mean over every overtaking step of every case (the
        per-case means weighted by the case's steps ``overtake_steps + follow_steps``),
        ``planner_ms_median_cases`` and ``planner_ms_p90_cases`` -- the median and 90th
        percentile of the per-case medians (the per-step samples are not in the table),
        ``planner_ms_max`` (largest step), ``planner_rate_hz = 1000 / planner_ms_mean``,
        ``controller_ms_mean`` (step-weighted, the MPC-CBF), ``controller_ms_max``,
        ``step_ms_mean`` (planner + controller), ``step_rate_hz``, and the paper's
        ``paper_planner_ms_mean, paper_rate_hz``, ``speedup_vs_paper`` (paper / ours).
        Cases without an overtaking step do not count; NaN where nothing is left.

    Raises
    ------
    ValueError
        Empty table, a missing or malformed column (named), a duplicated case.
    """
    what = "solve_time_table"
    cols = ("n_opponents", "planner_ms_mean", "planner_ms_median", "planner_ms_max",
            "controller_ms_mean", "controller_ms_max", "overtake_steps", "follow_steps")
    _require(df, cols, what, unique=("track", "campaign", "case"))
    return _per_track(df, tracks, what, lambda d, tr: _solve_block(d, counts, what))


def _solve_block(df, counts, what) -> pd.DataFrame:
    n_opp = _count(df, "n_opponents", what)
    steps = _count(df, "overtake_steps", what) + _count(df, "follow_steps", what)
    p_mean, p_med, p_max = (_numeric(df, c, what) for c in
                            ("planner_ms_mean", "planner_ms_median", "planner_ms_max"))
    c_mean, c_max = _numeric(df, "controller_ms_mean", what), _numeric(df, "controller_ms_max", what)
    rows = []
    for c in (int(v) for v in counts):
        m = n_opp == c
        pm, n_p = _weighted_mean(p_mean[m], steps[m])
        cm, _ = _weighted_mean(c_mean[m], steps[m])
        has_p = m & np.isfinite(p_med) & (steps > 0)
        med = p_med[has_p]
        pmx, cmx = p_max[m & np.isfinite(p_max)], c_max[m & np.isfinite(c_max)]
        paper = PAPER_SOLVE_MS.get(c, math.nan)
        step = pm + cm
        rows.append({
            "n_opponents": c, "cases": int(m.sum()), "cases_with_planner": int(has_p.sum()),
            "planner_steps": n_p, "planner_ms_mean": pm,
            "planner_ms_median_cases": float(np.median(med)) if med.size else math.nan,
            "planner_ms_p90_cases": float(np.percentile(med, 90)) if med.size else math.nan,
            "planner_ms_max": float(pmx.max()) if pmx.size else math.nan,
            "planner_rate_hz": 1e3 / pm if pm > 0 else math.nan,
            "controller_ms_mean": cm,
            "controller_ms_max": float(cmx.max()) if cmx.size else math.nan,
            "step_ms_mean": step, "step_rate_hz": 1e3 / step if step > 0 else math.nan,
            "paper_planner_ms_mean": paper, "paper_rate_hz": 1e3 / paper,
            "speedup_vs_paper": paper / pm if pm > 0 else math.nan,
        })
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- Table I
def table1(solve_df: pd.DataFrame) -> pd.DataFrame:
    """Table I: the paper's literature comparison plus this reimplementation's row.

    Parameters
    ----------
    solve_df : pandas.DataFrame
        The output of :func:`solve_time_table` (``n_opponents, planner_rate_hz,
        step_rate_hz, planner_ms_mean``); with a ``track`` column, the rows of the paper's
        track (:data:`racepaper.track.PAPER_TRACK`, else the first track) are used.

    Returns
    -------
    pandas.DataFrame
        :data:`PAPER_TABLE1` (one row per publication, the paper's "Ours" included) and a
        last row ``racepaper`` whose ``update_frequency_hz`` is the planner update rate our
        measured mean solve time allows at the worst number of opponents, and whose other
        attributes are the paper's (the same method); a ``notes`` column gives the rates per
        count and with the MPC-CBF.

    Raises
    ------
    ValueError
        Empty table or a missing column (named), or no finite planner rate.
    """
    what = "table1"
    _require(solve_df, ("n_opponents", "planner_ms_mean", "planner_rate_hz", "step_rate_hz"),
             what, unique=("track", "n_opponents"))
    if "track" in solve_df.columns:
        have = [str(t) for t in pd.unique(solve_df["track"])]
        use = PAPER_TRACK if PAPER_TRACK in have else have[0]
        solve_df = solve_df[solve_df["track"].astype(str) == use].reset_index(drop=True)
    rate = _numeric(solve_df, "planner_rate_hz", what)
    step = _numeric(solve_df, "step_rate_hz", what)
    n = _count(solve_df, "n_opponents", what)
    ok = np.isfinite(rate)
    if not ok.any():
        raise ValueError(f"{what}: no finite planner_rate_hz (no overtaking step measured)")
    worst = float(rate[ok].min())
    per = ", ".join(f"{c} opp. {r:.0f} Hz" for c, r in zip(n[ok], rate[ok]))
    st = step[np.isfinite(step)]
    out = PAPER_TABLE1.copy()
    out["notes"] = ""
    out.loc[out["publication"] == "Ours", "notes"] = (
        "paper: mean planner solve time 39.21 / 39.41 / 40.23 ms (1 / 2 / 3 opp.)")
    ours = dict(zip(PAPER_TABLE1.columns, ("Model-Based", "racepaper", "this reimplementation (measured)",
                               "Yes", "Yes", "Multiple", f"{worst:.0f}", "Yes", "Yes")))
    ours["notes"] = (f"planner: {per}; planner + MPC-CBF: "
                     f"{st.min():.0f} Hz (worst count)" if st.size else f"planner: {per}")
    return pd.concat([out, pd.DataFrame([ours])], ignore_index=True)


# --------------------------------------------------------------------------- ablation
def _finite_mean(values) -> float:
    """The mean of the finite ``values`` (NaN with none)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else math.nan


def _scenario_keys(df, decimals: int = 9) -> list:
    """One hashable key per case: its number of opponents and their (s0, e_y, v_x)."""
    n_opp = pd.to_numeric(df["n_opponents"], errors="coerce").fillna(-1).astype(int)
    keys = []
    for r, n in enumerate(n_opp.tolist()):
        key = [n]
        for i in range(max(n, 0)):
            for k in ("s0", "ey", "vx"):
                col = f"opp{i}_{k}"
                v = float(df[col].iloc[r]) if col in df.columns else math.nan
                key.append(round(v, decimals) if math.isfinite(v) else None)
        keys.append(tuple(key))
    return keys


def ablation_table(tables: Mapping[str, pd.DataFrame], reference: str = "full") -> pd.DataFrame:
    """The ablation: success, safety and deadlocks per strategy variant.

    Parameters
    ----------
    tables : mapping of str to pandas.DataFrame
        Variant name -> its per-case campaign table, e.g. ``{"full": table3_df,
        "mpc_cbf_only": ..., "single_region": ..., "no_switch_penalty": ...}``; one row per
        entry, in this order.
    reference : str
        The entry the others are compared with (default ``"full"``).

    Returns
    -------
    pandas.DataFrame
        One row per variant: ``variant, cases, successes, success_rate, ci_low, ci_high``
        (Wilson 95 %), ``collision_cases, departure_cases, deadlocks, incomplete_cases``,
        ``overtake_time_mean_s`` (the mean over the cases of each race's longest overtake,
        ``overtake_time_max``, over the races with one; NaN with none),
        ``collision_<cause>`` for each of :data:`racepaper.sim.COLLISION_CAUSES` (collision
        cases by the cause of their first contact),
        ``success_rate_minus_reference`` (overall rates), ``shared_scenarios`` (cases whose
        opponents -- count, start, offset and speed -- are those of a case of the reference)
        and, over those paired cases, ``shared_success_rate`` (this variant) and
        ``reference_success_rate_on_shared`` (the reference on the same races); NaN with no
        shared case; ``reference_overtake_time_on_shared_s``: the reference's
        ``overtake_time_mean_s`` on those races.  Deterministic.

    Raises
    ------
    ValueError
        No table, a missing reference, an empty table or a missing column (named, with the
        variant).
    """
    if not isinstance(tables, Mapping) or not tables:
        raise ValueError("ablation_table: expected a non-empty mapping variant -> DataFrame")
    if reference not in tables:
        raise ValueError(f"ablation_table: the reference {reference!r} is not among "
                         f"{list(tables)}")
    ref = tables[reference]
    _require(ref, (*_BASE_COLS, "collision_cause", "overtake_time_max"),
             f"ablation_table[{reference}]")
    ref_success, ref_ot = {}, {}
    for k, ok, t in zip(_scenario_keys(ref), _flag(ref, "success", f"ablation_table[{reference}]"),
                        _numeric(ref, "overtake_time_max", f"ablation_table[{reference}]")):
        ref_success.setdefault(k, bool(ok))
        ref_ot.setdefault(k, float(t))
    rows = []
    for name, df in tables.items():
        what = f"ablation_table[{name}]"
        _require(df, (*_BASE_COLS, "collision_cause", "overtake_time_max"), what)
        o = _outcomes(df, what)
        row = {"variant": str(name), **_success_block(o, np.ones(len(df), dtype=bool))}
        row["overtake_time_mean_s"] = _finite_mean(_numeric(df, "overtake_time_max", what))
        cause = df["collision_cause"].fillna("").astype(str).to_numpy()
        hit = o["collisions"] > 0
        unknown = sorted(set(cause[hit]) - set(COLLISION_CAUSES))
        if unknown:
            raise ValueError(f"{what}: collision_cause {unknown} not one of {COLLISION_CAUSES}")
        for c in COLLISION_CAUSES:
            row[f"collision_{c}"] = int((hit & (cause == c)).sum())
        keys = _scenario_keys(df)
        shared = np.array([k in ref_success for k in keys], dtype=bool)
        n_sh = int(shared.sum())
        row["shared_scenarios"] = n_sh
        row["shared_success_rate"] = _rate(int((o["success"] & shared).sum()), n_sh)
        row["reference_success_rate_on_shared"] = _rate(
            sum(ref_success[k] for k, sh in zip(keys, shared) if sh), n_sh)
        row["reference_overtake_time_on_shared_s"] = _finite_mean(
            [ref_ot[k] for k, sh in zip(keys, shared) if sh])
        rows.append(row)
    out = pd.DataFrame(rows)
    ref_rate = float(out.loc[out["variant"] == reference, "success_rate"].iloc[0])
    out.insert(out.columns.get_loc("ci_high") + 1, "success_rate_minus_reference",
               out["success_rate"] - ref_rate)
    return out
