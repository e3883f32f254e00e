"""The overtaking planner's selection, eq. (6): which solved candidate the ego tracks
(:meth:`racepaper.planning.trajectory.TrajectoryPlanner.plan` builds and solves the candidates,
then calls these).

* :func:`selection_pool`: the candidates the selection chooses among, in order of preference
  (feasible in an open corridor, else any in an open corridor, else feasible, else solved);
* :func:`add_lookahead`: the progress term taken at the lookahead horizon instead of the
  plan's end (:mod:`racepaper.planning.lookahead`, ``PlannerParams.lookahead_horizon``);
* :func:`select`: the least cost, ties to the corridor nearest the ego.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from .lookahead import Lookahead
from .results import Candidate

__all__ = ["selection_pool", "add_lookahead", "select", "corridor_distance"]


def selection_pool(cands: Sequence[Candidate]) -> list[int]:
    """Indices of the candidates the selection compares: those feasible in an open corridor,
    else those in an open corridor, else the feasible ones, else every solved one.  A closed
    corridor (narrower than the car plus margins) leads into the opponent or a deadlock even
    while its QP is still feasible (no overlap within the horizon yet)."""
    ok = [i for i, c in enumerate(cands) if c.success]
    feas = [i for i in ok if cands[i].feasible]
    return ([i for i in feas if cands[i].open] or [i for i in ok if cands[i].open]
            or feas or ok)


def add_lookahead(look: Lookahead, cands: Sequence[Candidate], pool: Sequence[int], t0: float,
                  cars, sides_of: Callable[[Candidate], list], K_s: float, lon: float,
                  sep: float) -> dict[int, float]:
    """Take the progress of the pool's candidates at the lookahead horizon: each candidate's
    :attr:`~Candidate.s_lookahead` is its rollout from its plan's last state (at ``t0``),
    on the sides ``sides_of(candidate)`` of ``cars``, and its ``J_s`` gains
    ``-K_s (s_L - s_N)``.  A pool of one needs none (nothing is compared); it is left as it
    is.

    Returns
    -------
    dict
        Candidate index -> the gain added to its ``J_s`` (empty for a pool of one).
    """
    gains: dict[int, float] = {}
    if len(pool) < 2:
        return gains
    for i in pool:
        c = cands[i]
        X = c.x
        c.s_lookahead = look.progress(t0, float(X[-1, 4]), float(X[-1, 5]), float(X[-1, 0]),
                                      cars, sides_of(c), lon, sep)
        gains[i] = float(-K_s * (c.s_lookahead - X[-1, 4]))
        c.J_s = float(c.J_s + gains[i])
    return gains


def select(pool: Sequence[int], J: Sequence[float], cands: Sequence[Candidate], ey0: float,
           tie_tol: float) -> int:
    """The candidate of ``pool`` (indices) of least selection cost ``J[i]``; ties (within
    ``tie_tol``): the corridor nearest the ego's ``e_y``, so the ego does not cross in front of
    an opponent for nothing."""
    best = min(pool, key=lambda i: J[i])
    ties = [i for i in pool if J[i] <= J[best] + tie_tol]
    return min(ties, key=lambda i: (corridor_distance(cands[i], ey0), J[i]))


def corridor_distance(ref, ey: float) -> float:
    """Lateral distance [m] from ``ey`` to a region's corridor (0 inside it)."""
    lo, hi = ref.corridor
    return float(max(lo - ey, ey - hi, 0.0))
