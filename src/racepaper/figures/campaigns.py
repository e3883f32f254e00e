"""Campaign figures: solve times per opponent count, success rates with the bound and the
paper, overtaking-time distributions."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from matplotlib.axes import Axes

from .base import _new_axes

# --------------------------------------------------------------------------- Campaigns
__all__ = ["CAMPAIGN_STYLE", "plot_solve_time_boxplot", "plot_success_rates",
            "plot_overtaking_time_distributions"]

#: Colours of the campaign figures (Tables II, III and the solve times).
CAMPAIGN_STYLE = {
    "counts": {1: "tab:blue", 2: "tab:orange", 3: "tab:green"},   # number of opponents
    "planner": "tab:orange",        # planner solve times
    "controller": "tab:purple",     # MPC-CBF solve times
    "ours": "tab:blue",             # our overtaking times
    "paper": "black",               # the paper's numbers
    "budget": "tab:red",            # the real-time budget, one control period
}


def _campaign_columns(df: pd.DataFrame, needed: Sequence[str], what: str) -> None:
    from ..campaign_rows import _require  # one input check for tables and their figures
    _require(df, needed, what, unique=())


def _spread(n: int, width: float) -> np.ndarray:
    """Deterministic horizontal offsets of ``n`` points (golden-ratio sequence) in ±width/2."""
    return ((np.arange(n) * 0.6180339887498949) % 1.0 - 0.5) * width


def _count_color(c: int) -> str:
    return CAMPAIGN_STYLE["counts"].get(int(c), f"C{int(c) % 10}")


def plot_solve_time_boxplot(df: pd.DataFrame, counts: Sequence[int] = (1, 2, 3),
                            stat: str = "median", ax: Axes | None = None,
                            paper_ms: dict[int, float] | None = None,
                            budget_ms: float | None = 100.0, log: bool = True,
                            steps: pd.DataFrame | None = None) -> Axes:
    """Planner and MPC-CBF solve times against the number of opponents, as box plots.

    With ``steps`` (the per-step file ``<campaign>_steps.csv``: ``n_in_range, planner_ms,
    controller_ms``), each box is the distribution over the overtaking *steps* with that many
    opponents in range, and the diamonds their means.  Without it, as follows.

    The campaign tables hold per-case statistics over each case's overtaking steps, not the
    per-step samples: each box is the distribution over cases of ``planner_ms_<stat>`` (and
    ``controller_ms_<stat>``), with the cases as points.  The exact per-step means (case
    means weighted by their steps, :func:`racepaper.tables.solve_time_table`) are white
    diamonds, the paper's mean planner times black crosses.

    Parameters
    ----------
    df : pandas.DataFrame
        Per-case campaign table (Table III) with ``n_opponents``, ``planner_ms_<stat>``,
        ``controller_ms_<stat>``, ``planner_ms_mean``, ``controller_ms_mean``,
        ``overtake_steps`` and ``follow_steps``.
    counts : sequence of int
        Numbers of opponents on the x axis.
    stat : {"median", "mean", "max"}
        Which per-case statistic the boxes show.
    ax : matplotlib.axes.Axes, optional
        Target axes; a new figure if omitted.
    paper_ms : dict of int to float, optional
        The paper's mean planner time per count (default
        :data:`racepaper.tables.PAPER_SOLVE_MS`).
    budget_ms : float or None
        Draws the real-time budget (one control period, 100 ms) as a line; None: no line.
    log : bool
        Logarithmic time axis (ours and the paper's differ by an order of magnitude).

    Returns
    -------
    matplotlib.axes.Axes
    """
    from ..tables import PAPER_SOLVE_MS, solve_time_table
    if stat not in ("median", "mean", "max"):
        raise ValueError(f"stat must be 'median', 'mean' or 'max', got {stat!r}")
    cols = [f"planner_ms_{stat}", f"controller_ms_{stat}"]
    _campaign_columns(df, ["n_opponents", *cols], "plot_solve_time_boxplot")
    paper_ms = PAPER_SOLVE_MS if paper_ms is None else paper_ms
    counts = [int(c) for c in counts]
    ax = _new_axes(ax, (5.5, 4.0))
    n_opp = pd.to_numeric(df["n_opponents"]).to_numpy(int)
    pooled = solve_time_table(df, counts).set_index("n_opponents")
    if steps is not None:
        _campaign_columns(steps, ["n_in_range", "planner_ms", "controller_ms"],
                          "plot_solve_time_boxplot(steps=...)")
        n_step = pd.to_numeric(steps["n_in_range"]).to_numpy(int)
    off, w = 0.2, 0.32
    for col, sign, name in ((cols[0], -1, "planner"), (cols[1], +1, "controller")):
        color = CAMPAIGN_STYLE[name]
        label = "planner (n+1 region QPs + selection)" if name == "planner" else "MPC-CBF"
        data, pos = [], []
        for c in counts:
            if steps is not None:
                v = pd.to_numeric(steps.loc[n_step == c, f"{name}_ms"], errors="coerce")
                v = v.to_numpy(float)
            else:
                v = pd.to_numeric(df.loc[n_opp == c, col], errors="coerce").to_numpy(float)
            v = v[np.isfinite(v) & (v > 0)]
            if v.size:
                data.append(v)
                pos.append(c + sign * off)
        if not data:
            continue
        bp = ax.boxplot(data, positions=pos, widths=w, patch_artist=True, showfliers=False,
                        manage_ticks=False, medianprops={"color": "black"})
        for patch in bp["boxes"]:
            patch.set_facecolor(color)
            patch.set_alpha(0.35)
            patch.set_edgecolor(color)
        if steps is None:
            for p, v in zip(pos, data):
                ax.plot(p + _spread(v.size, 0.8 * w), v, "o", ms=2.5, color=color, alpha=0.7,
                        zorder=3)
            ax.plot([], [], "s", color=color, alpha=0.5, label=f"{label}: per-case {stat}")
            mean_col = "planner_ms_mean" if name == "planner" else "controller_ms_mean"
            means = [pooled.loc[c, mean_col] for c in counts]
            mpos = np.asarray(counts) + sign * off
        else:
            ax.plot([], [], "s", color=color, alpha=0.5, label=f"{label}: per step")
            means = [float(np.mean(v)) for v in data]
            mpos = np.asarray(pos)
        ax.plot(mpos, means, "D", mfc="white", mec=color, ms=6, zorder=4,
                label=f"{label}: mean over steps")
    pc = [c for c in counts if c in paper_ms]
    if pc:
        ax.plot(np.asarray(pc) - off, [paper_ms[c] for c in pc], "x", color=CAMPAIGN_STYLE["paper"],
                ms=8, mew=2, zorder=5, label="paper: planner mean (IPOPT, i7-9850)")
    if budget_ms is not None:
        ax.axhline(budget_ms, color=CAMPAIGN_STYLE["budget"], ls=":", lw=1.2,
                   label=f"real-time budget {budget_ms:g} ms")
    if log:
        ax.set_yscale("log")
    ax.set_xticks(counts)
    ax.set_xticklabels([str(c) for c in counts])
    ax.set_xlim(min(counts) - 0.6, max(counts) + 0.6)
    ax.set_xlabel("number of opponents")
    ax.set_ylabel("solve time per step [ms]")
    ax.grid(True, axis="y", which="both", alpha=0.3)
    ax.legend(loc="best", fontsize="x-small", framealpha=0.9)
    return ax


def plot_success_rates(t3: pd.DataFrame, ax: Axes | None = None, paper: bool = True,
                       bound: bool = True) -> Axes:
    """Table III: success rate per speed bin with Wilson 95 % CI, one series per opponent count.

    Parameters
    ----------
    t3 : pandas.DataFrame
        The summary of :func:`racepaper.tables.table3` for one track (``n_opponents,
        speed_bin, cases, success_rate, ci_low, ci_high, paper_success_rate, bound``).
    ax : matplotlib.axes.Axes, optional
        Target axes; a new figure if omitted.
    paper : bool
        Draw the paper's rates as hollow diamonds of the same colour.
    bound : bool
        Draw each cell's physical bound (the unobstructed ego on the minimum-lap-time lap)
        as a horizontal bar of the same colour: no racer can be above it.

    Returns
    -------
    matplotlib.axes.Axes
    """
    need = ["n_opponents", "speed_bin", "cases", "success_rate", "ci_low", "ci_high"]
    if paper:
        need.append("paper_success_rate")
    if bound:
        need.append("bound")
    _campaign_columns(t3, need, "plot_success_rates")
    if "track" in t3.columns and t3["track"].nunique() > 1:
        raise ValueError("plot_success_rates: one track per axes; got "
                         f"{sorted(t3['track'].unique())}")
    ax = _new_axes(ax, (5.5, 4.0))
    bins = list(dict.fromkeys(t3["speed_bin"].astype(str)))
    x_of = {b: i for i, b in enumerate(bins)}
    counts = sorted(int(c) for c in pd.unique(t3["n_opponents"]))
    step = 0.6 / max(len(counts), 1)
    for j, c in enumerate(counts):
        sub = t3[t3["n_opponents"] == c]
        x = np.array([x_of[str(b)] for b in sub["speed_bin"]]) + (j - (len(counts) - 1) / 2) * step
        r = sub["success_rate"].to_numpy(float)
        lo = sub["ci_low"].to_numpy(float)
        hi = sub["ci_high"].to_numpy(float)
        n = sub["cases"].to_numpy(int)
        col = _count_color(c)
        nlab = f"n={n.min()}" if n.min() == n.max() else f"n={n.min()}-{n.max()}"
        ax.errorbar(x, r, yerr=[np.clip(r - lo, 0, None), np.clip(hi - r, 0, None)], fmt="o",
                    color=col, ms=5, capsize=3, lw=1.2,
                    label=f"ours, {c} opponent{'s' if c > 1 else ''} ({nlab} per bin)")
        if paper:
            ax.plot(x, sub["paper_success_rate"].to_numpy(float), "D", mfc="none", mec=col,
                    ms=7, mew=1.5)
        if bound:
            ax.plot(x, sub["bound"].to_numpy(float), "_", color=col, ms=14, mew=2.5)
    if paper:
        ax.plot([], [], "D", mfc="none", mec="black", ms=7, label="paper, Table III (n=100)")
    if bound:
        ax.plot([], [], "_", color="black", ms=14, mew=2.5,
                label="physical bound (unobstructed minimum-time lap)")
    _success_axes(ax, bins, 1.38)
    ax.set_xlabel("opponents' speed [m/s]")
    return ax


def _success_axes(ax: Axes, ticklabels, top: float, fontsize=None) -> None:
    """The success-rate figures' axes: one tick per cell, rates 0-1, the legend on top."""
    ax.set_xticks(range(len(ticklabels)))
    ax.set_xticklabels(ticklabels, fontsize=fontsize)
    ax.set_ylabel("success rate after one lap")
    ax.set_ylim(-0.05, top)
    ax.set_yticks(np.linspace(0, 1, 6))
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="upper center", ncol=2, fontsize="x-small", framealpha=0.9)


