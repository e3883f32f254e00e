"""Pieces shared by every controller: the fallback policy for failed solves, the footprint's
linearized reach across the track, and the condensing of an LTV model (the states eliminated)."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from ..params import NU, NX, Limits

__all__ = ["Fallback", "SolverStats", "condense", "footprint_reach", "footprint_rows"]


class SolverStats(Protocol):
    """What every solver of the racing stack (LMPC, planner, MPC-CBF, the strategy itself)
    offers: ``reset()`` before a race, and ``stats()``, its failure and fallback counters since
    then (flat ``name -> int``; :func:`racepaper.experiments.race_metrics` writes them into the
    case row)."""

    def reset(self) -> None: ...

    def stats(self) -> dict[str, int]: ...


def footprint_reach(vehicle, epsi):
    """How far the body reaches beyond its centre across the track [m] at heading errors
    ``epsi``, on either side: ``l/2 |sin e_psi| + d/2 |cos e_psi|`` (the rectangle's half
    extent across the track at any heading, turned around too)."""
    e = np.asarray(epsi, float)
    return 0.5 * vehicle.length * np.abs(np.sin(e)) + 0.5 * vehicle.width * np.abs(np.cos(e))


def footprint_rows(vehicle, epsi_bar, ey_max: float):
    """The lateral rows of a footprint bound, linearized in ``e_psi``.

    The body reaches ``r(e_psi)`` (:func:`footprint_reach`) beyond its centre across the track,
    on either side.  Linearized at ``epsi_bar``, ``r ~ r0 + c e_psi``, the bound
    ``|e_y| + r(e_psi) <= ey_max + d/2`` becomes ``e_y + c e_psi <= H - r0`` and
    ``e_y - c e_psi >= -(H - r0)`` with ``H = ey_max + d/2``: at ``e_psi = 0`` it is
    ``|e_y| <= ey_max``, the bound of the centre alone.

    Returns
    -------
    c, bound : numpy.ndarray
        The ``e_psi`` coefficients and ``H - r0``, shaped like ``epsi_bar``.
    """
    e = np.asarray(epsi_bar, float)
    sin_e, cos_e = np.sin(e), np.cos(e)          # each once (footprint_reach's terms below)
    # |cos e_psi|: beyond a quarter turn the body's width reaches across again (at the small
    # headings of the LMPC's plans cos > 0, so these are its numbers bit for bit)
    c = 0.5 * vehicle.length * np.sign(sin_e) * cos_e \
        - 0.5 * vehicle.width * np.sign(cos_e) * sin_e
    reach = 0.5 * vehicle.length * np.abs(sin_e) + 0.5 * vehicle.width * np.abs(cos_e)
    r0 = reach - c * e
    return c, ey_max + 0.5 * vehicle.width - r0


def condense(A, B, C, x0):
    """The states of the LTV model ``x_{k+1} = A_k x_k + B_k u_k + C_k`` as an affine function
    of the inputs: ``x_{k+1} = X0_k + sum_j S_kj u_j``.

    Parameters
    ----------
    A, B, C : numpy.ndarray
        Shapes (N, 6, 6), (N, 6, 2), (N, 6).
    x0 : numpy.ndarray
        The state ``x_0``, shape (6,).

    Returns
    -------
    X0 : numpy.ndarray
        The free response ``x_1..x_N`` (all inputs zero), shape (N, 6).
    S : numpy.ndarray
        The input sensitivity, shape (6 N, 2 N): row ``6 k + i`` is state ``i`` of ``x_{k+1}``,
        column ``2 j + l`` input ``l`` of ``u_j`` (zero for ``j > k``).
    """
    N = len(A)
    X0 = np.empty((N, NX))
    S = np.zeros((N, NX, N * NU))
    steps = np.arange(N)
    S.reshape(N, NX, N, NU)[steps, :, steps, :] = B    # the blocks S_kk = B_k, at once
    x = x0
    for k in range(N):
        x = A[k] @ x + C[k]
        X0[k] = x
        if k > 0:
            np.matmul(A[k], S[k - 1, :, :NU * k], out=S[k, :, :NU * k])
    return X0, S.reshape(N * NX, N * NU)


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

    def stats(self) -> dict[str, int]:
        """The counters as solver statistics: ``fallback_shifted``, ``fallback_brake``."""
        return {f"fallback_{k}": int(v) for k, v in self.counts.items()}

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
