"""Learning MPC figures: one LMPC step (Fig. 3) and the lap times per iteration."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from .base import BOUNDARY_STYLE, CENTERLINE_STYLE, START_STYLE, _new_axes, draw_track

# --------------------------------------------------------------------------- Learning MPC
__all__ = ["LMPC_STYLE", "plot_lmpc_step", "plot_lap_times"]

#: Colours of the Learning-MPC illustration (the paper's Fig. 3).
LMPC_STYLE = {
    "laps_cmap": "Blues",          # stored closed-loop points, one shade per lap (newest darkest)
    "selected": "black",           # the selected safe-set points (crosses)
    "hull": "tab:green",           # their convex hull (filled)
    "prediction": "tab:orange",    # the open-loop prediction
    "current": "tab:red",          # the current state
}


def _hull_polygon(points: np.ndarray) -> np.ndarray | None:
    """Vertices (closed, counter-clockwise) of the 2-D hull of ``points``; None if flat."""
    from scipy.spatial import ConvexHull, QhullError

    pts = np.asarray(points, dtype=float)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(np.unique(pts, axis=0)) < 3:
        return None
    try:
        hull = ConvexHull(pts)
    except QhullError:          # collinear points: no area to fill
        return None
    v = pts[hull.vertices]
    return np.vstack([v, v[:1]])


def _densify(poly: np.ndarray, step: float = 0.02) -> np.ndarray:
    """A closed polygon with points inserted every ``step`` along its edges."""
    out = []
    for p0, p1 in zip(poly[:-1], poly[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(p1 - p0) / step)))
        out.append(p0 + np.linspace(0.0, 1.0, n, endpoint=False)[:, None] * (p1 - p0))
    out.append(poly[-1:])
    return np.vstack(out)


def _lmpc_project(track, x: np.ndarray, frame: str) -> np.ndarray:
    """States (n, 6) with lap-relative ``s`` to plane points (n, 2): ``(s, e_y)`` or ``(X, Y)``."""
    x = np.asarray(x, dtype=float)
    if frame == "frenet":
        return x[:, [4, 5]]
    X, Y, _ = track.to_global(x[:, 4], x[:, 5])
    return np.column_stack([np.atleast_1d(X), np.atleast_1d(Y)])


def plot_lmpc_step(track, lmpc, res, ax: Axes | None = None, frame: str = "global",
                   k_laps_shown: int = 3, margin: float = 0.6, show_track: bool = True,
                   legend: bool = True, rollout: np.ndarray | None = None) -> Axes:
    """One Learning-MPC step as in the paper's Fig. 3: safe set, its hull and the prediction.

    Draws the stored closed-loop points of the last ``k_laps_shown`` laps of ``lmpc.laps`` as
    dots (one shade of blue per lap, the newest darkest; only each lap's points before its finish,
    so the next lap's points, also stored as the lap's view past the line, keep their own shade),
    the safe-set points selected for this step (``lmpc.last_selection["SS"]``) as crosses, their
    convex hull as a filled green polygon, the open-loop prediction ``res.x`` as an orange line,
    the interpolated terminal point ``SS^T lambda`` as a green diamond and the current state
    ``res.x[0]`` as a red dot; the view is zoomed to the prediction and the selected points.

    Parameters
    ----------
    track : racepaper.track.Track
        The track.
    lmpc : racepaper.controllers.lmpc.LMPC
        The controller right after ``res = lmpc.solve(x)`` (its ``last_selection`` and ``laps``
        describe that solve).
    res : SolveResult
        The solve: ``res.x`` (N + 1, 6) predicted states with lap-relative ``s``; ``res.lam``
        the safe-set multipliers (optional).
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure is created when omitted.
    frame : {"global", "frenet"}, optional
        ``"global"``: on the track map (``X, Y``; the track is drawn when ``show_track``);
        ``"frenet"``: in the ``(s, e_y)`` plane, with the track edges and the LMPC's lateral
        bound ``|e_y| <= half_width - ey_margin``.  The terminal constraint is linear in the
        Frenet state, so the hull is taken in the ``(s, e_y)`` plane (the exact projection of the
        6-D hull); on the map it is drawn as that polygon's image (curved where the track
        curves), not as the hull of the mapped points.  Default ``"global"``.
    k_laps_shown : int, optional
        Stored laps shown as dots (the last ones). Default 3.
    margin : float, optional
        Space around the prediction and the selected points in the zoomed view [m]. Default 0.6.
    show_track : bool, optional
        Draw the track (edges, centre line, start line). Default True.
    legend : bool, optional
        Add a legend. Default True.
    rollout : numpy.ndarray, optional
        States (n, 6) with the same lap-relative ``s`` as ``res.x``, e.g. the nonlinear model
        driven by the planned inputs ``res.u``; drawn as a dashed grey line, to compare with the
        LMPC's linear (LTV) prediction.

    Returns
    -------
    matplotlib.axes.Axes
    """
    if frame not in ("global", "frenet"):
        raise ValueError(f"frame={frame!r}, expected 'global' or 'frenet'")
    sel = getattr(lmpc, "last_selection", None)
    if sel is None:
        raise ValueError("lmpc.last_selection is empty: call lmpc.solve(x) before plotting")
    xp = getattr(res, "x", None)
    if xp is None or np.ndim(xp) != 2 or np.shape(xp)[1] != 6:
        raise ValueError("res.x must be the (N + 1, 6) predicted states of a solve that returned "
                         "a solution")
    import matplotlib as mpl

    ax = _new_axes(ax, figsize=(6.0, 4.5))
    L = track.lap_length
    hw = track.half_width
    if show_track:
        if frame == "global":
            draw_track(track, ax=ax)
        else:
            ax.axhline(hw, **BOUNDARY_STYLE, label="track edges")
            ax.axhline(-hw, **BOUNDARY_STYLE)
            ax.axhline(0.0, **CENTERLINE_STYLE, label="centre line")
            ey_max = getattr(lmpc, "ey_max", None)
            if ey_max is not None and ey_max < hw:
                for e in (ey_max, -ey_max):
                    ax.axhline(e, color="gray", linestyle=":", linewidth=1.0)
                ax.plot([], [], color="gray", linestyle=":", linewidth=1.0,
                        label=r"LMPC bound on $e_y$")
            ax.set_xlabel(r"$s$ [m] (lap-relative)")
            ax.set_ylabel(r"$e_y$ [m]")
    # stored closed-loop points, one shade per lap
    shown = list(lmpc.laps)[-max(int(k_laps_shown), 0):] if k_laps_shown else []
    cmap = mpl.colormaps[LMPC_STYLE["laps_cmap"]]
    for i, lap in enumerate(shown):
        shade = cmap(0.95 if len(shown) == 1 else 0.35 + 0.6 * i / (len(shown) - 1))
        xs = np.asarray(lap.x, dtype=float)
        q = getattr(lap, "q", None)
        if q is not None and len(q) == len(xs):
            xs = xs[np.asarray(q) > 0]          # the lap itself, not its view past the finish
        if frame == "frenet":
            # the same points one lap earlier/later too, so data across the finish line show
            pts = np.vstack([xs[:, [4, 5]] + [d, 0.0] for d in (-L, 0.0, L)])
        else:
            pts = _lmpc_project(track, xs, frame)
        ax.scatter(pts[:, 0], pts[:, 1], s=9, color=shade, zorder=3,
                   label=f"stored lap {lap.lap}")
    # selected safe-set points and their convex hull (taken in the (s, e_y) plane, where the
    # terminal constraint is linear; on the map, that polygon's image under the Frenet map)
    SS = np.asarray(sel["SS"], dtype=float)
    ss_pts = _lmpc_project(track, SS, frame)
    poly = _hull_polygon(SS[:, [4, 5]])
    if poly is not None and frame == "global":
        dense = _densify(poly)
        X, Y, _ = track.to_global(dense[:, 0], dense[:, 1])
        poly = np.column_stack([X, Y])
    if poly is not None:
        ax.fill(poly[:, 0], poly[:, 1], color=LMPC_STYLE["hull"], alpha=0.25, zorder=2,
                label="convex hull of the safe set")
        ax.plot(poly[:, 0], poly[:, 1], color=LMPC_STYLE["hull"], linewidth=1.0, zorder=2)
    ax.scatter(ss_pts[:, 0], ss_pts[:, 1], marker="x", s=22, linewidths=0.9,
               color=LMPC_STYLE["selected"], zorder=4,
               label=f"selected safe-set points ({len(SS)})")
    # prediction, its interpolated terminal point, the current state
    pred = _lmpc_project(track, np.asarray(xp, dtype=float), frame)
    ax.plot(pred[:, 0], pred[:, 1], color=LMPC_STYLE["prediction"], linewidth=2.0, marker="o",
            markersize=3, zorder=5, label=f"open-loop prediction (N = {len(pred) - 1})")
    if rollout is not None:
        ro = _lmpc_project(track, np.asarray(rollout, dtype=float), frame)
        ax.plot(ro[:, 0], ro[:, 1], color="dimgray", linestyle="--", linewidth=1.2, marker=".",
                markersize=4, zorder=5, label="same inputs, nonlinear model")
    lam = getattr(res, "lam", None)
    if lam is not None and np.shape(lam) == (len(SS),):
        x_term = np.asarray(lam, dtype=float) @ SS
        tp = _lmpc_project(track, x_term[None, :], frame)
        ax.scatter(tp[:, 0], tp[:, 1], marker="D", s=40, facecolor=LMPC_STYLE["hull"],
                   edgecolor="black", linewidths=0.7, zorder=6,
                   label=r"terminal point $\sum_j \lambda_j x_j$")
    ax.scatter(pred[:1, 0], pred[:1, 1], s=60, color=LMPC_STYLE["current"], edgecolor="black",
               linewidths=0.7, zorder=7, label="current state")
    # zoom to the prediction (and the rollout) and the selected points
    box = np.vstack([pred, ss_pts] + ([ro] if rollout is not None else []))
    lo, hi = box.min(axis=0) - margin, box.max(axis=0) + margin
    if frame == "frenet":
        for s0 in (0.0, L):                         # the start line, if in view
            if lo[0] <= s0 <= hi[0]:
                ax.axvline(s0, color=START_STYLE["color"], linewidth=1.5)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(min(lo[1], -1.1 * hw), max(hi[1], 1.1 * hw))
        ax.grid(True, alpha=0.3)
    else:
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal", adjustable="box")      # keep the zoom: the panel takes the shape
    if legend:
        ax.legend(loc="best", fontsize="x-small", framealpha=0.9)
    return ax


def plot_lap_times(lap_times_by_track: dict[str, pd.DataFrame], ocp_by_track: dict[str, float],
                   ax: Axes | Sequence[Axes] | None = None,
                   reference: dict[str, Sequence[float]] | None = None, ncols: int = 2) -> Figure:
    """Lap time against the iteration (lap) for each track: tracking laps, LMPC laps, the limit.

    Parameters
    ----------
    lap_times_by_track : dict of str to pandas.DataFrame
        Per track, the laps' ``lap, controller, lap_time`` (``OfflineData.lap_times``); laps whose
        ``controller`` is ``"lmpc"`` are drawn as a connected blue curve, the others (the PID and
        LTI-MPC tracking laps) as grey squares.
    ocp_by_track : dict of str to float
        Per track, the minimum lap time of the time-optimal control problem [s], drawn as a
        dashed horizontal line (tracks missing here get no line).
    ax : matplotlib.axes.Axes or sequence of Axes, optional
        One axes per track (all of one figure), or a single axes for a single track; a new figure
        with a ``ceil(n / ncols) x ncols`` grid is created when omitted.
    reference : dict of str to sequence of float, optional
        Per track, reference LMPC lap times (e.g. the authors' code), drawn as grey diamonds at
        the iterations of the first LMPC laps.
    ncols : int, optional
        Columns of the new grid. Default 2.

    Returns
    -------
    matplotlib.figure.Figure
        The figure; each panel is titled with its track.
    """
    from matplotlib.ticker import MaxNLocator

    names = list(lap_times_by_track)
    if not names:
        raise ValueError("plot_lap_times needs the lap times of at least one track")
    reference = reference or {}
    if ax is None:
        import matplotlib.pyplot as plt

        ncols = max(1, min(int(ncols), len(names)))
        nrows = int(math.ceil(len(names) / ncols))
        _, grid = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, 3.4 * nrows),
                               layout="constrained", squeeze=False)
        axes = list(grid.ravel())
        for extra in axes[len(names):]:
            extra.set_visible(False)
    else:
        axes = [ax] if isinstance(ax, Axes) else list(ax)
        if len(axes) < len(names):
            raise ValueError(f"got {len(axes)} axes for {len(names)} tracks")
    for name, a in zip(names, axes):
        lt = lap_times_by_track[name]
        missing = [c for c in ("lap", "controller", "lap_time") if c not in lt.columns]
        if missing:
            raise ValueError(f"lap times of {name!r} lack the column(s) {missing}")
        lt = lt.sort_values("lap")
        is_lmpc = lt["controller"].astype(str).str.lower() == "lmpc"
        trk, lm = lt[~is_lmpc], lt[is_lmpc]
        if len(trk):
            a.scatter(trk["lap"], trk["lap_time"], marker="s", s=30, color="dimgray", zorder=3,
                      label="tracking laps (" + ", ".join(dict.fromkeys(
                          trk["controller"].astype(str).str.upper())) + ")")
        if len(lm):
            a.plot(lm["lap"], lm["lap_time"], color="tab:blue", marker="o", markersize=5,
                   zorder=4, label="LMPC laps")
        ref = reference.get(name)
        if ref is not None and len(ref):
            first = int(lm["lap"].iloc[0]) if len(lm) else int(lt["lap"].max()) + 1
            a.scatter(first + np.arange(len(ref)), np.asarray(ref, dtype=float), marker="D",
                      s=28, facecolor="none", edgecolor="gray", linewidths=1.2, zorder=5,
                      label="authors' code")
        t_ocp = ocp_by_track.get(name)
        if t_ocp is not None and np.isfinite(t_ocp):
            a.axhline(t_ocp, color="tab:red", linestyle="--", linewidth=1.2,
                      label=f"min-lap-time OCP ({t_ocp:.2f} s)")
        a.set_ylim(bottom=0.0)
        a.xaxis.set_major_locator(MaxNLocator(integer=True))
        a.set_title(name)
        a.set_xlabel("iteration (lap)")
        a.set_ylabel("lap time [s]")
        a.grid(True, alpha=0.3)
        a.legend(loc="upper right", fontsize="x-small")
    return axes[0].figure
