"""Overtaking planner of He, Zeng & Sreenath (ICRA 2022), Sec. III.

:mod:`racepaper.planning.geometry` holds its geometric part: the overtaking range (eq. (5)),
the homotopy regions between the opponents in range, and the cubic Bezier reference path of
every region.
"""

from .geometry import (
    PlannerParams,
    Region,
    RegionReference,
    bezier_control_points,
    bezier_ey_at,
    bezier_point,
    bezier_reference,
    curve_conflicts,
    homotopy_regions,
    in_overtaking_range,
    region_references,
)

__all__ = [
    "PlannerParams",
    "Region",
    "RegionReference",
    "bezier_control_points",
    "bezier_ey_at",
    "bezier_point",
    "bezier_reference",
    "curve_conflicts",
    "homotopy_regions",
    "in_overtaking_range",
    "region_references",
]
