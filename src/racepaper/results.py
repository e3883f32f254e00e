"""Result objects returned by every solver call (built on ``scipy.optimize.OptimizeResult``)."""

from __future__ import annotations

import functools
import time

from scipy.optimize import OptimizeResult

__all__ = ["SolveResult", "timed"]


class SolveResult(OptimizeResult):
    """Outcome of one optimization solve.

    Attributes
    ----------
    success : bool
        Whether the solver reported a solution of the requested accuracy.
    status : str
        The solver's own status string (e.g. ``"solved"``, ``"maximum iterations reached"``).
    solve_time : float
        Wall time [s] of the whole ``solve`` call that returned this result: linearization,
        problem assembly, the solver and any fallback (see :func:`timed`).
    qp_time : float
        Wall time [s] inside the QP or NLP solver calls only (a part of ``solve_time``).
    nit : int
        Solver iterations.
    x : numpy.ndarray
        Predicted states over the horizon, shape (N + 1, 6) (when the problem has states).
    u : numpy.ndarray
        Optimal inputs over the horizon, shape (N, 2).
    cost : float
        Objective value at the solution.
    fallback : str
        ``""`` when the solution was applied, else the fallback used (``"shifted"``,
        ``"brake"``).
    """

    def __repr__(self) -> str:  # compact: the arrays are long
        keys = ("success", "status", "solve_time", "qp_time", "nit", "cost", "fallback")
        items = ", ".join(f"{k}={self.get(k)!r}" for k in keys if k in self)
        return f"SolveResult({items})"


def timed(solve):
    """Decorate a controller's ``solve`` method so that its result's ``solve_time`` is the wall
    time of the whole call; the solver-only time the method recorded in ``solve_time`` moves to
    ``qp_time``."""
    @functools.wraps(solve)
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        res = solve(*args, **kwargs)
        wall = time.perf_counter() - t0
        res.qp_time = res.get("solve_time", float("nan"))
        res.solve_time = wall
        return res
    return wrapper
