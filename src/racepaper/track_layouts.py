"""The project's track layouts, by name: the segment lists behind
:meth:`racepaper.track.Track.from_name` (data only; the geometry is :mod:`racepaper.track`).

``l_shape``, ``m_shape``, ``goggle``, ``ellipse`` are the authors' public code's layouts;
``m_shape_icra2022`` is ``m_shape`` as it was in the authors' code when the paper was written
(their commit 1733ad2: the first straight 7.0 m instead of 3.0 m, the closing straight
7.66 m instead of 11.66 m; the same loop, 49.84 m, with its start/finish line 4 m further
along).  The paper's Monte Carlo tables almost certainly ran on ``m_shape_icra2022``: its
overtaking zone at s = 17.44-27.59 m is longer than an ``l_shape`` lap, Table II's 10-30 m
start range exceeds one ``l_shape`` lap, and the straight of its Fig. 7 at s = 10.5-11.5 m
exists on that layout only.
"""

from __future__ import annotations

import math

__all__ = ["TRACK_NAMES", "PAPER_TRACK", "LAYOUTS"]

#: Names of the built-in layouts, accepted by :meth:`Track.from_name` and :func:`make_track`.
TRACK_NAMES: tuple[str, ...] = ("l_shape", "m_shape", "goggle", "ellipse", "m_shape_icra2022")

#: The track the paper's Monte Carlo tables (II, III) ran on, as far as can be established
#: (see above); the default of the tables and figures.
PAPER_TRACK: str = "m_shape_icra2022"

_PI = math.pi

#: Built-in layouts as (length [m], turning angle [rad]); an angle of None is a straight.
# Arcs get R = L / angle exactly. The closing straight is computed by Track.
LAYOUTS: dict[str, tuple[tuple[float, float | None], ...]] = {
    "l_shape": (
        (1.0, None),
        (4.5, _PI),
        (2.25, -_PI / 2),
        (4.5, _PI),
        (2.8648, None),
        (2.25, _PI / 2),
    ),
    "m_shape": (
        (3.0, None),
        (2.3562, _PI / 2),
        (2.5, None),
        (9.1630, 5 * _PI / 6),
        (2.0, None),
        (3.1416, -2 * _PI / 3),
        (2.0, None),
        (9.1630, 5 * _PI / 6),
        (2.5, None),
        (2.3562, _PI / 2),
    ),
    "goggle": (
        (1.8, None),
        (2.4, -_PI / 2),
        (0.6, None),
        (2.4, -_PI / 2),
        (1.2, _PI / 10),
        (1.8, -_PI / 5),
        (1.2, _PI / 10),
        (2.4, -_PI / 2),
        (0.6, None),
        (2.4, -_PI / 2),
    ),
    "ellipse": (
        (3.0, None),
        (2.3562, -_PI / 2),
        (2.0, None),
        (2.3562, -_PI / 2),
        (6.0, None),
        (2.3562, -_PI / 2),
        (2.0, None),
        (2.3562, -_PI / 2),
    ),
}

# m_shape as in the authors' code when the paper was written (commit 1733ad2): the same
# segments but a first straight of 7.0 m (their later "Code for ICRA 2022" has 3.0 m)
LAYOUTS["m_shape_icra2022"] = ((7.0, None), *LAYOUTS["m_shape"][1:])
