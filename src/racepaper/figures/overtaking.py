"""The overtaking figures: snapshots (Figs. 1, 7), all candidates of a step (Fig. 4), the
Bezier control points (Fig. 5), the corner case (Fig. 6) and speed / e_y against the LMPC
alone (Fig. 8)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from .base import BOUNDARY_STYLE, _lap_columns, _new_axes, draw_track
from ..analysis import _trajectory_ref, overtake_intervals
from .vehicles import (OVERTAKE_STYLE, _VEHICLE_LENGTH, _VEHICLE_WIDTH, _bezier_dense,
                       _frenet_axes, _opponents_near, _selected, _xy, draw_vehicle)

if TYPE_CHECKING:
    from ..strategy import StepRecord

__all__ = ["plot_overtake_snapshot", "plot_overtake_snapshots", "plot_planner_candidates",
           "plot_bezier_control_points", "plot_bezier_corner_case", "plot_speed_ey_comparison"]

def _snapshot_window(track, record: StepRecord, zoom: float | None, pad: float = 0.5
                     ) -> tuple[float, float, float]:
    """Centre ``(X, Y)`` and half size of a square map window of one overtaking step.

    With ``zoom`` given: centred on the ego, half size ``zoom``.  Otherwise the window holds the
    ego, the opponents in range and the selected trajectory, plus ``pad`` [m].
    """
    x = np.asarray(record.x, dtype=float)
    X0, Y0, _ = track.to_global(float(x[4]), float(x[5]))
    if zoom is not None:
        return float(X0), float(Y0), float(zoom)
    opps, mask = _opponents_near(track, record)
    pts = [np.array([[float(X0), float(Y0)]])]
    if mask.any():
        pts.append(np.column_stack(_xy(track, opps[mask, 0], opps[mask, 1], "global")))
    cand = _selected(record)
    if cand is not None and cand.x is not None:
        Xc = np.asarray(cand.x, dtype=float)
        pts.append(np.column_stack(_xy(track, Xc[:, 4], Xc[:, 5], "global")))
    box = np.vstack(pts)
    lo, hi = box.min(axis=0), box.max(axis=0)
    c = 0.5 * (lo + hi)
    return float(c[0]), float(c[1]), float(max(0.5 * (hi - lo).max() + pad, 1.0))


def plot_overtake_snapshot(track, record: StepRecord, ax: Axes | None = None, frame: str = "global",
                           zoom: float | None = None, show_track: bool = True, legend: bool = False,
                           length: float = _VEHICLE_LENGTH, width: float = _VEHICLE_WIDTH,
                           title: bool = True) -> Axes:
    """One overtaking step as in the paper's Figs. 1 and 7.

    The ego (red), every opponent (green when in the overtaking range, blue otherwise), the
    selected optimized trajectory (orange, one marker per planner step) and the Bezier
    reference that generated it (dashed black), zoomed to a square window around the ego.

    Parameters
    ----------
    track : racepaper.track.Track
        The track.
    record : StepRecord
        One entry of :attr:`racepaper.strategy.RacingStrategy.records` (``t, x, opponents,
        in_range, planner``).
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure is created when omitted.
    frame : {"global", "frenet"}, optional
        On the track map (default) or in the ``(s, e_y)`` plane.
    zoom : float, optional
        Half size of the view [m] (global: both axes, centred on the ego; frenet: ``s`` only).
        By default the map view holds the ego, the opponents in range and the selected
        trajectory (frenet: 1.8 m).
    show_track : bool, optional
        Draw the track. Default True.
    legend : bool, optional
        Add a legend. Default False.
    length, width : float, optional
        Vehicle size [m].
    title : bool, optional
        Title the panel with the time and the selected region. Default True.

    Returns
    -------
    matplotlib.axes.Axes
    """
    if frame not in ("global", "frenet"):
        raise ValueError(f"frame={frame!r}, expected 'global' or 'frenet'")
    ax = _new_axes(ax, figsize=(4.5, 4.5))
    st = OVERTAKE_STYLE
    x = np.asarray(record.x, dtype=float)
    if show_track:
        if frame == "global":
            draw_track(track, ax=ax, start_line=False)
        else:
            _frenet_axes(ax, track)
    opps, mask = _opponents_near(track, record)
    for o, inr in zip(opps, mask):
        draw_vehicle(ax, track, o[0], o[1], 0.0, st["in_range"] if inr else st["opponent"], frame,
                     length, width, label=None)
    draw_vehicle(ax, track, x[4], x[5], x[3], st["ego"], frame, length, width, label="ego",
                 zorder=7)
    cand = _selected(record)
    if cand is not None:
        bs, be = _bezier_dense(cand)
        ax.plot(*_xy(track, bs, be, frame), color=st["bezier"], linestyle="--", linewidth=1.3,
                zorder=5, label="selected Bezier reference")
    if cand is not None and cand.x is not None:
        X = np.asarray(cand.x, dtype=float)
        ax.plot(*_xy(track, X[:, 4], X[:, 5], frame), color=st["optimized"], linewidth=2.0,
                marker="o", markersize=2.5, zorder=6, label="optimized trajectory")
    # legend entries for the opponents' colours
    from matplotlib.patches import Patch

    handles = [Patch(color=st["in_range"], label="opponent in range"),
               Patch(color=st["opponent"], label="opponent out of range")]
    if frame == "global":
        cx, cy, half = _snapshot_window(track, record, zoom)
        ax.set_xlim(cx - half, cx + half)
        ax.set_ylim(cy - half, cy + half)
        ax.set_aspect("equal", adjustable="box")
    else:
        z = 1.8 if zoom is None else zoom
        ax.set_xlim(x[4] - 0.3 * z, x[4] + 1.7 * z)
    if title:
        pr = record.planner
        reg = f"region {int(pr.region)}" if int(pr.region) >= 0 else "no region"
        if record.mode != "overtake":
            reg += f" ({record.mode})"
        ax.set_title(f"t = {record.t:.1f} s, {int(mask.sum())} in range, {reg}",
                     fontsize="small")
    if legend:
        h, lab = ax.get_legend_handles_labels()
        ax.legend(h + handles, lab + [p.get_label() for p in handles], loc="best",
                  fontsize="x-small", framealpha=0.9)
    return ax


def _legend_handles_overtake(ax: Axes):
    from matplotlib.patches import Patch

    st = OVERTAKE_STYLE
    h, lab = ax.get_legend_handles_labels()
    keep = {}
    for hh, ll in zip(h, lab):
        if ll and not ll.startswith("_") and ll not in keep:
            keep[ll] = hh
    for name, key in (("opponent in range", "in_range"), ("opponent out of range", "opponent")):
        keep.setdefault(name, Patch(color=st[key], label=name))
    return list(keep.values()), list(keep.keys())


def plot_overtake_snapshots(track, records: Sequence[StepRecord], axes: Sequence[Axes] | None = None,
                            zoom: float | None = None, overview: bool = True,
                            path: np.ndarray | None = None, title: str | None = None,
                            length: float = _VEHICLE_LENGTH,
                            width: float = _VEHICLE_WIDTH) -> Figure:
    """Several instants of one overtake, one zoomed map panel each (the paper's Figs. 1, 7).

    Parameters
    ----------
    track : racepaper.track.Track
        The track.
    records : sequence of StepRecord
        The steps to show (entries of :attr:`racepaper.strategy.RacingStrategy.records`, e.g.
        chosen by :func:`pick_snapshots`), in time order.
    axes : sequence of matplotlib.axes.Axes, optional
        ``len(records)`` axes (plus one first for the overview); a new figure with one row is
        created when omitted.
    zoom : float, optional
        Half size of each zoomed view [m]; by default each view holds the ego, the opponents in
        range and the selected trajectory (:func:`plot_overtake_snapshot`).
    overview : bool, optional
        Add a first panel with the whole track, the ego's path ``path`` and each snapshot's
        window numbered. Default True.
    path : numpy.ndarray, optional
        Ego positions ``(n, 2)`` ``(X, Y)`` for the overview (e.g. the race log's ego rows).
    title : str, optional
        Title of the figure.
    length, width : float, optional
        Vehicle size [m].

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.patches import Rectangle

    records = list(records)
    if not records:
        raise ValueError("plot_overtake_snapshots needs at least one record")
    n_panels = len(records) + (1 if overview else 0)
    if axes is None:
        import matplotlib.pyplot as plt

        _, grid = plt.subplots(1, n_panels, figsize=(3.3 * n_panels, 3.9), layout="constrained",
                               squeeze=False)
        axes = list(grid.ravel())
    else:
        axes = list(axes)
        if len(axes) < n_panels:
            raise ValueError(f"got {len(axes)} axes for {n_panels} panels")
    panels = axes[1:] if overview else axes
    for i, (rec, ax) in enumerate(zip(records, panels)):
        plot_overtake_snapshot(track, rec, ax=ax, zoom=zoom, length=length, width=width)
        ax.set_title(f"({i + 1}) " + ax.get_title(), fontsize="small")
        if i:
            ax.set_ylabel("")
    if overview:
        ax0 = axes[0]
        draw_track(track, ax=ax0)
        if path is not None:
            p = np.asarray(path, dtype=float)
            ax0.plot(p[:, 0], p[:, 1], color=OVERTAKE_STYLE["ego"], linewidth=1.0, alpha=0.7,
                     label="ego path")
        for i, rec in enumerate(records):
            cx, cy, half = _snapshot_window(track, rec, zoom)
            ax0.add_patch(Rectangle((cx - half, cy - half), 2 * half, 2 * half,
                                    fill=False, edgecolor="gray", linewidth=0.8, zorder=4))
            ax0.annotate(str(i + 1), (cx + half, cy + half), fontsize="small",
                         color="dimgray", ha="right", va="bottom")
        ax0.set_title("overview", fontsize="small")
    fig = axes[0].figure
    h, lab = _legend_handles_overtake(panels[0])
    fig.legend(h, lab, loc="outside lower center", ncols=min(len(h), 5), fontsize="small")
    if title is not None:
        fig.suptitle(title)
    return fig


def plot_planner_candidates(track, record: StepRecord, time_optimal=None, ax: Axes | None = None,
                            frame: str = "frenet", legend: bool = True, margin: float = 0.5,
                            annotate: bool | None = None,
                            length: float = _VEHICLE_LENGTH, width: float = _VEHICLE_WIDTH) -> Axes:
    """Every candidate of one planner step as in the paper's Fig. 4.

    All ``n + 1`` Bezier references (dashed black), every optimized candidate (dashed orange;
    the selected one solid and thicker), the opponents in range (green, solid at the planning
    time, outlined where they will be at the end of the planner horizon), the ego (red) and the
    time-optimal LMPC trajectory (dashed green); each candidate is labelled with its region
    number, its selection cost ``J_s`` and whether its QP needed slack.

    Parameters
    ----------
    track : racepaper.track.Track
        The track.
    record : StepRecord
        One entry of :attr:`racepaper.strategy.RacingStrategy.records`.
    time_optimal : racepaper.planning.trajectory.TimeOptimalTrajectory, optional
        The stored fastest lap (drawn dashed green when given).
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure is created when omitted.
    frame : {"frenet", "global"}, optional
        The ``(s, e_y)`` plane (default) or the track map.
    legend : bool, optional
        Add a legend. Default True.
    margin : float, optional
        Space around the drawn paths [m]. Default 0.5.
    annotate : bool, optional
        Label each candidate's end with its region, ``J_s`` and "(slack)" when infeasible;
        default in the ``(s, e_y)`` plane only.
    length, width : float, optional
        Vehicle size [m].

    Returns
    -------
    matplotlib.axes.Axes
    """
    if frame not in ("global", "frenet"):
        raise ValueError(f"frame={frame!r}, expected 'global' or 'frenet'")
    st = OVERTAKE_STYLE
    ax = _new_axes(ax, figsize=(7.0, 3.6))
    pr = record.planner
    x = np.asarray(record.x, dtype=float)
    if frame == "global":
        draw_track(track, ax=ax, start_line=False)
    else:
        _frenet_axes(ax, track)
    o = np.asarray(pr.opponents, dtype=float).reshape(-1, 3)
    t_end = float(np.asarray(pr.candidates[0].t)[-1]) if pr.candidates else 0.0
    for i, oi in enumerate(o):
        draw_vehicle(ax, track, oi[0], oi[1], 0.0, st["in_range"], frame, length, width,
                     label="opponents in range" if i == 0 else None)
        draw_vehicle(ax, track, oi[0] + oi[2] * t_end, oi[1], 0.0, st["in_range"], frame, length,
                     width, fill=False, alpha=0.7,
                     label=f"opponents at t + {t_end:.1f} s" if i == 0 else None)
    draw_vehicle(ax, track, x[4], x[5], x[3], st["ego"], frame, length, width, label="ego",
                 zorder=7)
    pts = [np.array(_xy(track, [x[4]], [x[5]], frame)).T]
    labelled = False
    clamped: dict[int, int] = {}
    for j, c in enumerate(pr.candidates):
        bs, be = _bezier_dense(c)
        ax.plot(*_xy(track, bs, be, frame), color=st["bezier"], linestyle="--", linewidth=1.0,
                zorder=4, label="Bezier references" if j == 0 else None)
        pts.append(np.column_stack(_xy(track, bs, be, frame)))
        if c.x is None:
            continue
        X = np.asarray(c.x, dtype=float)
        px, py = _xy(track, X[:, 4], X[:, 5], frame)
        pts.append(np.column_stack([px, py]))
        chosen = j == int(pr.selected)
        label = "selected trajectory" if chosen else (None if labelled else "optimized candidates")
        labelled = labelled or not chosen
        ax.plot(px, py, color=st["optimized"], linestyle="-" if chosen else "--",
                linewidth=2.6 if chosen else 1.3, marker="o" if chosen else None, markersize=3,
                zorder=6 if chosen else 5, label=label)
        if not (frame == "frenet" if annotate is None else annotate):
            continue
        tag = f"{c.region}: $J_s$={c.J_s:.0f}" + ("" if c.feasible else " (slack)")
        # at the trajectory's end, or where it leaves the (s, e_y) view
        lim = 1.1 * track.half_width
        out = np.flatnonzero(np.abs(py) > lim) if frame == "frenet" else np.zeros(0, dtype=int)
        i_tag = int(out[0]) if len(out) else len(px) - 1
        side = int(np.sign(py[i_tag])) if len(out) else 0
        dy = -9 * side * clamped.get(side, 0)            # stack labels that leave the view
        clamped[side] = clamped.get(side, 0) + (1 if side else 0)
        ax.annotate(tag, (px[i_tag], float(np.clip(py[i_tag], -lim, lim))), xytext=(4, dy),
                    textcoords="offset points",
                    fontsize="x-small", va="center",
                    fontweight="bold" if chosen else "normal")
    box = np.vstack(pts)
    lo, hi = box.min(axis=0) - margin, box.max(axis=0) + margin
    if time_optimal is not None:
        s_end = max((c.s_end for c in pr.candidates), default=float(x[4]) + 1.0)
        s_to = np.linspace(x[4] - margin, s_end + margin, 200)
        ax.plot(*_xy(track, s_to, time_optimal.ey_at(s_to), frame), color=st["time_optimal"],
                linestyle="--", linewidth=1.5, zorder=3, label="time-optimal trajectory")
    if frame == "frenet":
        ax.set_xlim(lo[0], hi[0] + 0.6)          # room for the labels
    else:
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal", adjustable="box")
    if legend:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="x-small",
                  framealpha=0.9)
    return ax


def _step_candidate(record: StepRecord, candidate: int):
    """A recorded planner step's result, its candidate ``candidate``, the ego state and the
    opponents (n, 3)."""
    pr = record.planner
    return (pr, pr.candidates[int(candidate)], np.asarray(record.x, dtype=float),
            np.asarray(pr.opponents, dtype=float).reshape(-1, 3))


def plot_bezier_control_points(track, record: StepRecord, candidate: int, ax: Axes | None = None,
                               legend: bool = True, margin: float = 0.4,
                               length: float = _VEHICLE_LENGTH,
                               width: float = _VEHICLE_WIDTH) -> Axes:
    """The Bezier reference of one region and its four control points (the paper's Fig. 5).

    In the ``(s, e_y)`` plane: the region's corridor ``[lo, hi]`` shaded, the opponents in range
    (green), the ego (red), the curve (dashed black), its control points (blue dots, numbered
    ``P0..P3``) and their control polygon.

    Parameters
    ----------
    track : racepaper.track.Track
        The track.
    record : StepRecord
        One entry of :attr:`racepaper.strategy.RacingStrategy.records`.
    candidate : int
        Index into ``record.planner.candidates`` (region 0 or n: next to the boundary;
        otherwise between two opponents).
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure is created when omitted.
    legend : bool, optional
        Add a legend. Default True.
    margin : float, optional
        Space around the curve [m]. Default 0.4.
    length, width : float, optional
        Vehicle size [m].

    Returns
    -------
    matplotlib.axes.Axes
    """
    st = OVERTAKE_STYLE
    ax = _new_axes(ax, figsize=(6.0, 3.2))
    pr, c, x, o = _step_candidate(record, candidate)
    _frenet_axes(ax, track)
    cp = np.asarray(c.control_points, dtype=float)
    ax.fill_between([cp[0, 0] - margin, cp[-1, 0] + margin], c.lo, c.hi, color="gray",
                    alpha=0.15, zorder=1, label=f"region {c.region}")
    for i, oi in enumerate(o):
        draw_vehicle(ax, track, oi[0], oi[1], 0.0, st["in_range"], "frenet", length, width,
                     label="opponents in range" if i == 0 else None)
    draw_vehicle(ax, track, x[4], x[5], 0.0, st["ego"], "frenet", length, width, label="ego",
                 zorder=7)
    bs, be = _bezier_dense(c)
    ax.plot(bs, be, color=st["bezier"], linestyle="--", linewidth=1.5, zorder=4,
            label="Bezier reference")
    ax.plot(cp[:, 0], cp[:, 1], color=st["control_points"], linestyle=":", linewidth=1.0,
            zorder=4)
    ax.scatter(cp[:, 0], cp[:, 1], s=36, color=st["control_points"], zorder=8,
               label="control points")
    for i, (ps, pe) in enumerate(cp):
        ax.annotate(f"$P_{i}$", (ps, pe), xytext=(-14, 8) if i == 0 else (3, 5),
                    textcoords="offset points", fontsize="small", color=st["control_points"],
                    zorder=9)
    n = len(pr.candidates) - 1
    where = ("next to the boundary" if c.above is None or c.below is None
             else "between two opponents")
    ax.set_title(f"region {c.region} of {n + 1}: {where}", fontsize="small")
    ax.set_xlim(cp[0, 0] - margin, cp[-1, 0] + margin)
    if legend:
        ax.legend(loc="best", fontsize="x-small", framealpha=0.9)
    return ax


def plot_bezier_corner_case(track, record: StepRecord, candidate: int, ax: Axes | None = None,
                            opponent: int | None = None, legend: bool = True,
                            margin: float = 0.15, view_margin: float = 0.4,
                            length: float = _VEHICLE_LENGTH,
                            width: float = _VEHICLE_WIDTH) -> Axes:
    """A Bezier reference that crosses an opponent while its control points do not (Fig. 6).

    In the ``(s, e_y)`` plane.  The opponents move, so the test is in space and time
    (:func:`racepaper.planning.geometry.curve_conflicts`): the curve's samples at the planner
    steps ``k`` (the ego's constant-speed guess) are black dots, those in conflict with the
    opponent *at that step* are magenta crosses, and the opponent is drawn at the planning time
    (solid, with an arrow to where it is at the end of the horizon) and at the first
    conflicting step (outline) with, dotted, the zone where the ego's centre conflicts with it
    then (both footprints grown by ``margin / 2`` overlap: ``|ds| < length + margin`` and
    ``|de_y| < width + margin``).  The region's optimized
    trajectory (orange, markers at the same steps) keeps clear of it.

    Parameters
    ----------
    track : racepaper.track.Track
        The track.
    record : StepRecord
        One entry of :attr:`racepaper.strategy.RacingStrategy.records` (or one built by hand).
    candidate : int
        Index into ``record.planner.candidates``.
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure is created when omitted.
    opponent : int, optional
        Row of ``planner.opponents`` in conflict (default: the first one found).
    legend : bool, optional
        Add a legend. Default True.
    margin : float, optional
        Margin of the conflict test [m]. Default 0.15.
    view_margin : float, optional
        Space around the curve [m]. Default 0.4.
    length, width : float, optional
        Vehicle size [m].

    Returns
    -------
    matplotlib.axes.Axes
    """
    from matplotlib.patches import Rectangle

    from ..planning.geometry import curve_conflicts

    st = OVERTAKE_STYLE
    ax = _new_axes(ax, figsize=(7.0, 3.4))
    pr, c, x, o = _step_candidate(record, candidate)
    if opponent is None:
        hits = [m for m in range(len(o)) if len(curve_conflicts(c, o[m:m + 1], length, width,
                                                                margin))]
        opponent = hits[0] if hits else None
    _frenet_axes(ax, track)
    cp = np.asarray(c.control_points, dtype=float)
    k = np.asarray(c.k)
    tk = np.asarray(c.t, dtype=float)
    for m, om in enumerate(o):
        if m != opponent:
            draw_vehicle(ax, track, om[0], om[1], 0.0, st["in_range"], "frenet", length, width,
                         alpha=0.4)
    conf = np.zeros(0, dtype=int)
    if opponent is not None:
        om = o[opponent]
        conf = curve_conflicts(c, om[None, :], length, width, margin)
        draw_vehicle(ax, track, om[0], om[1], 0.0, st["in_range"], "frenet", length, width,
                     label="opponent at t")
        s_N = om[0] + om[2] * tk[-1]
        ax.annotate("", xy=(s_N, om[1]), xytext=(om[0], om[1]), zorder=8,
                    arrowprops={"arrowstyle": "->", "color": "black", "lw": 1.0})
        if len(conf):
            kk = int(conf[0])
            s_k = om[0] + om[2] * tk[kk - 1]
            draw_vehicle(ax, track, s_k, om[1], 0.0, st["in_range"], "frenet", length, width,
                         fill=False, alpha=0.9,
                         label=f"opponent at the first conflicting step (k = {kk})")
            ax.add_patch(Rectangle((s_k - (length + margin), om[1] - (width + margin)),
                                   2 * (length + margin), 2 * (width + margin), fill=False,
                                   edgecolor=st["in_range"], linestyle=":", linewidth=1.0,
                                   zorder=5, label="there, conflict zone of the ego's centre"))
    draw_vehicle(ax, track, x[4], x[5], 0.0, st["ego"], "frenet", length, width, label="ego",
                 zorder=7)
    bs, be = _bezier_dense(c)
    ax.plot(bs, be, color=st["bezier"], linestyle="--", linewidth=1.5, zorder=4,
            label=f"Bezier reference, region {c.region}")
    ax.scatter(c.s, c.ey, s=10, color=st["bezier"], zorder=5,
               label="reference at steps k (constant-speed guess)")
    if len(conf):
        sel = np.isin(k, conf)
        ax.scatter(np.asarray(c.s)[sel], np.asarray(c.ey)[sel], marker="x", s=45,
                   color=st["conflict"], linewidths=1.5, zorder=9,
                   label=f"conflicting steps ({len(conf)})")
    ax.plot(cp[:, 0], cp[:, 1], color=st["control_points"], linestyle=":", linewidth=1.0, zorder=4)
    ax.scatter(cp[:, 0], cp[:, 1], s=36, color=st["control_points"], zorder=8,
               label="control points")
    if c.x is not None:
        X = np.asarray(c.x, dtype=float)
        n_opt = len(curve_conflicts(_trajectory_ref(c), o, length, width, margin))
        ax.plot(X[:, 4], X[:, 5], color=st["optimized"], linewidth=2.2, marker="o", markersize=3,
                zorder=6, label=f"optimized trajectory ({n_opt} conflicting steps)")
    ax.set_xlim(min(cp[0, 0], x[4]) - view_margin, cp[-1, 0] + view_margin)
    dey = abs(x[5] - o[opponent, 1]) if opponent is not None else float("nan")
    ax.set_title(f"t = {record.t:.1f} s, region {c.region}: "
                 f"ego {dey:.2f} m to the side of the opponent", fontsize="small")
    if legend:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="x-small",
                  framealpha=0.9)
    return ax


