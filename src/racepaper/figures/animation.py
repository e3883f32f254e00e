"""The overtake as an animation on the map."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .base import draw_track
from .vehicles import (OVERTAKE_STYLE, _VEHICLE_LENGTH, _VEHICLE_WIDTH, _bezier_dense,
                       _rectangle, _selected, _xy)

if TYPE_CHECKING:
    from ..strategy import StepRecord

__all__ = ["animate_overtake"]

def animate_overtake(track, log: pd.DataFrame, records: Sequence[StepRecord],
                     t_range: tuple[float, float] | None = None, stride: int = 1,
                     max_frames: int | None = None, margin: float = 1.0, interval: int = 100,
                     length: float = _VEHICLE_LENGTH, width: float = _VEHICLE_WIDTH,
                     figsize: tuple[float, float] = (5.5, 5.0)):
    """An animation of one overtake on the map: cars as rectangles, the selected plan per frame.

    Each frame is one control step of the log (every ``stride``-th in ``t_range``): the ego
    (red) and the opponents (green when in the overtaking range at that step, blue otherwise)
    as ``length x width`` rectangles at their logged pose, in overtaking mode the selected
    optimized trajectory (orange) and its Bezier reference (dashed black), and at every
    recorded step the MPC-CBF's prediction (dotted red).  The view
    is fixed: every car's positions over the frames plus ``margin``.

    Parameters
    ----------
    track : racepaper.track.Track
        The track.
    log : pandas.DataFrame
        The race's tidy log (``ClosedLoopResult.log``: ``t, vehicle, X, Y, psi, mode, region``).
    records : sequence of StepRecord
        :attr:`racepaper.strategy.RacingStrategy.records` of the same race.
    t_range : (float, float), optional
        Times shown [s]; default the overtaking steps of the records, one second either side.
    stride : int, optional
        Show every ``stride``-th step. Default 1.
    max_frames : int, optional
        At most this many frames: the stride grows as needed.
    margin : float, optional
        Space around the cars [m]. Default 1.0.
    interval : int, optional
        Delay between frames [ms] (``FuncAnimation``). Default 100 (real time).
    length, width : float, optional
        Vehicle size [m].
    figsize : (float, float), optional
        Figure size [in].

    Returns
    -------
    (matplotlib.figure.Figure, matplotlib.animation.FuncAnimation)
        Save with ``anim.save(path, writer=matplotlib.animation.PillowWriter(fps=...))``; the
        animation's ``times`` attribute holds the frames' times [s].
    """
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation
    from matplotlib.patches import Polygon

    st = OVERTAKE_STYLE
    t_all = np.sort(log["t"].unique())
    if t_range is None:
        if not records:
            raise ValueError("no records and no t_range: nothing to animate")
        ts = [float(r.t) for r in records]
        t_range = (min(ts) - 1.0, max(ts) + 1.0)
    times = t_all[(t_all >= t_range[0] - 1e-9) & (t_all <= t_range[1] + 1e-9)]
    stride = max(1, int(stride))
    if max_frames is not None and max_frames > 0:
        stride = max(stride, int(math.ceil(len(times) / int(max_frames))))
    times = times[::stride]
    if len(times) == 0:
        raise ValueError(f"no logged step in t_range={t_range}")
    by_t = {round(float(r.t), 6): r for r in records}
    opp_names = sorted((v for v in log["vehicle"].unique() if str(v).startswith("opp")),
                       key=lambda v: int(str(v)[3:]))
    vehicles = ["ego"] + opp_names
    poses = {}
    for v in vehicles:
        d = log[log["vehicle"] == v].set_index("t").sort_index()
        poses[v] = d.reindex(times, method="nearest")[["X", "Y", "psi"]].to_numpy(float)
    ego_rows = log[log["vehicle"] == "ego"].set_index("t").sort_index().reindex(times,
                                                                                 method="nearest")
    fig, ax = plt.subplots(figsize=figsize, layout="constrained")
    draw_track(track, ax=ax, start_line=False)
    patches = {}
    for v in vehicles:
        col = st["ego"] if v == "ego" else st["opponent"]
        patches[v] = Polygon(_rectangle(*poses[v][0], length, width), closed=True, facecolor=col,
                             edgecolor=col, alpha=0.9, zorder=7 if v == "ego" else 6)
        ax.add_patch(patches[v])
    (line_opt,) = ax.plot([], [], color=st["optimized"], linewidth=2.0, marker="o", markersize=2.5,
                          zorder=6, label="optimized trajectory")
    (line_ref,) = ax.plot([], [], color=st["bezier"], linestyle="--", linewidth=1.2, zorder=5,
                          label="selected Bezier reference")
    (line_ctl,) = ax.plot([], [], color=st["ego"], linestyle=":", linewidth=1.6, zorder=8,
                          label="MPC-CBF prediction")
    text = ax.text(0.02, 0.98, "", transform=ax.transAxes, va="top", ha="left", fontsize="small",
                   bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none"})
    # fixed view around every car's positions over the frames
    near = [poses["ego"][:, :2]]
    ego_s = ego_rows["s"].to_numpy(float)
    for v in vehicles[1:]:
        d = log[log["vehicle"] == v].set_index("t").sort_index().reindex(times, method="nearest")
        ds = np.asarray(track.signed_ds(d["s"].to_numpy(float), ego_s), dtype=float)
        close = np.abs(ds) < 3.0
        if close.any():
            near.append(poses[v][close, :2])
    box = np.vstack(near)
    lo, hi = box.min(axis=0) - margin, box.max(axis=0) + margin
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    from matplotlib.patches import Patch

    h, _ = ax.get_legend_handles_labels()
    h = [Patch(color=st["ego"], label="ego"), Patch(color=st["in_range"], label="in range"),
         Patch(color=st["opponent"], label="out of range")] + h[-3:]
    ax.legend(handles=h, loc="lower right", fontsize="x-small", framealpha=0.9)

    def update(f):
        t = float(times[f])
        rec = by_t.get(round(t, 6))
        in_range = set()
        if rec is not None:
            in_range = {int(i) for i in rec.in_range}
        for v in vehicles:
            patches[v].set_xy(_rectangle(*poses[v][f], length, width))
            if v != "ego":
                col = st["in_range"] if int(str(v)[3:]) in in_range else st["opponent"]
                patches[v].set_facecolor(col)
                patches[v].set_edgecolor(col)
        tracked = rec is not None and rec.mode == "overtake"
        cand = _selected(rec) if tracked else None
        if cand is not None and cand.x is not None:
            X = np.asarray(cand.x, dtype=float)
            line_opt.set_data(*_xy(track, X[:, 4], X[:, 5], "global"))
            bs, be = _bezier_dense(cand)
            line_ref.set_data(*_xy(track, bs, be, "global"))
        else:
            line_opt.set_data([], [])
            line_ref.set_data([], [])
        ctl = rec.controller if rec is not None else None
        xc = getattr(ctl, "x", None) if ctl is not None else None
        if xc is not None and np.ndim(xc) == 2 and np.shape(xc)[1] == 6:
            line_ctl.set_data(*_xy(track, np.asarray(xc)[:, 4], np.asarray(xc)[:, 5], "global"))
        else:
            line_ctl.set_data([], [])
        row = ego_rows.iloc[f]
        mode = str(row["mode"])
        extra = f", region {int(row['region'])}" if mode == "overtake" else ""
        text.set_text(f"t = {t:.1f} s  v = {row['vx']:.2f} m/s\n{mode}{extra}")
        return [*patches.values(), line_opt, line_ref, line_ctl, text]

    update(0)
    anim = FuncAnimation(fig, update, frames=len(times), interval=int(interval), blit=False)
    anim.times = times
    return fig, anim
