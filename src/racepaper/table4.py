"""Table IV (beyond the paper): success against opponents that react.

The ``table4`` campaign (:func:`racepaper.campaign.table4_cases`) races Table III's draw on
the paper's track once per opponent behaviour (``constant``: the paper's; ``follow``,
``block``: :mod:`racepaper.traffic`), so the rows of one cell race the same starts.
:func:`table4` makes one row per (behaviour, number of opponents, speed bin) with the success
rate and its Wilson interval, the physical bound (the unobstructed ego against the opponents
at their constant starting speeds), the overtaking time, deadlocks, and the cases with a
contact by who was at fault.  Deterministic: the same campaign gives the same bytes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from .campaign import TABLE4_BINS
from .campaign_rows import (_BASE_COLS, _bin_index, _count, _flag, _outcomes, _rate, _require,
                            _success_block, bin_label)
from .traffic import BEHAVIOURS

__all__ = ["table4", "CAPTION"]

CAPTION = ("Table IV (beyond the paper): success rate after one lap on the paper's track "
           "against opponents that react, per behaviour (constant: the paper's opponents; "
           "follow: keeps its lane and slows behind a slower car by the intelligent driver "
           "model; block: as follow, and moves towards a car behind in its overtaking range; "
           "race: the racing strategy itself capped at the car's speed, planning around every "
           "other car), number of opponents and speed bin, the same starts for every behaviour. Wilson 95 % "
           "intervals; bound: the unobstructed minimum-time ego against the opponents at "
           "their starting speeds; collision cases by fault: the ego into an opponent "
           "(ego_fault_collision_cases), an opponent into the ego, two opponents; "
           "opponent_fallback_cases: races where a race opponent's own solvers fell back.")


def table4(df: pd.DataFrame, behaviours: Sequence[str] = BEHAVIOURS,
           counts: Sequence[int] = (1, 2, 3), bins=TABLE4_BINS) -> pd.DataFrame:
    """Table IV from the per-case rows of the ``table4`` campaign.

    Returns
    -------
    pandas.DataFrame
        One row per cell, behaviours outer, then counts, then bins: ``behaviour,
        n_opponents, speed_bin, speed_lo, speed_hi, cases, successes, success_rate, ci_low,
        ci_high, collision_cases`` (any contact of the ego), ``departure_cases, deadlocks,
        incomplete_cases, bound, success_over_bound, overtake_time_mean_s`` (over the cases
        whose every overtake ended), ``ego_fault_collision_cases,
        opponent_fault_collision_cases, between_opponents_cases, opponent_fallback_cases``
        (cases where a ``race`` opponent's own MPC-DCBF applied a fallback or its planner had
        no usable plan).

    Raises
    ------
    ValueError
        Empty table, a missing column (named), a duplicated case, or a case whose behaviour,
        number of opponents or bin is not one of the table's.
    """
    what = "table4"
    cols = (*_BASE_COLS, "bound_success", "behaviour", "ego_fault_steps",
            "opponent_fault_steps", "between_opponents_steps", "overtake_time_max",
            "opponent_cbf_failures", "opponent_planner_fallback_steps")
    _require(df, cols, what, unique=("campaign", "case"))
    beh = df["behaviour"].astype(str).to_numpy()
    bad = sorted(set(beh) - set(behaviours))
    if bad:
        raise ValueError(f"{what}: cases with behaviour {bad} not in {list(behaviours)}")
    n_opp = _count(df, "n_opponents", what)
    bad = sorted(set(n_opp.tolist()) - {int(c) for c in counts})
    if bad:
        raise ValueError(f"{what}: cases with n_opponents {bad} not in counts {list(counts)}")
    idx = _bin_index(df, bins, what)
    o = _outcomes(df, what)
    bound_ok = _flag(df, "bound_success", what)
    ot = df["overtake_time_max"].to_numpy(float)
    faults = {k: df[f"{k}_steps"].to_numpy(float) > 0
              for k in ("ego_fault", "opponent_fault", "between_opponents")}
    fallback = (df["opponent_cbf_failures"].to_numpy(float) > 0) \
        | (df["opponent_planner_fallback_steps"].to_numpy(float) > 0)
    rows = []
    for b_name in behaviours:
        for c in counts:
            for k, b in enumerate(tuple((float(a), float(h)) for a, h in bins)):
                m = (beh == b_name) & (n_opp == int(c)) & (idx == k)
                row = {"behaviour": b_name, "n_opponents": int(c), "speed_bin": bin_label(b),
                       "speed_lo": b[0], "speed_hi": b[1], **_success_block(o, m)}
                bound = _rate(int((m & bound_ok).sum()), int(m.sum()))
                done = ot[m][np.isfinite(ot[m])]
                rows.append({
                    **row, "bound": bound,
                    "success_over_bound": (row["success_rate"] / bound if np.isfinite(bound)
                                           and bound > 0 else np.nan),
                    "overtake_time_mean_s": float(done.mean()) if done.size else np.nan,
                    "ego_fault_collision_cases": int((m & faults["ego_fault"]).sum()),
                    "opponent_fault_collision_cases": int((m & faults["opponent_fault"]).sum()),
                    "between_opponents_cases": int((m & faults["between_opponents"]).sum()),
                    "opponent_fallback_cases": int((m & fallback).sum()),
                })
    return pd.DataFrame(rows)
