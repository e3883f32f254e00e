"""Pieces shared by every controller: the fallback policy for failed solves."""

from __future__ import annotations

import numpy as np

from ..params import Limits

__all__ = ["Fallback"]


class Fallback:
    """The documented fallback when a solve fails: previous plan shifted, then braking.

    After a failed solve the controller applies the next input of the last successful plan
    (shifted by one step per consecutive failure).  Once that plan is used up, it brakes
    straight: ``a = max(a_min, -vx / dt)`` (never driving backwards), ``delta = 0``.
    Every use is counted in :attr:`counts`.
    """

    def __init__(self, limits: Limits, dt: float):
        self.limits = limits
        self.dt = dt
        self.reset()

    def reset(self) -> None:
        """Forget the stored plan and zero the counters."""
        self._plan: np.ndarray | None = None
        self._used = 0
        self.counts = {"shifted": 0, "brake": 0}

    def store(self, u_plan) -> None:
        """Remember the input sequence of a successful solve, shape (N, 2)."""
        self._plan = np.asarray(u_plan, dtype=float).reshape(-1, 2).copy()
        self._used = 0

    def input(self, vx: float) -> tuple[np.ndarray, str]:
        """Input to apply after a failure, and which fallback gave it."""
        self._used += 1
        if self._plan is not None and self._used < len(self._plan):
            self.counts["shifted"] += 1
            return np.clip(self._plan[self._used], self.limits.u_min, self.limits.u_max), "shifted"
        self.counts["brake"] += 1
        a = max(self.limits.a_min, min(0.0, -float(vx) / self.dt))
        return np.array([a, 0.0]), "brake"
