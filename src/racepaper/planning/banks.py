"""The planner's region QPs, as records: one :class:`_RegionBank` per count of opponents (the
structure every region QP of that count shares) holding one :class:`_Region` per region.
Built by :class:`racepaper.planning.trajectory.TrajectoryPlanner` once, in its constructor."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..qp import DenseQP, SparseQP


@dataclass
class _Region:
    """Per-region solver state: its QP instance (built once)."""

    qp: "SparseQP | DenseQP"


@dataclass
class _RegionBank:
    """The region QPs built for ``M`` opponents with separation rows: the variable layout
    (``z = [x_1..x_N | u | separation slack (N) | lateral slack (N)]``: offsets ``iu``, ``isg``,
    ``ie``, sizes ``nz``, ``m``), the sparse cost and rows (``P``, ``A``, ``rows``), the input
    bounds, the rows' bounds that are the same at every step (``lo_const``, ``hi_const``),
    the condensed form (``T``, ``Z``, ``Pc``, ``Ac``, ``K1``, ``K2``, ``q_slack``) and one
    :class:`_Region` per region."""

    M: int
    nz: int = 0
    m: int = 0
    iu: int = 0
    isg: int = 0
    ie: int = 0
    P: object = None
    A: object = None
    rows: dict | None = None
    u_lo: np.ndarray | None = None
    u_hi: np.ndarray | None = None
    q_slack: np.ndarray | None = None
    lo_const: np.ndarray | None = None
    hi_const: np.ndarray | None = None
    T: np.ndarray | None = None
    Z: np.ndarray | None = None
    Pc: np.ndarray | None = None
    Ac: np.ndarray | None = None
    K1: np.ndarray | None = None
    K2: np.ndarray | None = None
    regions: list = None
