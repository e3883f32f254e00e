"""Whole figures of the paper made of several panels, each one call from a notebook: Fig. 3
(an LMPC step on the map and in the ``(s, e_y)`` plane), Fig. 4 (one planner step, both
frames), Fig. 5 (two regions' control points), and the campaign figures with one panel per
track (Tables II and III)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import pandas as pd
from matplotlib.figure import Figure

from .campaigns import plot_overtaking_time_distributions, plot_success_rates
from .lmpc import plot_lmpc_step
from .overtaking import plot_bezier_control_points, plot_planner_candidates

if TYPE_CHECKING:
    from ..strategy import StepRecord

__all__ = ["figure_lmpc_step", "figure_planner_step", "figure_control_points",
           "figure_success_rates", "figure_overtaking_times"]


def figure_lmpc_step(track, lmpc, res, title: str, k_laps_shown: int = 3,
                     rollout=None) -> Figure:
    """Fig. 3: one LMPC step (:func:`racepaper.figures.lmpc.plot_lmpc_step`) on the track map
    and in the ``(s, e_y)`` plane, one legend below."""
    fig, (ax_map, ax_fr) = plt.subplots(1, 2, figsize=(11.0, 4.6), layout="constrained",
                                        width_ratios=(1.0, 1.25))
    for ax, frame in ((ax_map, "global"), (ax_fr, "frenet")):
        plot_lmpc_step(track, lmpc, res, ax=ax, frame=frame, k_laps_shown=k_laps_shown,
                       legend=False, rollout=rollout)
    ax_map.set_title("track map")
    ax_fr.set_title(r"$(s, e_y)$ plane")
    handles, labels = ax_fr.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=4, fontsize="small")
    fig.suptitle(title)
    return fig


def figure_planner_step(track, record: StepRecord, time_optimal, title: str) -> Figure:
    """Fig. 4: every candidate of one planner step
    (:func:`racepaper.figures.overtaking.plot_planner_candidates`) in the ``(s, e_y)`` plane
    and on the map."""
    fig, (ax_fr, ax_map) = plt.subplots(1, 2, figsize=(13.0, 4.4), layout="constrained",
                                        width_ratios=(1.6, 1.0))
    plot_planner_candidates(track, record, time_optimal, ax=ax_fr, frame="frenet", legend=False)
    plot_planner_candidates(track, record, time_optimal, ax=ax_map, frame="global", legend=True)
    ax_fr.set_title(r"$(s, e_y)$ plane", fontsize="small")
    ax_map.set_title("track map", fontsize="small")
    fig.suptitle(title)
    return fig


def figure_control_points(track, record: StepRecord, candidates: Sequence[int],
                          title: str) -> Figure:
    """Fig. 5: the Bezier control points of the ``candidates`` of one step
    (:func:`racepaper.figures.overtaking.plot_bezier_control_points`), side by side, one
    legend below."""
    fig, axes = plt.subplots(1, len(candidates), figsize=(6.0 * len(candidates), 3.6),
                             layout="constrained", squeeze=False)
    for ax, j in zip(axes[0], candidates):
        plot_bezier_control_points(track, record, j, ax=ax, legend=False)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, [lb if not lb.startswith("region") else "the region" for lb in labels],
               loc="outside lower center", ncols=len(handles), fontsize="small")
    fig.suptitle(title)
    return fig


def figure_success_rates(t3: pd.DataFrame, tracks: Sequence[str],
                         paper_track: str | None = None) -> Figure:
    """Table III, one panel per track (:func:`racepaper.figures.campaigns.plot_success_rates`)."""
    fig, axes = plt.subplots(1, len(tracks), figsize=(5.5 * len(tracks), 4.2), squeeze=False,
                             layout="constrained")
    for ax, tr in zip(axes[0], tracks):
        plot_success_rates(t3[t3["track"] == tr], ax=ax)
        ax.set_title(f"Table III on {tr}" + (" (the paper's track)" if tr == paper_track
                                             else ""), fontsize="small")
    fig.suptitle("Success rate after one lap (Wilson 95 % CI), physical bound, paper",
                 fontsize="small")
    return fig


def figure_overtaking_times(table2: Mapping[str, pd.DataFrame], bins) -> Figure:
    """Table II, one panel per track (``table2``: track -> its per-case campaign table;
    :func:`racepaper.figures.campaigns.plot_overtaking_time_distributions`)."""
    fig, axes = plt.subplots(1, len(table2), figsize=(5.5 * len(table2), 4.2), squeeze=False,
                             layout="constrained")
    for ax, (tr, df) in zip(axes[0], table2.items()):
        plot_overtaking_time_distributions(df, bins=bins, ax=ax)
        ax.set_title(f"Table II on {tr}: time to overtake one opponent", fontsize="small")
    return fig