def plot_speed_ey_comparison(track, race_df: pd.DataFrame, alone_df: pd.DataFrame,
                             axes: Sequence[Axes] | None = None,
                             labels: tuple[str, str] = ("with opponents", "LMPC alone"),
                             pass_s: Sequence[float] | None = None,
                             title: str | None = None) -> Figure:
    """Speed ``v_x`` and lateral offset ``e_y`` along the lap, race against LMPC alone (Fig. 8).

    The race (orange) and the lap without opponents (blue) against ``s``; the overtaking
    interval(s) of the race (``mode == "overtake"``, :func:`overtake_intervals`) shaded red,
    the steps where the strategy follows the opponents (``mode == "follow"``) grey.

    Parameters
    ----------
    track : racepaper.track.Track
        The track (its half width and lap length).
    race_df, alone_df : pandas.DataFrame
        Ego logs (``ClosedLoopResult.ego``) with ``s, vx, ey`` (and ``mode`` for the race).
    axes : sequence of two matplotlib.axes.Axes, optional
        Axes for ``v_x`` and ``e_y``; a new figure is created when omitted.
    labels : (str, str), optional
        Legend labels of the race and of the lap alone.
    pass_s : sequence of float, optional
        Ego ``s`` [m] where each opponent was passed (dotted vertical lines; NaN skipped).
    title : str, optional
        Title of the figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    for df in (race_df, alone_df):
        _lap_columns(df, ("s", "vx", "ey"))
    if axes is None:
        import matplotlib.pyplot as plt

        fig, (ax_v, ax_e) = plt.subplots(2, 1, figsize=(8.0, 4.6), layout="constrained",
                                         sharex=True)
    else:
        ax_v, ax_e = axes
        fig = ax_v.figure
    st = OVERTAKE_STYLE
    hw = track.half_width
    for mode, col, lab in (("overtake", st["overtake"], "overtaking"),
                           ("follow", "gray", "following")):
        shades = overtake_intervals(race_df, mode=mode)
        for a in (ax_v, ax_e):
            for n_, (s0, s1) in enumerate(shades):
                a.axvspan(s0, s1, color=col, alpha=0.15, linewidth=0,
                          label=lab if n_ == 0 else None)
    for a in (ax_v, ax_e):
        a.grid(True, alpha=0.3)
    marks = [float(v) for v in (pass_s or []) if v is not None and np.isfinite(v)]
    for a in (ax_v, ax_e):
        for n_, sp_ in enumerate(marks):
            a.axvline(sp_, color="dimgray", linestyle=":", linewidth=1.0,
                      label="opponent passed" if n_ == 0 else None)
    for df, lab, col in ((race_df, labels[0], st["optimized"]), (alone_df, labels[1], "tab:blue")):
        d = df[df["mode"].astype(str) != "done"] if "mode" in df.columns else df
        ax_v.plot(d["s"], d["vx"], color=col, linewidth=1.6, label=lab)
        ax_e.plot(d["s"], d["ey"], color=col, linewidth=1.6, label=lab)
    for edge in (hw, -hw):
        ax_e.axhline(edge, color=BOUNDARY_STYLE["color"], linestyle="--", linewidth=1.0)
    ax_e.set_ylim(-1.15 * hw, 1.15 * hw)
    ax_v.set_ylabel(r"$v_x$ [m/s]")
    ax_e.set_ylabel(r"$e_y$ [m]")
    ax_e.set_xlabel(r"$s$ [m]")
    ax_e.set_xlim(0.0, track.lap_length)
    ax_v.legend(loc="lower right", fontsize="small")
    if title is not None:
        fig.suptitle(title)
    return fig
