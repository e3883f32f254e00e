"""Result objects returned by every solver call (built on ``scipy.optimize.OptimizeResult``)."""

from __future__ import annotations

from scipy.optimize import OptimizeResult

__all__ = ["SolveResult"]


class SolveResult(OptimizeResult):
    """Outcome of one optimization solve.

    Attributes
    ----------
    success : bool
        Whether the solver reported a solution of the requested accuracy.
    status : str
        The solver's own status string (e.g. ``"solved"``, ``"maximum iterations reached"``).
    solve_time : float
        Wall time of the solve [s], measured around the solver call.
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
        keys = ("success", "status", "solve_time", "nit", "cost", "fallback")
        items = ", ".join(f"{k}={self.get(k)!r}" for k in keys if k in self)
        return f"SolveResult({items})"