def plot_overtaking_time_distributions(df: pd.DataFrame, bins=None, ax: Axes | None = None,
                                       paper: bool = True) -> Axes:
    """Table II: the overtaking time of one opponent per speed bin, box plot and points.

    Only the cases whose overtake completed (``overtake_time_0`` defined) are drawn; the
    counts (completed / cases) are written under each bin's label.  The paper's mean (black diamond) and min-max
    range (black bar) are drawn beside each box.

    Parameters
    ----------
    df : pandas.DataFrame
        The ``table2`` campaign, one row per case (``speed_lo, speed_hi, overtake_time_0``).
    bins : sequence of (float, float), optional
        Speed bins [m/s] (default :data:`racepaper.campaign.SPEED_BINS`).
    ax : matplotlib.axes.Axes, optional
        Target axes; a new figure if omitted.
    paper : bool
        Draw the paper's Table II beside ours.

    Returns
    -------
    matplotlib.axes.Axes
    """
    from ..campaign import SPEED_BINS
    from ..tables import PAPER_TABLE2, bin_label
    _campaign_columns(df, ["speed_lo", "speed_hi", "overtake_time_0"],
                      "plot_overtaking_time_distributions")
    bins = SPEED_BINS if bins is None else tuple((float(a), float(b)) for a, b in bins)
    ax = _new_axes(ax, (5.5, 4.0))
    lo = pd.to_numeric(df["speed_lo"]).to_numpy(float)
    hi = pd.to_numeric(df["speed_hi"]).to_numpy(float)
    t = pd.to_numeric(df["overtake_time_0"], errors="coerce").to_numpy(float)
    col = CAMPAIGN_STYLE["ours"]
    w = 0.45
    top, counts = [], []
    for i, b in enumerate(bins):
        m = np.isclose(lo, b[0], atol=1e-9, rtol=0) & np.isclose(hi, b[1], atol=1e-9, rtol=0)
        v = t[m & np.isfinite(t)]
        if v.size:
            bp = ax.boxplot([v], positions=[i], widths=w, patch_artist=True, showfliers=False,
                            manage_ticks=False, medianprops={"color": "black"})
            bp["boxes"][0].set_facecolor(col)
            bp["boxes"][0].set_alpha(0.3)
            ax.plot(i + _spread(v.size, 0.8 * w), v, "o", ms=3, color=col, alpha=0.7, zorder=3)
            top.append(float(v.max()))
        counts.append(f"{v.size}/{int(m.sum())}")
        ref = PAPER_TABLE2.get(b)
        if paper and ref is not None:
            xp = i + 0.5 * w + 0.08
            ax.plot([xp, xp], [ref[1], ref[2]], "-", color=CAMPAIGN_STYLE["paper"], lw=1.5)
            ax.plot([xp], [ref[0]], "D", color=CAMPAIGN_STYLE["paper"], ms=5, zorder=4)
            top.append(ref[2])
    ax.plot([], [], "s", color=col, alpha=0.5, label="ours: completed overtakes (box + cases)")
    if paper:
        ax.plot([], [], "D-", color=CAMPAIGN_STYLE["paper"], ms=5,
                label="paper, Table II: mean, min-max (n=100)")
    ax.set_xticks(range(len(bins)))
    ax.set_xticklabels([f"{bin_label(b)}\n{n}" for b, n in zip(bins, counts)])
    ax.set_xlim(-0.6, len(bins) - 0.4)
    ax.set_ylim(0, 1.25 * max(top) if top else 1.0)
    ax.set_xlabel("opponent's speed [m/s]  /  completed overtakes / cases")
    ax.set_ylabel("overtaking time [s]")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="upper left", fontsize="x-small", framealpha=0.9)
    return ax
