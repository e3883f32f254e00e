"""Table IV (beyond the paper): success against opponents that react, by behaviour."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.axes import Axes

from .base import _new_axes
from .campaigns import _campaign_columns, _success_axes

__all__ = ["BEHAVIOUR_STYLE", "plot_success_by_behaviour"]

#: Colours of the opponents' behaviours.
BEHAVIOUR_STYLE = {"constant": "tab:gray", "follow": "tab:blue", "block": "tab:red",
                   "race": "tab:purple"}


def plot_success_by_behaviour(t4: pd.DataFrame, ax: Axes | None = None) -> Axes:
    """Success rate with its Wilson 95 % interval per cell (opponents x speed bin), one series
    per behaviour, the physical bound as a bar; cells with a collision the ego caused are
    marked with a cross.

    Parameters
    ----------
    t4 : pandas.DataFrame
        :func:`racepaper.table4.table4` (``behaviour, n_opponents, speed_bin, cases,
        success_rate, ci_low, ci_high, bound, ego_fault_collision_cases``).
    ax : matplotlib.axes.Axes, optional
        Target axes; a new figure if omitted.

    Returns
    -------
    matplotlib.axes.Axes
    """
    _campaign_columns(t4, ["behaviour", "n_opponents", "speed_bin", "cases", "success_rate",
                           "ci_low", "ci_high", "bound", "ego_fault_collision_cases"],
                      "plot_success_by_behaviour")
    ax = _new_axes(ax, (7.0, 4.0))
    cells = list(dict.fromkeys(zip(t4["n_opponents"].astype(int), t4["speed_bin"].astype(str))))
    x_of = {c: i for i, c in enumerate(cells)}
    behaviours = list(dict.fromkeys(t4["behaviour"].astype(str)))
    step = 0.6 / max(len(behaviours), 1)
    for j, b in enumerate(behaviours):
        sub = t4[t4["behaviour"] == b]
        x = np.array([x_of[(int(n), str(s))] for n, s in zip(sub["n_opponents"],
                                                            sub["speed_bin"])], dtype=float)
        x += (j - (len(behaviours) - 1) / 2) * step
        r = sub["success_rate"].to_numpy(float)
        lo, hi = sub["ci_low"].to_numpy(float), sub["ci_high"].to_numpy(float)
        col = BEHAVIOUR_STYLE.get(b, f"C{j}")
        n = sub["cases"].to_numpy(int)
        ax.errorbar(x, r, yerr=[np.clip(r - lo, 0, None), np.clip(hi - r, 0, None)], fmt="o",
                    color=col, ms=5, capsize=3, lw=1.2, label=f"{b} (n={n.min()} per cell)")
        bad = sub["ego_fault_collision_cases"].to_numpy(int) > 0
        if bad.any():
            ax.plot(x[bad], r[bad], "x", color="black", ms=9, mew=2)
    bound = t4.drop_duplicates(["n_opponents", "speed_bin"])
    ax.plot([x_of[(int(n), str(s))] for n, s in zip(bound["n_opponents"], bound["speed_bin"])],
            bound["bound"].to_numpy(float), "_", color="black", ms=30, mew=2,
            label="physical bound (constant opponents)")
    if (t4["ego_fault_collision_cases"] > 0).any():
        ax.plot([], [], "x", color="black", ms=9, mew=2, label="a collision the ego caused")
    _success_axes(ax, [f"{n} opp.\n{s} m/s" for n, s in cells], 1.3, fontsize="small")
    return ax
