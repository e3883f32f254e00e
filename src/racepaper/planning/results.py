"""What one planner step returns: every region's candidate and the selection
(:meth:`racepaper.planning.trajectory.TrajectoryPlanner.plan`)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from .geometry import RegionReference

__all__ = ["Candidate", "PlannerResult"]


#: The fields a candidate takes from its region reference (:meth:`Candidate.of`).
_REF_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(RegionReference))


@dataclass(eq=False)
class Candidate(RegionReference):
    """One region's reference path and the solve of its trajectory QP (eq. (7))."""

    key: tuple[int | None, int | None] = (None, None)
    """Ids of the opponents bounding the region ``(above, below)`` (None: the track side);
    the switching penalty compares it with the last step's."""
    success: bool = False
    """The QP solver reported a solution."""
    status: str = ""
    """The solver's status (``"skipped (corridor closed)"`` when not solved)."""
    qp_ms: float = 0.0
    """Solve time of the QP [ms]."""
    nit: int = 0
    """Solver iterations."""
    x: np.ndarray | None = field(default=None, repr=False)
    """Planned states, shape (N + 1, 6), cumulative ``s`` (None when not solved)."""
    u: np.ndarray | None = field(default=None, repr=False)
    """Planned inputs, shape (N, 2)."""
    max_slack: float = np.inf
    """Largest separation slack, or track-bound slack beyond the car's current excursion
    past ``ey_limit`` [m]."""
    feasible: bool = False
    """``max_slack`` at most ``PlannerParams.infeasible_tol``."""
    n_inside: int = -1
    """Steps inside an opponent's barrier ellipse (``h < 0``; -1 when not solved)."""
    J_s: float = np.inf
    """Selection cost, eq. (6) (inf when not solved), with the progress at the lookahead
    horizon where :attr:`s_lookahead` is set, else at the plan's end."""
    s_lookahead: float = np.nan
    """``s`` the selection's lookahead reaches from the plan's end
    (:attr:`PlannerParams.lookahead_horizon`) [m, cumulative]; NaN when it is off, the QP
    was not solved, or the candidate was not compared (the selection's pool -- the solved
    candidates it chooses among -- held one candidate only, or not this one)."""

    @classmethod
    def of(cls, ref: RegionReference, **outcome) -> Candidate:
        """The candidate of region ``ref`` with the solve's ``outcome`` fields."""
        return cls(**{name: getattr(ref, name) for name in _REF_FIELDS}, **outcome)


@dataclass(eq=False)
class PlannerResult:
    """One planner step: every candidate and the selected one.

    The fields ``success``, ``status``, ``solve_time``, ``nit``, ``cost``, ``fallback``, ``x``
    and ``u`` mean what they mean in :class:`racepaper.results.SolveResult`.
    """

    success: bool
    """A candidate was selected, or every corridor is closed (nothing to solve)."""
    status: str
    """``"solved"``, ``"no feasible region"`` (the selected one needs slack), ``"no open
    corridor"`` (nothing solved, the strategy follows) or ``"every region failed"``."""
    candidates: list[Candidate] = field(repr=False)
    """One per region, top first."""
    selected: int = -1
    """Index into :attr:`candidates` of the chosen one (-1: none)."""
    region: int = -1
    """Its region number (-1: none)."""
    x: np.ndarray | None = field(default=None, repr=False)
    """The selected trajectory (cumulative ``s``)."""
    u: np.ndarray | None = field(default=None, repr=False)
    """The selected inputs."""
    solve_time: float = 0.0
    """Sum of the region QPs' solve times [s]."""
    wall_ms: float = 0.0
    """Wall time of the whole step (regions, Beziers, QPs, selection) [ms]."""
    nit: int = 0
    """Iterations of the selected candidate's QP."""
    cost: float = np.nan
    """Selection cost of the selected candidate."""
    fallback: str = ""
    """Always ``""`` (the strategy chooses the fallback, :mod:`racepaper.strategy`)."""
    n_failed: int = 0
    """Region solves that did not succeed."""
    n_skipped: int = 0
    """Closed corridors whose QP was not solved (``PlannerParams.skip_closed``)."""
    feasible: bool = False
    """Some solved candidate is feasible."""
    open: bool = False
    """The selected candidate's corridor is open."""
    usable: bool = False
    """The selected candidate is feasible and its corridor open (otherwise the racing
    strategy follows instead of passing)."""
    opponents: np.ndarray | None = field(default=None, repr=False)
    """The opponents planned around, rows ``(s, e_y, v_x)`` (``s`` next to the ego's)."""
    ids: np.ndarray | None = field(default=None, repr=False)
    """Their stable ids."""

    @property
    def chosen(self) -> Candidate | None:
        """The selected candidate (None when none was)."""
        return self.candidates[self.selected] if self.selected >= 0 else None
