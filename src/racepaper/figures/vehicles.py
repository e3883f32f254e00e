"""Cars and the overtaking figures' shared style and helpers: rectangles on the map or in
the (s, e_y) plane, a record's selected candidate and the opponents near it."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.axes import Axes

from ..params import VehicleParams
from .base import BOUNDARY_STYLE, CENTERLINE_STYLE

if TYPE_CHECKING:
    from ..planning.results import Candidate
    from ..strategy import StepRecord

__all__ = ["OVERTAKE_STYLE", "draw_vehicle"]

# --------------------------------------------------------------------------- Overtaking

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

_VEHICLE_LENGTH = VehicleParams().length    # the paper's 1:10 cars [m]
_VEHICLE_WIDTH = VehicleParams().width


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


def _bezier_dense(cand: Candidate, n: int = 80) -> tuple[np.ndarray, np.ndarray]:
    from ..planning.geometry import bezier_point

    return bezier_point(np.linspace(0.0, 1.0, n), cand.control_points)


def _selected(record: StepRecord) -> Candidate | None:
    pr = record.planner
    sel = int(pr.selected)
    return pr.candidates[sel] if sel >= 0 else None


def _opponents_near(track, record: StepRecord) -> tuple[np.ndarray, np.ndarray]:
    """All opponents of a record, ``s`` brought next to the ego's, and the in-range mask."""
    x = np.asarray(record.x, dtype=float)
    o = np.asarray(record.opponents, dtype=float).reshape(-1, 3).copy()
    if len(o):
        o[:, 0] = x[4] + np.asarray(track.signed_ds(o[:, 0], x[4]), dtype=float)
    mask = np.zeros(len(o), dtype=bool)
    ids = np.asarray(record.in_range, dtype=int)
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
