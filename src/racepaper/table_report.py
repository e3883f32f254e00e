"""The tables in words: what notebook 05 prints under the tables it writes (for each track
Table II and III beside the bound and the paper, which of the paper's cells the bound rules
out, the planner's solve times, Table I's update rate and the ablation)."""

from __future__ import annotations

import functools
import io
from collections.abc import Sequence

import pandas as pd

from . import tables as T
from .campaign import SPEED_BINS
from .track import PAPER_TRACK

__all__ = ["describe_tables"]


def describe_tables(t2: pd.DataFrame, t3: pd.DataFrame, solve: pd.DataFrame, t1: pd.DataFrame,
                    ab: pd.DataFrame, tracks: Sequence[str], profile: str) -> str:
    """The summary of the tables built by :mod:`racepaper.tables` (Table II ``t2``, Table III
    ``t3``, the solve times ``solve``, Table I ``t1``, the ablation ``ab``) for ``tracks``."""
    buf = io.StringIO()

    write = functools.partial(print, file=buf)

    with pd.option_context("display.width", 160):
        write(f"profile {profile}: {int(t3['cases'].min())}-{int(t3['cases'].max())} cases per Table III "
              f"cell, {int(t2['cases'].min())}-{int(t2['cases'].max())} per Table II bin (paper: 100)\n")

        for tr in tracks:
            a2 = t2[t2["track"] == tr]
            write(f"Table II on {tr}, overtaking time of one opponent [s] (ours over completed "
                  "overtakes | unobstructed minimum-time ego | paper)")
            write(pd.DataFrame({
                "speed [m/s]": a2["speed_bin"],
                "done/cases": [f"{a}/{b}" for a, b in zip(a2["overtakes"], a2["cases"])],
                "mean": a2["overtake_time_mean_s"], "bound mean": a2["bound_time_mean_s"],
                "paper mean": a2["paper_mean_s"], "min": a2["overtake_time_min_s"],
                "bound min": a2["bound_time_min_s"], "paper min": a2["paper_min_s"],
                "max": a2["overtake_time_max_s"], "paper max": a2["paper_max_s"],
                "collision cases": a2["collision_cases"], "departure cases": a2["departure_cases"]})
                .round(3).to_string(index=False), "\n")

        for tr in tracks:
            a3 = t3[t3["track"] == tr]
            write(f"Table III on {tr}, success rate after one lap: ours [Wilson 95 % CI] | bound | paper")
            cell = [f"{r:.2f} [{lo:.2f}, {hi:.2f}] | {b:.2f} | {p:.2f}" for r, lo, hi, b, p in
                    zip(a3["success_rate"], a3["ci_low"], a3["ci_high"], a3["bound"],
                        a3["paper_success_rate"])]
            write(a3.assign(cell=cell).pivot(index="n_opponents", columns="speed_bin", values="cell")
                  .reindex(columns=[T.bin_label(b) for b in SPEED_BINS]).to_string())
            write(f"paper's rate inside our CI in {int(a3['paper_in_ci'].sum())} of {len(a3)} cells; "
                  f"collision cases {int(a3['collision_cases'].sum())}, departure cases "
                  f"{int(a3['departure_cases'].sum())}, deadlocks {int(a3['deadlocks'].sum())}; "
                  f"ours / bound over the table: {a3['successes'].sum() / max(1, round((a3['bound'] * a3['cases']).sum())):.2f}")
            above = a3[a3["paper_exceeds_bound"].fillna(False).astype(bool)]
            if len(above):
                cells = "; ".join(
                    f"{int(r.n_opponents)} opponent{'s' if r.n_opponents > 1 else ''} at {r.speed_bin} m/s "
                    f"(paper {r.paper_success_rate:.2f}, bound {r.bound:.2f} [{r.bound_ci_low:.2f}, "
                    f"{r.bound_ci_high:.2f}])" for r in above.itertuples())
                write(f"On {tr}, {len(above)} of the paper's {len(a3)} cells lie above the physical "
                      f"bound's 95 % interval, so no racer can reproduce them there: {cells}.\n")
            else:
                write(f"On {tr}, none of the paper's {len(a3)} cells lies above the physical bound's "
                      "95 % interval.\n")

        write("Planner solve time per step [ms] (ours | paper) and the update rate it allows [Hz]")
        write(solve[["track", "n_opponents", "planner_steps", "planner_ms_mean", "paper_planner_ms_mean",
                     "planner_ms_median_cases", "planner_ms_p90_cases", "planner_rate_hz",
                     "paper_rate_hz", "controller_ms_mean", "step_rate_hz"]].round(2).to_string(index=False))
        for tr in tracks:
            sv = solve[solve["track"] == tr]
            spread = sv["planner_ms_mean"].max() / sv["planner_ms_mean"].min()
            write(f"{tr}: max/min mean planner time over 1-3 opponents: ours {spread:.2f}, paper "
                  f"{max(T.PAPER_SOLVE_MS.values()) / min(T.PAPER_SOLVE_MS.values()):.2f}")
        write()
        write("Table I, update frequency [Hz]: paper 'Ours' "
              f"{t1.loc[t1['publication'] == 'Ours', 'update_frequency_hz'].item()}, this "
              f"reimplementation {t1['update_frequency_hz'].iloc[-1]} ({t1['notes'].iloc[-1]})\n")

        write(f"Ablation on {PAPER_TRACK} (Table III scenarios), success rate [Wilson 95 % CI], "
              "collision cases by cause")
        write(ab[["variant", "cases", "successes", "success_rate", "ci_low", "ci_high",
                  "collision_cases", "collision_ego_into_opponent", "collision_opponent_from_behind",
                  "collision_side_contact", "departure_cases", "deadlocks", "shared_scenarios",
                  "shared_success_rate", "reference_success_rate_on_shared"]]
              .round(3).to_string(index=False))
        if (ab["shared_scenarios"] < ab["cases"]).any():
            write("note: not every ablation case races the opponents of a Table III case (campaigns "
                  "made with another seed or an older\nseeding of the cases): the paired columns "
                  "(shared_*) cover only the shared_scenarios cases.")
        write()
    return buf.getvalue()
