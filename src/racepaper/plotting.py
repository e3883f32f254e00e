"""Drawing code of every figure of the project; the notebooks call it and never re-implement it.

Conventions
-----------
* Only matplotlib's object API is used: a new figure comes from :func:`matplotlib.pyplot.subplots`
  (so that notebooks with the inline backend display it), everything else is a method of a
  ``Figure`` or ``Axes``.  No backend is selected here: headless runs (papermill, CI) work
  because Jupyter kernels use the inline backend, and scripts may choose their own backend.
* Functions that draw into one panel take an optional ``ax`` and return it; functions that
  build a multi-panel figure take optional ``axes`` and return the ``Figure``.
* Track style as in the paper: boundaries solid blue, centre line dashed brown, start line
  marked across the track at ``s = 0`` with an arrow in the direction of travel.
* :func:`save_figure` writes ``.pdf`` and ``.png`` (150 dpi) next to each other.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

__all__ = [
    "BOUNDARY_STYLE", "CENTERLINE_STYLE", "START_STYLE", "SPEED_CMAP",
    "draw_track", "plot_tracks", "plot_path_speed", "plot_speed_profile",
    "plot_lateral_error", "plot_lap", "save_figure",
]

#: Line style of the track edges (solid blue, as in the paper).
BOUNDARY_STYLE = {"color": "tab:blue", "linestyle": "-", "linewidth": 1.5}
#: Line style of the centre line (dashed brown, as in the paper).
CENTERLINE_STYLE = {"color": "tab:brown", "linestyle": "--", "linewidth": 1.0}
#: Line style of the start/finish line across the track at s = 0.
START_STYLE = {"color": "black", "linestyle": "-", "linewidth": 2.5}
#: Colour map of speed-coloured paths.
SPEED_CMAP = "viridis"

_SAMPLES_PER_M = 40  # centre-line / edge samples per metre of lap: smooth arcs at any size


def _new_axes(ax: Axes | None, figsize: tuple[float, float] = (5.0, 4.0)) -> Axes:
    """Return ``ax``, or the single Axes of a new figure when ``ax`` is None."""
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt  # only to create figures known to the notebook backend

    _, new = plt.subplots(figsize=figsize, layout="constrained")
    return new


def _n_samples(track) -> int:
    return max(500, int(math.ceil(track.lap_length * _SAMPLES_PER_M)))


def draw_track(track, ax: Axes | None = None, centerline: bool = True, start_line: bool = True,
               labels: bool = True) -> Axes:
    """Draw a track: both edges, optionally the centre line, and the start line.

    Parameters
    ----------
    track : racepaper.track.Track
        The track to draw.
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure is created when omitted.
    centerline : bool, optional
        Draw the centre line (dashed brown). Default True.
    start_line : bool, optional
        Mark the start/finish line across the track at ``s = 0`` and the direction of travel.
        Default True.
    labels : bool, optional
        Label the axes ``X [m]`` and ``Y [m]``. Default True.

    Returns
    -------
    matplotlib.axes.Axes
        The axes, with equal aspect ratio.
    """
    ax = _new_axes(ax)
    n = _n_samples(track)
    (xl, yl), (xr, yr) = track.boundaries(n)
    ax.plot(xl, yl, **BOUNDARY_STYLE, label="track edges")
    ax.plot(xr, yr, **BOUNDARY_STYLE)
    if centerline:
        xc, yc = track.centerline(n)
        ax.plot(xc, yc, **CENTERLINE_STYLE, label="centre line")
    if start_line:
        hw = track.half_width
        xs, ys, psi = track.to_global(np.zeros(2), np.array([-hw, hw]))
        ax.plot(xs, ys, **START_STYLE, solid_capstyle="butt", label="start line", zorder=3)
        # Arrow along the direction of travel, starting on the centre line at s = 0.
        length = min(0.25 * track.lap_length, 1.5 * hw)
        ax.annotate("", xy=(length * math.cos(psi[0]), length * math.sin(psi[0])), xytext=(0.0, 0.0),
                    arrowprops={"arrowstyle": "->", "color": START_STYLE["color"], "lw": 1.2},
                    zorder=3)
    ax.set_aspect("equal", adjustable="datalim")
    if labels:
        ax.set_xlabel("X [m]")
        ax.set_ylabel("Y [m]")
    return ax


def plot_tracks(tracks: Sequence, axes: Sequence[Axes] | None = None, ncols: int = 2) -> Figure:
    """Draw several tracks side by side (a 2 x 2 grid for the project's four layouts).

    Parameters
    ----------
    tracks : sequence of racepaper.track.Track
        The tracks, drawn in order row by row.
    axes : sequence of matplotlib.axes.Axes, optional
        At least ``len(tracks)`` axes to draw into (all of one figure); a new figure with a
        ``ceil(len(tracks) / ncols) x ncols`` grid is created when omitted.
    ncols : int, optional
        Columns of the new grid. Default 2.

    Returns
    -------
    matplotlib.figure.Figure
        The figure; each panel's title gives the track name and its lap length.
    """
    tracks = list(tracks)
    if not tracks:
        raise ValueError("plot_tracks needs at least one track")
    if axes is None:
        import matplotlib.pyplot as plt

        ncols = max(1, min(int(ncols), len(tracks)))
        nrows = int(math.ceil(len(tracks) / ncols))
        _, grid = plt.subplots(nrows, ncols, figsize=(4.5 * ncols, 3.8 * nrows), layout="constrained",
                               squeeze=False)
        axes = list(grid.ravel())
        for extra in axes[len(tracks):]:
            extra.set_visible(False)
    else:
        axes = list(axes)
        if len(axes) < len(tracks):
            raise ValueError(f"got {len(axes)} axes for {len(tracks)} tracks")
    for track, ax in zip(tracks, axes):
        draw_track(track, ax=ax)
        ax.set_title(f"{track.name} ({track.lap_length:.2f} m)")
    axes[0].legend(loc="best", fontsize="small")
    return axes[0].figure


def _lap_columns(ego_df: pd.DataFrame, needed: Sequence[str]) -> None:
    missing = [c for c in needed if c not in ego_df.columns]
    if missing:
        raise ValueError(f"ego_df lacks the column(s) {missing}; expected the ego log of "
                         "racepaper.sim.run_closed_loop (ClosedLoopResult.ego)")
    if len(ego_df) < 2:
        raise ValueError(f"ego_df has {len(ego_df)} row(s); a path needs at least 2")


def plot_path_speed(track, ego_df: pd.DataFrame, ax: Axes | None = None, colorbar: bool = True,
                    vmin: float | None = None, vmax: float | None = None, cmap: str = SPEED_CMAP
                    ) -> Axes:
    """Draw the track and the vehicle's global path ``(X, Y)`` coloured by its speed ``vx``.

    Parameters
    ----------
    track : racepaper.track.Track
        The track the path was driven on.
    ego_df : pandas.DataFrame
        Closed-loop log of one vehicle with columns ``X, Y, vx`` (e.g. ``ClosedLoopResult.ego``).
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure is created when omitted.
    colorbar : bool, optional
        Add a colour bar for the speed. Default True.
    vmin, vmax : float, optional
        Limits of the colour scale [m/s]; the data range by default.
    cmap : str, optional
        Colour map. Default :data:`SPEED_CMAP`.

    Returns
    -------
    matplotlib.axes.Axes
    """
    _lap_columns(ego_df, ("X", "Y", "vx"))
    ax = _new_axes(ax)
    draw_track(track, ax=ax)
    xy = ego_df[["X", "Y"]].to_numpy(dtype=float)
    v = ego_df["vx"].to_numpy(dtype=float)
    segments = np.stack([xy[:-1], xy[1:]], axis=1)
    v_seg = 0.5 * (v[:-1] + v[1:])
    norm = Normalize(vmin=np.nanmin(v) if vmin is None else vmin,
                     vmax=np.nanmax(v) if vmax is None else vmax)
    lc = LineCollection(segments, cmap=cmap, norm=norm, linewidths=2.0, zorder=4)
    lc.set_array(v_seg)
    ax.add_collection(lc)
    ax.autoscale_view()
    if colorbar:
        ax.figure.colorbar(lc, ax=ax, label=r"$v_x$ [m/s]", shrink=0.8)
    return ax


def _s_axis(ego_df: pd.DataFrame) -> np.ndarray:
    """Arc length travelled since the first row of the log [m] (monotone across laps)."""
    s = ego_df["s"].to_numpy(dtype=float)
    return s - s[0]


def plot_speed_profile(ego_df: pd.DataFrame, ax: Axes | None = None, v_target: float | None = None,
                       label: str | None = None) -> Axes:
    """Longitudinal speed ``vx`` against the arc length travelled.

    Parameters
    ----------
    ego_df : pandas.DataFrame
        Closed-loop log with columns ``s`` (cumulative) and ``vx``.
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure is created when omitted.
    v_target : float, optional
        Target speed [m/s], drawn as a dotted horizontal line.
    label : str, optional
        Legend label of the curve.

    Returns
    -------
    matplotlib.axes.Axes
    """
    _lap_columns(ego_df, ("s", "vx"))
    ax = _new_axes(ax, figsize=(6.0, 2.5))
    ax.plot(_s_axis(ego_df), ego_df["vx"].to_numpy(dtype=float), color="tab:green", label=label)
    if v_target is not None:
        ax.axhline(v_target, color="gray", linestyle=":", linewidth=1.0,
                   label=f"target {v_target:g} m/s")
        ax.legend(loc="lower right", fontsize="small")
    ax.set_xlabel(r"$s - s_0$ [m]")
    ax.set_ylabel(r"$v_x$ [m/s]")
    ax.grid(True, alpha=0.3)
    return ax


def plot_lateral_error(track, ego_df: pd.DataFrame, ax: Axes | None = None,
                       label: str | None = None) -> Axes:
    """Lateral offset ``e_y`` against the arc length travelled, with the track edges dashed.

    Parameters
    ----------
    track : racepaper.track.Track
        The track (for its half width).
    ego_df : pandas.DataFrame
        Closed-loop log with columns ``s`` (cumulative) and ``ey``.
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure is created when omitted.
    label : str, optional
        Legend label of the curve.

    Returns
    -------
    matplotlib.axes.Axes
    """
    _lap_columns(ego_df, ("s", "ey"))
    ax = _new_axes(ax, figsize=(6.0, 2.5))
    hw = track.half_width
    ax.plot(_s_axis(ego_df), ego_df["ey"].to_numpy(dtype=float), color="tab:red", label=label)
    for edge in (hw, -hw):
        ax.axhline(edge, color=BOUNDARY_STYLE["color"], linestyle="--", linewidth=1.0)
    ax.set_ylim(-1.15 * hw, 1.15 * hw)
    ax.set_xlabel(r"$s - s_0$ [m]")
    ax.set_ylabel(r"$e_y$ [m]")
    ax.grid(True, alpha=0.3)
    return ax


def plot_lap(track, ego_df: pd.DataFrame, title: str | None = None, v_target: float | None = None,
             axes: Sequence[Axes] | None = None) -> Figure:
    """One lap: the global path coloured by speed on the track, and ``vx``, ``e_y`` against ``s``.

    Parameters
    ----------
    track : racepaper.track.Track
        The track the lap was driven on.
    ego_df : pandas.DataFrame
        Closed-loop log of the ego (``ClosedLoopResult.ego``): columns ``s, ey, vx, X, Y``.
    title : str, optional
        Title of the figure.
    v_target : float, optional
        Target speed [m/s], drawn in the speed panel.
    axes : sequence of three matplotlib.axes.Axes, optional
        Axes for (path, speed, lateral error); a new figure is created when omitted (path on the
        left, the two profiles stacked on the right).

    Returns
    -------
    matplotlib.figure.Figure
    """
    if axes is None:
        import matplotlib.pyplot as plt

        fig, grid = plt.subplots(2, 2, figsize=(11.0, 4.8), layout="constrained",
                                 width_ratios=(1.15, 1.0))
        gs = grid[0, 0].get_gridspec()
        for a in grid[:, 0]:
            a.remove()
        ax_path = fig.add_subplot(gs[:, 0])
        ax_v, ax_ey = grid[0, 1], grid[1, 1]
        ax_v.sharex(ax_ey)
        ax_v.tick_params(labelbottom=False)
    else:
        ax_path, ax_v, ax_ey = axes
        fig = ax_path.figure
    plot_path_speed(track, ego_df, ax=ax_path)
    plot_speed_profile(ego_df, ax=ax_v, v_target=v_target)
    plot_lateral_error(track, ego_df, ax=ax_ey)
    if axes is None:
        ax_v.set_xlabel("")
    if title is not None:
        fig.suptitle(title)
    return fig


def save_figure(fig: Figure, path_without_suffix, dpi: int = 150) -> list[Path]:
    """Write ``fig`` as ``<path>.pdf`` and ``<path>.png``, creating the folder.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path_without_suffix : str or os.PathLike
        Target path without suffix (e.g. ``"../figures/tracks"``); a trailing ``.pdf`` or
        ``.png`` is dropped.  Other dots in the name are kept (``lap_v0.8`` stays as it is).
    dpi : int, optional
        Resolution of the PNG. Default 150.

    Returns
    -------
    list of pathlib.Path
        The PDF and the PNG written.

    Notes
    -----
    Time stamps are left out of the files' metadata so that re-running a notebook on the same
    inputs gives byte-identical PDFs (PNGs are reproducible anyway).
    """
    base = Path(path_without_suffix)
    if base.suffix.lower() in (".pdf", ".png"):
        base = base.with_suffix("")
    base.parent.mkdir(parents=True, exist_ok=True)
    out_pdf = base.parent / f"{base.name}.pdf"
    out_png = base.parent / f"{base.name}.png"
    fig.savefig(out_pdf, metadata={"CreationDate": None})
    fig.savefig(out_png, dpi=dpi)
    return [out_pdf, out_png]


# --------------------------------------------------------------------------- Learning MPC
__all__ += ["LMPC_STYLE", "plot_lmpc_step", "lmpc_terminal_in_hull", "plot_lap_times"]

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


def lmpc_terminal_in_hull(lmpc, res, tol: float = 1e-3) -> bool:
    """Whether the predicted terminal state of ``res`` lies in the ``(s, e_y)`` hull of the selected
    safe-set points (the projection of their 6-D convex hull).

    Points within ``tol`` [m] outside an edge count as inside (a terminal state on the hull's
    boundary, a convex combination of two points, is the common case).
    """
    from scipy.spatial import ConvexHull, QhullError

    pts = np.asarray(lmpc.last_selection["SS"], dtype=float)[:, [4, 5]]
    xn = np.asarray(res.x, dtype=float)[-1, [4, 5]]
    try:
        hull = ConvexHull(pts)
    except QhullError:
        return False
    return bool(np.all(hull.equations[:, :2] @ xn + hull.equations[:, 2] <= tol))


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


# --------------------------------------------------------------------------- Overtaking
__all__ += ["OVERTAKE_STYLE", "draw_vehicle", "pick_snapshots", "pick_planner_step",
            "find_corner_case", "overtake_intervals", "plot_overtake_snapshot", "plot_overtake_snapshots",
            "plot_planner_candidates", "plot_bezier_control_points", "plot_bezier_corner_case",
            "plot_speed_ey_comparison", "animate_overtake"]

#: Colours of the overtaking figures (the paper's Figs. 1, 4-8).
OVERTAKE_STYLE = {
    "ego": "tab:red",               # the ego vehicle
    "opponent": "tab:blue",         # an opponent out of the overtaking range
    "in_range": "tab:green",        # an opponent in the overtaking range (eq. (5))
    "optimized": "tab:orange",      # optimized trajectories (the selected one solid)
    "bezier": "black",              # Bezier reference paths (dashed)
    "control_points": "tab:blue",   # Bezier control points
    "time_optimal": "tab:green",    # the time-optimal (LMPC) trajectory (dashed)
    "conflict": "magenta",          # samples of a reference path inside an opponent's footprint
    "overtake": "tab:red",          # shading of the overtaking interval
}

_VEHICLE_LENGTH = 0.4   # the paper's 1:10 cars [m] (racepaper.params.VehicleParams)
_VEHICLE_WIDTH = 0.2


def _rectangle(x: float, y: float, heading: float, length: float, width: float) -> np.ndarray:
    """Corners (4, 2) of a ``length x width`` rectangle centred at ``(x, y)``."""
    c, s = math.cos(heading), math.sin(heading)
    local = 0.5 * np.array([[length, width], [length, -width], [-length, -width], [-length, width]])
    return np.column_stack([x + local[:, 0] * c - local[:, 1] * s,
                            y + local[:, 0] * s + local[:, 1] * c])


def _vehicle_corners(track, s: float, ey: float, epsi: float, frame: str,
                     length: float, width: float) -> np.ndarray:
    if frame == "frenet":            # axis-aligned: the (s, e_y) axes have unequal scales
        return _rectangle(float(s), float(ey), 0.0, length, width)
    X, Y, psi = track.to_global(float(s), float(ey))
    return _rectangle(float(X), float(Y), float(psi) + float(epsi), length, width)


def draw_vehicle(ax: Axes, track, s: float, ey: float, epsi: float = 0.0, color: str = "tab:red",
                 frame: str = "global", length: float = _VEHICLE_LENGTH,
                 width: float = _VEHICLE_WIDTH, alpha: float = 0.9, fill: bool = True,
                 label: str | None = None, zorder: float = 6):
    """Draw one car as a ``length x width`` rectangle at Frenet position ``(s, e_y)``.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where to draw.
    track : racepaper.track.Track
        The track (for the map).
    s, ey : float
        Arc length (any lap) and lateral offset of the car's centre [m].
    epsi : float, optional
        Heading relative to the centre line [rad] (the map only). Default 0.
    color : str, optional
        Colour. Default red (the ego).
    frame : {"global", "frenet"}, optional
        On the map (rotated with the track's heading plus ``epsi``) or in the ``(s, e_y)`` plane
        (axis-aligned). Default ``"global"``.
    length, width : float, optional
        Size [m]. Default 0.4 x 0.2 (the paper's cars).
    alpha : float, optional
        Opacity. Default 0.9.
    fill : bool, optional
        Filled (default) or outline only.
    label : str, optional
        Legend label.
    zorder : float, optional
        Drawing order. Default 6.

    Returns
    -------
    matplotlib.patches.Polygon
        The patch (its ``set_xy`` moves it, as in :func:`animate_overtake`).
    """
    from matplotlib.patches import Polygon

    if frame not in ("global", "frenet"):
        raise ValueError(f"frame={frame!r}, expected 'global' or 'frenet'")
    corners = _vehicle_corners(track, s, ey, epsi, frame, length, width)
    patch = Polygon(corners, closed=True, facecolor=color if fill else "none", edgecolor=color,
                    alpha=alpha, linewidth=1.0, label=label, zorder=zorder)
    ax.add_patch(patch)
    return patch


def _xy(track, s, ey, frame: str) -> tuple[np.ndarray, np.ndarray]:
    """Points ``(s, e_y)`` in the plane of ``frame``: themselves or their map image."""
    s = np.asarray(s, dtype=float)
    ey = np.asarray(ey, dtype=float)
    if frame == "frenet":
        return s, ey
    X, Y, _ = track.to_global(s, ey)
    return np.asarray(X, dtype=float), np.asarray(Y, dtype=float)


def _bezier_dense(cand: dict, n: int = 80) -> tuple[np.ndarray, np.ndarray]:
    from .planning.geometry import bezier_point

    return bezier_point(np.linspace(0.0, 1.0, n), cand["control_points"])


def _selected(record: dict) -> dict | None:
    pr = record["planner"]
    sel = int(pr.get("selected", -1))
    return pr.candidates[sel] if sel >= 0 else None


def _opponents_near(track, record: dict) -> tuple[np.ndarray, np.ndarray]:
    """All opponents of a record, ``s`` brought next to the ego's, and the in-range mask."""
    x = np.asarray(record["x"], dtype=float)
    o = np.asarray(record["opponents"], dtype=float).reshape(-1, 3).copy()
    if len(o):
        o[:, 0] = x[4] + np.asarray(track.signed_ds(o[:, 0], x[4]), dtype=float)
    mask = np.zeros(len(o), dtype=bool)
    ids = np.asarray(record.get("in_range", []), dtype=int)
    mask[ids[ids < len(o)]] = True
    return o, mask


def _frenet_axes(ax: Axes, track, xlabel: str = r"$s$ [m]") -> None:
    hw = track.half_width
    ax.axhline(hw, **BOUNDARY_STYLE, label="track edges")
    ax.axhline(-hw, **BOUNDARY_STYLE)
    ax.axhline(0.0, **CENTERLINE_STYLE, label="centre line")
    ax.set_ylim(-1.15 * hw, 1.15 * hw)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(r"$e_y$ [m]")
    ax.grid(True, alpha=0.3)


def pick_snapshots(records: Sequence[dict], n: int = 4, track=None,
                   s_range: tuple[float, float] | None = None, segment: str | None = None,
                   min_in_range: int = 1, mode: str | None = "overtake") -> list[int]:
    """Indices of ``n`` overtaking steps spread evenly in time, for snapshot figures.

    Parameters
    ----------
    records : sequence of dict
        :attr:`racepaper.strategy.RacingStrategy.records` of one race.
    n : int, optional
        How many. Default 4.
    track : racepaper.track.Track, optional
        Needed with ``s_range`` or ``segment``.
    s_range : (float, float), optional
        Keep only steps whose ego ``s`` (wrapped to the lap) lies in ``[lo, hi]``.
    segment : {"curve", "straight"}, optional
        Keep only steps with the ego on a curve (non-zero curvature) or on a straight.
    min_in_range : int, optional
        Keep only steps with at least this many opponents in range. Default 1.
    mode : str, optional
        Keep only steps of this strategy mode (the record's ``mode``; records without one count
        as ``"overtake"``): default ``"overtake"``, the steps that track the selected
        trajectory (``"follow"`` steps stay behind the opponents); None keeps every mode.

    Returns
    -------
    list of int
        Ascending indices into ``records`` of steps whose planner succeeded (fewer than ``n``
        when fewer qualify).
    """
    if segment not in (None, "curve", "straight"):
        raise ValueError(f"segment={segment!r}, expected 'curve', 'straight' or None")
    if (s_range is not None or segment is not None) and track is None:
        raise ValueError("pick_snapshots needs the track with s_range or segment")
    keep = []
    for i, r in enumerate(records):
        if not r["planner"].success or len(r.get("in_range", [])) < min_in_range:
            continue
        if mode is not None and r.get("mode", "overtake") != mode:
            continue
        s = float(r["x"][4])
        if s_range is not None:
            sw = float(track.wrap(s))
            if not s_range[0] <= sw <= s_range[1]:
                continue
        if segment is not None:
            on_curve = abs(float(track.curvature(s))) > 1e-9
            if on_curve != (segment == "curve"):
                continue
        keep.append(i)
    if len(keep) <= n:
        return keep
    pos = np.linspace(0, len(keep) - 1, int(n)).round().astype(int)
    return [keep[p] for p in pos]


def pick_planner_step(records: Sequence[dict], min_in_range: int = 2) -> int | None:
    """Index of the most telling planner step for the paper's Figs. 4 and 5.

    Among the overtaking steps (``mode == "overtake"``, the selected trajectory is tracked)
    with the most opponents in range (at least ``min_in_range``) whose every region QP
    succeeded, the one whose selected trajectory is feasible, keeps out of every opponent's
    ellipse (``n_inside == 0``) and lies between two opponents (a middle region, as in the
    paper's Fig. 4), with the most feasible candidates; ties go to the earliest step.

    Returns
    -------
    int or None
        Index into ``records``; None if no step has ``min_in_range`` opponents in range.
    """
    best, best_key = None, None
    for i, r in enumerate(records):
        pr = r["planner"]
        n = len(pr.candidates) - 1
        if n < min_in_range or not pr.success or int(pr.selected) < 0:
            continue
        cands = pr.candidates
        sel = cands[int(pr.selected)]
        key = (r.get("mode", "overtake") == "overtake", n, all(c.get("success") for c in cands),
               bool(sel.get("feasible")),
               sel.get("n_inside", 1) == 0,
               sel.get("above") is not None and sel.get("below") is not None,
               sum(bool(c.get("feasible")) for c in cands))
        if best_key is None or key > best_key:
            best, best_key = i, key
    return best


def _trajectory_ref(cand: dict) -> dict:
    """An optimized trajectory in the form of a reference (steps, times, s, e_y) for checks."""
    X = np.asarray(cand["x"], dtype=float)
    return {"k": np.asarray(cand["k"]), "t": np.asarray(cand["t"], dtype=float),
            "s": X[1:, 4], "ey": X[1:, 5]}


def _control_points_clear(cand: dict, opps: np.ndarray, vx: float, length: float, width: float,
                          margin: float) -> bool:
    """No control point inside an opponent's footprint plus margin, at the time the ego's
    constant-speed guess reaches the point's ``s`` (the test of ``curve_conflicts``)."""
    cp = np.asarray(cand["control_points"], dtype=float)
    t = (cp[:, 0] - cp[0, 0]) / max(float(vx), 1e-3)
    s_opp = opps[None, :, 0] + opps[None, :, 2] * t[:, None]
    hit = ((np.abs(cp[:, :1] - s_opp) < length + margin)
           & (np.abs(cp[:, 1:2] - opps[None, :, 1]) < width + margin))
    inside = (cp[1:3, 1] >= cand["lo"] - 1e-9) & (cp[1:3, 1] <= cand["hi"] + 1e-9)
    return bool(not hit.any() and inside.all())


def find_corner_case(records: Sequence[dict], length: float = _VEHICLE_LENGTH,
                     width: float = _VEHICLE_WIDTH, margin: float = 0.15,
                     ey_max: float | None = None) -> dict | None:
    """The best example of the paper's Fig. 6 among recorded planner steps.

    A candidate qualifies when its Bezier reference enters an opponent's footprint plus
    ``margin`` (:func:`racepaper.planning.geometry.curve_conflicts`), its control points do not
    (:func:`_control_points_clear`: the inner two lie in the region, none is inside an
    opponent's box when the ego's guess gets there) and its optimized trajectory is feasible,
    free of conflicts and (with ``ey_max``) within ``|e_y| <= ey_max``.  Among those the one
    whose curve enters the opponent's footprint itself (no margin) at the most steps wins, then
    the one with the most conflicting steps, then the largest lateral difference between the
    ego and the opponent (the paper's "approaching with a large lateral difference").

    Parameters
    ----------
    records : sequence of dict
        :attr:`racepaper.strategy.RacingStrategy.records` (or dicts with ``x`` and ``planner``).
    length, width : float, optional
        Vehicle size [m].
    margin : float, optional
        Margin of the conflict test [m] (``PlannerParams.safety_margin``). Default 0.15.
    ey_max : float, optional
        Bound on the optimized trajectory's ``|e_y|`` [m] (e.g. ``half_width - width / 2``: the
        footprint on the track); no bound by default.

    Returns
    -------
    dict or None
        ``record`` (index), ``candidate`` (index), ``opponent`` (row of ``planner.opponents``),
        ``conflicts`` (steps k), ``deep`` (steps inside the bare footprint), ``dey``
        (|e_y ego - e_y opponent| [m]); None if no step qualifies.
    """
    from .planning.geometry import curve_conflicts

    best, best_key = None, None
    for i, r in enumerate(records):
        pr = r["planner"]
        o = np.asarray(pr.opponents, dtype=float).reshape(-1, 3)
        x = np.asarray(r["x"], dtype=float)
        for j, c in enumerate(pr.candidates):
            if c.get("x") is None or not c.get("success") or not c.get("feasible"):
                continue
            if len(curve_conflicts(_trajectory_ref(c), o, length, width, margin)):
                continue
            if ey_max is not None and np.abs(np.asarray(c["x"], dtype=float)[:, 5]).max() > ey_max:
                continue
            if not _control_points_clear(c, o, float(x[0]), length, width, margin):
                continue
            for m in range(len(o)):
                k = curve_conflicts(c, o[m:m + 1], length, width, margin)
                if not len(k):
                    continue
                dey = abs(float(x[5]) - float(o[m, 1]))
                deep = len(curve_conflicts(c, o[m:m + 1], length, width, 0.0))
                key = (deep, len(k), round(dey, 3))
                if best_key is None or key > best_key:
                    best_key = key
                    best = {"record": i, "candidate": j, "opponent": m, "conflicts": k,
                            "deep": deep, "dey": dey}
    return best


def overtake_intervals(ego_df: pd.DataFrame, column: str = "s", mode: str = "overtake"
                       ) -> list[tuple[float, float]]:
    """Contiguous runs of ``mode`` (default ``"overtake"``) in an ego log, as ``(start, end)`` of
    ``column``; each run extends to the next step (its input acts until then)."""
    if "mode" not in ego_df.columns:
        raise ValueError("ego_df lacks the 'mode' column (expected a RacingStrategy log)")
    on = (ego_df["mode"].astype(str) == mode).to_numpy()
    v = ego_df[column].to_numpy(dtype=float)
    out, start = [], None
    for i, flag in enumerate(on):
        if flag and start is None:
            start = i
        if start is not None and (not flag or i == len(on) - 1):
            end = i if flag else i - 1
            # the interval runs to the next step (the overtaking input acts until then)
            out.append((float(v[start]), float(v[min(end + 1, len(v) - 1)])))
            start = None
    return out


def _snapshot_window(track, record: dict, zoom: float | None, pad: float = 0.5
                     ) -> tuple[float, float, float]:
    """Centre ``(X, Y)`` and half size of a square map window of one overtaking step.

    With ``zoom`` given: centred on the ego, half size ``zoom``.  Otherwise the window holds the
    ego, the opponents in range and the selected trajectory, plus ``pad`` [m].
    """
    x = np.asarray(record["x"], dtype=float)
    X0, Y0, _ = track.to_global(float(x[4]), float(x[5]))
    if zoom is not None:
        return float(X0), float(Y0), float(zoom)
    opps, mask = _opponents_near(track, record)
    pts = [np.array([[float(X0), float(Y0)]])]
    if mask.any():
        pts.append(np.column_stack(_xy(track, opps[mask, 0], opps[mask, 1], "global")))
    cand = _selected(record)
    if cand is not None and cand.get("x") is not None:
        Xc = np.asarray(cand["x"], dtype=float)
        pts.append(np.column_stack(_xy(track, Xc[:, 4], Xc[:, 5], "global")))
    box = np.vstack(pts)
    lo, hi = box.min(axis=0), box.max(axis=0)
    c = 0.5 * (lo + hi)
    return float(c[0]), float(c[1]), float(max(0.5 * (hi - lo).max() + pad, 1.0))


def plot_overtake_snapshot(track, record: dict, ax: Axes | None = None, frame: str = "global",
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
    record : dict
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
    x = np.asarray(record["x"], dtype=float)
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
    if cand is not None and cand.get("x") is not None:
        X = np.asarray(cand["x"], dtype=float)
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
        pr = record["planner"]
        reg = f"region {int(pr.region)}" if int(pr.get("region", -1)) >= 0 else "no region"
        if record.get("mode", "overtake") != "overtake":
            reg += f" ({record['mode']})"
        ax.set_title(f"t = {record['t']:.1f} s, {int(mask.sum())} in range, {reg}",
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


def plot_overtake_snapshots(track, records: Sequence[dict], axes: Sequence[Axes] | None = None,
                            zoom: float | None = None, overview: bool = True,
                            path: np.ndarray | None = None, title: str | None = None,
                            length: float = _VEHICLE_LENGTH,
                            width: float = _VEHICLE_WIDTH) -> Figure:
    """Several instants of one overtake, one zoomed map panel each (the paper's Figs. 1, 7).

    Parameters
    ----------
    track : racepaper.track.Track
        The track.
    records : sequence of dict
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


def plot_planner_candidates(track, record: dict, time_optimal=None, ax: Axes | None = None,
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
    record : dict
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
    pr = record["planner"]
    x = np.asarray(record["x"], dtype=float)
    if frame == "global":
        draw_track(track, ax=ax, start_line=False)
    else:
        _frenet_axes(ax, track)
    o = np.asarray(pr.opponents, dtype=float).reshape(-1, 3)
    t_end = float(np.asarray(pr.candidates[0]["t"])[-1]) if pr.candidates else 0.0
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
        if c.get("x") is None:
            continue
        X = np.asarray(c["x"], dtype=float)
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
        tag = f"{c['region']}: $J_s$={c['J_s']:.0f}" + ("" if c.get("feasible") else " (slack)")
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
        s_end = max((c["s_end"] for c in pr.candidates), default=float(x[4]) + 1.0)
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


def plot_bezier_control_points(track, record: dict, candidate: int, ax: Axes | None = None,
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
    record : dict
        One entry of :attr:`racepaper.strategy.RacingStrategy.records`.
    candidate : int
        Index into ``record["planner"].candidates`` (region 0 or n: next to the boundary;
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
    pr = record["planner"]
    c = pr.candidates[int(candidate)]
    x = np.asarray(record["x"], dtype=float)
    o = np.asarray(pr.opponents, dtype=float).reshape(-1, 3)
    _frenet_axes(ax, track)
    cp = np.asarray(c["control_points"], dtype=float)
    ax.fill_between([cp[0, 0] - margin, cp[-1, 0] + margin], c["lo"], c["hi"], color="gray",
                    alpha=0.15, zorder=1, label=f"region {c['region']}")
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
    where = ("next to the boundary" if c["above"] is None or c["below"] is None
             else "between two opponents")
    ax.set_title(f"region {c['region']} of {n + 1}: {where}", fontsize="small")
    ax.set_xlim(cp[0, 0] - margin, cp[-1, 0] + margin)
    if legend:
        ax.legend(loc="best", fontsize="x-small", framealpha=0.9)
    return ax


def plot_bezier_corner_case(track, record: dict, candidate: int, ax: Axes | None = None,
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
    record : dict
        One entry of :attr:`racepaper.strategy.RacingStrategy.records` (or a dict with ``x``,
        ``planner``).
    candidate : int
        Index into ``record["planner"].candidates``.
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

    from .planning.geometry import curve_conflicts

    st = OVERTAKE_STYLE
    ax = _new_axes(ax, figsize=(7.0, 3.4))
    pr = record["planner"]
    c = pr.candidates[int(candidate)]
    x = np.asarray(record["x"], dtype=float)
    o = np.asarray(pr.opponents, dtype=float).reshape(-1, 3)
    if opponent is None:
        hits = [m for m in range(len(o)) if len(curve_conflicts(c, o[m:m + 1], length, width,
                                                                margin))]
        opponent = hits[0] if hits else None
    _frenet_axes(ax, track)
    cp = np.asarray(c["control_points"], dtype=float)
    k = np.asarray(c["k"])
    tk = np.asarray(c["t"], dtype=float)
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
            label=f"Bezier reference, region {c['region']}")
    ax.scatter(c["s"], c["ey"], s=10, color=st["bezier"], zorder=5,
               label="reference at steps k (constant-speed guess)")
    if len(conf):
        sel = np.isin(k, conf)
        ax.scatter(np.asarray(c["s"])[sel], np.asarray(c["ey"])[sel], marker="x", s=45,
                   color=st["conflict"], linewidths=1.5, zorder=9,
                   label=f"conflicting steps ({len(conf)})")
    ax.plot(cp[:, 0], cp[:, 1], color=st["control_points"], linestyle=":", linewidth=1.0, zorder=4)
    ax.scatter(cp[:, 0], cp[:, 1], s=36, color=st["control_points"], zorder=8,
               label="control points")
    if c.get("x") is not None:
        X = np.asarray(c["x"], dtype=float)
        n_opt = len(curve_conflicts(_trajectory_ref(c), o, length, width, margin))
        ax.plot(X[:, 4], X[:, 5], color=st["optimized"], linewidth=2.2, marker="o", markersize=3,
                zorder=6, label=f"optimized trajectory ({n_opt} conflicting steps)")
    ax.set_xlim(min(cp[0, 0], x[4]) - view_margin, cp[-1, 0] + view_margin)
    dey = abs(x[5] - o[opponent, 1]) if opponent is not None else float("nan")
    ax.set_title(f"t = {record.get('t', float('nan')):.1f} s, region {c['region']}: "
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


def animate_overtake(track, log: pd.DataFrame, records: Sequence[dict],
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
    records : sequence of dict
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
        ts = [float(r["t"]) for r in records]
        t_range = (min(ts) - 1.0, max(ts) + 1.0)
    times = t_all[(t_all >= t_range[0] - 1e-9) & (t_all <= t_range[1] + 1e-9)]
    stride = max(1, int(stride))
    if max_frames is not None and max_frames > 0:
        stride = max(stride, int(math.ceil(len(times) / int(max_frames))))
    times = times[::stride]
    if len(times) == 0:
        raise ValueError(f"no logged step in t_range={t_range}")
    by_t = {round(float(r["t"]), 6): r for r in records}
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
            in_range = {int(i) for i in rec["in_range"]}
        for v in vehicles:
            patches[v].set_xy(_rectangle(*poses[v][f], length, width))
            if v != "ego":
                col = st["in_range"] if int(str(v)[3:]) in in_range else st["opponent"]
                patches[v].set_facecolor(col)
                patches[v].set_edgecolor(col)
        tracked = rec is not None and rec.get("mode", "overtake") == "overtake"
        cand = _selected(rec) if tracked else None
        if cand is not None and cand.get("x") is not None:
            X = np.asarray(cand["x"], dtype=float)
            line_opt.set_data(*_xy(track, X[:, 4], X[:, 5], "global"))
            bs, be = _bezier_dense(cand)
            line_ref.set_data(*_xy(track, bs, be, "global"))
        else:
            line_opt.set_data([], [])
            line_ref.set_data([], [])
        ctl = rec.get("controller") if rec is not None else None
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


# --------------------------------------------------------------------------- Campaigns
__all__ += ["CAMPAIGN_STYLE", "plot_solve_time_boxplot", "plot_success_rates",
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
    from .tables import _require        # one input check for tables and their figures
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
    from .tables import PAPER_SOLVE_MS, solve_time_table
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
    ax.set_xticks(range(len(bins)))
    ax.set_xticklabels(bins)
    ax.set_xlabel("opponents' speed [m/s]")
    ax.set_ylabel("success rate after one lap")
    ax.set_ylim(-0.05, 1.38)
    ax.set_yticks(np.linspace(0, 1, 6))
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="upper center", ncol=2, fontsize="x-small", framealpha=0.9)
    return ax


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
    from .campaign import SPEED_BINS
    from .tables import PAPER_TABLE2, bin_label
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
