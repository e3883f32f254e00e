"""The track, a lap's path and speed, and saving a figure (Figs. of notebook 01); the shared
styles."""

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
