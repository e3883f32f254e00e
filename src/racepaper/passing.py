"""One definition of passing, on the lap circle: Tables II and III and their physical bound.

The authors' scripts (``plot/calculate_success_rate.py``, ``plot/calculate_overtaking_time.py``)
measure positions modulo the lap, centre against centre.  So does this module, the one place
where the project decides who is ahead of whom:

* the **gap** to an opponent is ``g = s_ego - s_opp`` on the circle of the lap
  (:meth:`racepaper.track.Track.signed_ds`, in ``[-L/2, L/2)``): an opponent drawn more than
  one lap "ahead" (Table II's 10-30 m on the 19.23 m ``l_shape``) is where it physically is;
* an **overtake** of opponent ``i`` starts at the first step the opponent is in the
  overtaking range (eq. (5), :func:`racepaper.planning.geometry.in_overtaking_range`: ahead
  by at most a few metres or behind by at most ``l``, so the gap is unambiguous there) and
  ends at the first later step the ego's rear is ahead of the opponent's front, ``g > l``
  (``l`` the car length); the **overtaking time** is end minus start.  From the start on the
  gap is followed continuously in time (unwrapped on the circle: a car moves far less than
  half a lap in one 0.1 s step), so an opponent that drives half a lap away from a stopped
  ego is not mistaken for one left behind, and an ego that pulls away by more than half a lap
  is still ahead;
* at the ego's **finish line** (the first step at which its lap is complete) an opponent is
  **overtaken** when its overtake has ended by then and the ego is still ahead of it (the
  followed gap still above ``l``: not passed back since);
* **success after one lap**: the lap complete, no collision, no departure, every opponent
  overtaken at the finish line;
* a **deadlock**: more than 10 s in a row with an opponent in range and the ego not ahead.

The **physical bound** of a set of cases (:func:`bound_outcome`) applies the same definitions
to an unobstructed ego that drives the minimum-lap-time trajectory (``data/<track>/ocp.csv``,
:class:`UnobstructedEgo`) from the start line, the opponents at their constant speeds: the
share of cases it would pass by its finish line.  Nothing can race faster than that lap, so no
racer exceeds the bound; a published rate above it cannot be reproduced with these
definitions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from .params import DEADLOCK_S, PlannerParams

__all__ = ["DEADLOCK_S", "gap", "window", "OvertakeOutcome", "overtakes", "UnobstructedEgo",
           "bound_outcome", "OvertakeMonitor"]



def gap(track, s_ego, s_opp):
    """Gap ``s_ego - s_opp`` on the circle of the lap, in ``[-L/2, L/2)`` [m] (broadcast)."""
    return np.asarray(track.signed_ds(s_ego, s_opp), dtype=float)


def window(in_range, gaps, length: float, lap_length: float):
    """Start and end step of an overtake from the per-step flags and gaps of one opponent.

    Parameters
    ----------
    in_range : array_like of bool, shape (K,)
        The opponent is in the overtaking range at step k.
    gaps : array_like, shape (K,)
        The gap ``s_ego - s_opp`` on the circle at step k (:func:`gap`).
    length : float
        Car length l [m].
    lap_length : float
        L [m].

    Returns
    -------
    start, end : int or None
        The first step in range (None: never), and the first later step at which the ego's
        rear is ahead of the opponent's front (None: not yet, or never started).
    followed : numpy.ndarray or None
        The gap from ``start`` on, unwrapped continuously in time (``followed[0]`` is the
        gap at ``start``); None when the overtake never started.
    """
    inr = np.asarray(in_range, dtype=bool)
    if not inr.any():
        return None, None, None
    k0 = int(np.argmax(inr))
    followed = np.unwrap(np.asarray(gaps, dtype=float)[k0:], period=float(lap_length))
    later = followed[1:] > length
    return k0, (k0 + 1 + int(np.argmax(later))) if later.any() else None, followed


@dataclass(frozen=True)
class OvertakeOutcome:
    """What the definitions say of one opponent in one race (times [s], NaN when undefined)."""

    start: float
    """Time of the first step in range."""
    end: float
    """Time of the first later step the ego is ahead (its rear ahead of the opponent's front)."""
    passed: bool
    """Overtaken at the finish line (ended by then and still behind); with no finish line
    given, True as soon as the overtake ended."""
    behind_s: float
    """Longest run [s] in range and not ahead (a deadlock when above
    :data:`racepaper.params.DEADLOCK_S`)."""

    @property
    def time(self) -> float:
        """Overtaking time, end minus start [s] (NaN if it did not end)."""
        return self.end - self.start if np.isfinite(self.start) and np.isfinite(self.end) \
            else float("nan")


def _in_range(track, s_ego, vx_ego, s_opp, vx_opp, params):
    from .planning.geometry import in_overtaking_range
    return in_overtaking_range(s_ego, vx_ego, s_opp, vx_opp, track, params)


def overtakes(t, s_ego, vx_ego, s_opp, vx_opp, track, length: float,
              params: PlannerParams | None = None, finish: int | None = None
              ) -> list[OvertakeOutcome]:
    """Apply the definitions of this module to one race, every opponent.

    Parameters
    ----------
    t : array_like, shape (K,)
        Step times [s].
    s_ego, vx_ego : array_like, shape (K,)
        The ego's arc length (cumulative or wrapped) and speed at each step.
    s_opp : array_like, shape (K, n)
        Each opponent's arc length at each step.
    vx_opp : array_like, shape (n,) or (K, n)
        Each opponent's speed [m/s]: constant, or at each step (an opponent that reacts).
    track : racepaper.track.Track
        The track (its lap length makes the circle).
    length : float
        Car length l [m].
    params : PlannerParams, optional
        The overtaking range's tuning (eq. (5)).
    finish : int, optional
        Index of the finish-line step (the first with the lap complete); None: no finish
        line (Table II), ``passed`` means the overtake ended.

    Returns
    -------
    list of OvertakeOutcome
        One per opponent.
    """
    t = np.asarray(t, dtype=float)
    s_ego = np.asarray(s_ego, dtype=float)
    vx_ego = np.asarray(vx_ego, dtype=float)
    s_opp = np.asarray(s_opp, dtype=float).reshape(len(t), -1)
    vx_opp = np.asarray(vx_opp, dtype=float)
    vx_opp = vx_opp.reshape(len(t), -1).T if vx_opp.ndim == 2 else vx_opp.reshape(-1)
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.1
    out = []
    for i in range(s_opp.shape[1]):
        inr = _in_range(track, s_ego, vx_ego, s_opp[:, i], vx_opp[i], params)
        g = gap(track, s_ego, s_opp[:, i])
        k0, k1, followed = window(inr, g, length, track.lap_length)
        if finish is None:
            passed = k1 is not None
        else:
            passed = k1 is not None and k1 <= finish and bool(followed[finish - k0] > length)
        behind = inr & ~(g > length)
        run = best = 0
        for b in behind:
            run = run + 1 if b else 0
            best = max(best, run)
        out.append(OvertakeOutcome(start=float(t[k0]) if k0 is not None else np.nan,
                                   end=float(t[k1]) if k1 is not None else np.nan,
                                   passed=bool(passed), behind_s=best * dt))
    return out


class OvertakeMonitor:
    """The definitions applied step by step during a race (Table II's stop rule).

    Parameters
    ----------
    opponents : sequence of racepaper.sim.Opponent
        The opponents.
    track : racepaper.track.Track
        The track.
    length : float
        Car length l [m].
    params : PlannerParams, optional
        The overtaking range's tuning.
    """

    def __init__(self, opponents, track, length: float, params: PlannerParams | None = None):
        self.opponents = list(opponents)
        self.track = track
        self.length = float(length)
        self.params = params
        self._inr: list[np.ndarray] = []
        self._gap: list[np.ndarray] = []

    def update(self, t: float, x) -> bool:
        """Record the step at time ``t`` with ego state ``x``; True when every overtake ended."""
        s_o = np.array([o.s_at(t) for o in self.opponents], dtype=float)
        v_o = np.array([o.vx for o in self.opponents], dtype=float)
        self._inr.append(np.asarray(_in_range(self.track, x[4], x[0], s_o, v_o, self.params)))
        self._gap.append(gap(self.track, x[4], s_o))
        inr, g = np.array(self._inr), np.array(self._gap)
        L = self.track.lap_length
        return all(window(inr[:, i], g[:, i], self.length, L)[1] is not None
                   for i in range(len(self.opponents)))


class UnobstructedEgo:
    """The minimum-lap-time trajectory driven lap after lap from the start line (a flying lap).

    Parameters
    ----------
    ocp : pandas.DataFrame
        The OCP's lap (``data/<track>/ocp.csv``, :func:`racepaper.ocp.min_lap_time`): columns
        ``s`` (0 to L) and ``t`` (0 to the lap time) and ``vx``.
    lap_length : float
        L [m].
    """

    def __init__(self, ocp: pd.DataFrame, lap_length: float):
        for col in ("s", "t", "vx"):
            if col not in ocp.columns:
                raise ValueError(f"the OCP trajectory has no column {col!r}")
        self._t = ocp["t"].to_numpy(float)
        self._s = ocp["s"].to_numpy(float)
        self._v = ocp["vx"].to_numpy(float)
        if len(self._t) < 2 or not np.all(np.diff(self._t) > 0):
            raise ValueError("the OCP trajectory's t must increase from 0 to the lap time")
        self.L = float(lap_length)
        self.lap_time = float(self._t[-1] - self._t[0])

    def _split(self, t):
        t = np.asarray(t, dtype=float)
        laps = np.floor(t / self.lap_time)
        return laps, t - laps * self.lap_time

    def s_at(self, t):
        """Cumulative arc length at time(s) ``t`` [m]."""
        laps, tl = self._split(t)
        return laps * self.L + np.interp(tl, self._t, self._s)

    def vx_at(self, t):
        """Speed at time(s) ``t`` [m/s]."""
        _, tl = self._split(t)
        return np.interp(tl, self._t, self._v)


def bound_outcome(ego: UnobstructedEgo, opponents, track, length: float,
                  params: PlannerParams | None = None, stop: str = "lap",
                  t_max: float = 90.0, dt: float = 0.1) -> dict:
    """What the unobstructed ego of :class:`UnobstructedEgo` achieves in one case.

    It drives through the opponents (they are not obstacles to it); the definitions are those
    of :func:`overtakes`, on the same 0.1 s steps as a race.

    Parameters
    ----------
    ego : UnobstructedEgo
        The minimum-lap-time lap.
    opponents : sequence of racepaper.sim.Opponent
        The case's opponents.
    track, length, params
        As :func:`overtakes`.
    stop : {"lap", "overtake"}
        ``"lap"`` (Table III): up to its finish line; ``"overtake"`` (Table II): up to
        ``t_max``.
    t_max : float
        Time limit [s] of ``"overtake"``.
    dt : float
        Step [s].

    Returns
    -------
    dict
        ``success`` (every opponent overtaken at the finish line; for ``"overtake"``: every
        overtake ended) and ``overtake_time_<i>`` per opponent [s] (NaN if it did not end).
    """
    if stop not in ("lap", "overtake"):
        raise ValueError(f"stop must be 'lap' or 'overtake', got {stop!r}")
    t_end = ego.lap_time + 2 * dt if stop == "lap" else float(t_max)
    t = np.arange(int(np.ceil(t_end / dt - 1e-9)) + 1) * dt
    s = ego.s_at(t)
    finish = None
    if stop == "lap":
        finish = int(np.argmax(s >= ego.L - 1e-9))
        t, s = t[:finish + 1], s[:finish + 1]
    s_o = np.array([[o.s_at(tk) for o in opponents] for tk in t]).reshape(len(t), -1)
    v_o = np.array([o.vx for o in opponents], dtype=float)
    res = overtakes(t, s, ego.vx_at(t), s_o, v_o, track, length, params, finish=finish)
    out = {"success": bool(all(r.passed for r in res))}
    for i, r in enumerate(res):
        out[f"overtake_time_{i}"] = r.time
    return out
