"""The selection's lookahead (:attr:`PlannerParams.lookahead_horizon`): how far along ``s``
a candidate's side of the cars takes the ego beyond the planner's horizon.

The region QPs see ``N_p dt`` = 1.2 s ahead, and eq. (6) compares the candidates by their
progress ``s_N - s_0`` at its end.  Which side of a car pays is often decided later than
that: on ``l_shape`` a car met in the right arc before the long left arc (``s`` 7.75-12.25 m,
radius 1.43 m) is passed in that arc, where a line at ``e_y = +0.5`` (inside) is 0.65 times
and one at ``-0.5`` (outside) 1.35 times as long as the centre line.  Within 1.2 s the
outside pass, on the right arc's inside, looks the better one; it is the slower (measured:
development seed 7, hard cell case 48, the pass on the outside of the left arc took 0.7 s
longer than the time-optimal lap around the same cars, which passes on the inside).

:class:`Lookahead` rolls a candidate forward from the last state of its plan to the
lookahead horizon on a coarse model of the ego following the time-optimal lap, keeping the
candidate's side of every car it comes alongside, and returns the ``s`` reached; the
selection's progress term is taken there (:meth:`TrajectoryPlanner.plan`).  The model, at
each step of ``lookahead_dt``:

* every car moves along its lane at its speed (the planner's constant-speed prediction);
* the speed rises by ``a_max dt`` up to the time-optimal lap's speed at ``s`` scaled to the
  radius of the ego's line, ``v_T(s) sqrt((1 - kappa e_y) / (1 - kappa e_y,T))`` (the lap's
  lateral acceleration on a line of another radius), and ``s`` advances by
  ``v cos(e_psi,T) dt / (1 - kappa e_y)`` (the lap's heading error);
* ``e_y`` moves towards the time-optimal ``e_y,T(s)`` by at most ``lookahead_lateral_rate
  dt``, held on the candidate's side of each car the ego overlaps longitudinally
  (``|s - s_i| < l + epsilon``): ``e_y <= e_y,i - d - epsilon`` for a car above the
  region, ``>= e_y,i + d + epsilon`` for one below (eq. (7)'s separation); towards that
  side already before, from when the lateral rate leaves no later start (the time to
  the overlap at the closing speed); a car ahead beyond the range (no region side) is
  passed on the side nearer the target, chosen then;
* where the ego cannot be on its side of a car by the time it overlaps it (the bounds
  leave no room, or the lateral rate did not reach them), it stays behind that car, at
  its speed.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Lookahead"]

#: Grid step [m] of the time-optimal lap's tables the rollout reads.
GRID_DS = 0.02


class Lookahead:
    """The rollout of :mod:`racepaper.planning.lookahead` for one track and time-optimal lap.

    Parameters
    ----------
    track : racepaper.track.Track
        The track (its curvature).
    time_optimal : racepaper.planning.reference.TimeOptimalTrajectory
        The lap the ego follows (its ``e_y`` and speed).
    horizon : float
        Time [s] the rollout ends at, from the start of the plan.
    dt : float
        Rollout step [s].
    lateral_rate : float
        Largest lateral speed ``|d e_y / dt|`` [m/s].
    a_max : float
        Largest acceleration [m/s^2].
    ey_limit : float
        Lateral bound [m] of the ego's centre.
    """

    def __init__(self, track, time_optimal, horizon: float, dt: float, lateral_rate: float,
                 a_max: float, ey_limit: float):
        for name, v in (("horizon", horizon), ("dt", dt), ("lateral_rate", lateral_rate),
                        ("a_max", a_max), ("ey_limit", ey_limit)):
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"Lookahead: {name} must be finite and > 0, got {v!r}")
        self.horizon, self.dt = float(horizon), float(dt)
        self.rate, self.a_max, self.ey_limit = float(lateral_rate), float(a_max), float(ey_limit)
        self.L = float(track.lap_length)
        n = int(math.ceil(self.L / GRID_DS)) + 1
        s = np.arange(n) * GRID_DS
        sw = np.mod(s, self.L)
        # plain lists: a Python float from a list is several times faster than from an array
        self._ey = np.asarray(time_optimal.ey_at(sw), dtype=float).tolist()
        self._v = np.asarray(time_optimal.vx_at(sw), dtype=float).tolist()
        self._kap = np.asarray(track.curvature(sw), dtype=float).tolist()
        self._cos = np.cos(np.asarray(time_optimal.epsi_at(sw), dtype=float)).tolist()
        self._n = n

    def _at(self, s: float) -> int:
        return min(int((s % self.L) / GRID_DS), self._n - 1)

    def progress(self, t0: float, s: float, ey: float, v: float, cars, sides, lon: float,
                 sep: float) -> float:
        """The ``s`` reached at :attr:`horizon` [m, cumulative].

        Parameters
        ----------
        t0 : float
            Time of the start state from now [s] (the plan's end, ``N_p dt``).
        s, ey, v : float
            The start state: arc length (cumulative), lateral offset, speed.
        cars : sequence of (s, e_y, v_x)
            The cars now (``s`` cumulative, next to the ego's).
        sides : list of int
            The ego's side of each car: +1 above it, -1 below, 0 either (decided when the
            ego nears it).  Changed in place for the 0 entries decided.
        lon, sep : float
            Longitudinal overlap distance ``l + epsilon`` and lateral separation
            ``d + epsilon`` [m].
        """
        # the loop is the planner's hottest Python: min(a, b) and max(a, b) are written out
        # as the builtins compute them (``b if b < a else a``, ``b if b > a else a``: the same
        # value, NaN and signed zeros included) and the constants hoisted
        dt, rate, lim = self.dt, self.rate * self.dt, self.ey_limit
        eyT, vT, kap, cos, at = self._ey, self._v, self._kap, self._cos, self._at
        L, inv, last = self.L, 1.0 / GRID_DS, self._n - 1
        a_dt, full_rate = self.a_max * dt, self.rate
        t_far = 2.0 * lim / full_rate            # later than this, a car ahead does not count
        t_end = self.horizon - 1e-9
        sqrt, inf = math.sqrt, math.inf
        cars = [(float(c[0]), float(c[1]), float(c[2])) for c in cars]
        t = float(t0)
        s, ey, v = float(s), float(ey), float(v)
        while t < t_end:
            t += dt
            i0 = int((s % L) * inv)                     # at(s), inlined
            if last < i0:
                i0 = last
            k0 = kap[i0]
            f = (1.0 - k0 * ey) / (1.0 - k0 * eyT[i0])
            if 0.25 > f:                                # min(max(f, 0.25), 4.0)
                f = 0.25
            if 4.0 < f:
                f = 4.0
            v_new = v + a_dt
            v_cap = vT[i0] * sqrt(f)
            if v_cap < v_new:
                v_new = v_cap
            den = 1.0 - k0 * ey
            if 0.2 > den:
                den = 0.2
            s_new = s + dt * v_new * cos[i0] / den
            lo, hi = -lim, lim
            blocked = None                    # (s behind the car, its speed, its gap)
            for j, (sj, eyj, vj) in enumerate(cars):
                gap = sj + vj * t - s_new     # the car's centre ahead of the ego's
                alongside = abs(gap) < lon
                if not alongside:
                    # ahead: on its side in time, moving across at the lateral rate (from
                    # as late as the rate allows); behind or far: free
                    closing = v_new - vj
                    if gap < 0.0 or closing <= 0.0:
                        continue
                    t_in = (gap - lon) / closing
                    if t_in > t_far:
                        continue
                if sides[j] == 0:             # beyond the range: the side nearer the target
                    tgt = eyT[at(s_new + gap)]
                    up, dn = eyj + sep <= lim, eyj - sep >= -lim
                    sides[j] = 1 if up and (not dn or abs(max(tgt, eyj + sep) - ey)
                                            <= abs(min(tgt, eyj - sep) - ey)) else -1
                b_lo, b_hi = (eyj + sep, lim) if sides[j] > 0 else (-lim, eyj - sep)
                room = b_lo <= b_hi
                if room:                      # max(b_lo - ey, ey - b_hi, 0.0)
                    away = b_lo - ey
                    if ey - b_hi > away:
                        away = ey - b_hi
                    if 0.0 > away:
                        away = 0.0
                else:
                    away = inf
                if alongside and gap > 0.0 and away > rate + 1e-12:
                    # no room beside it, or not on its side in time: stay behind it
                    if blocked is None or gap < blocked[2]:
                        blocked = (s_new + gap - lon, vj, gap)
                    continue
                # no side to keep, or time enough to get there later (two steps spare)
                if not room or (not alongside and away < full_rate * (t_in - 2.0 * dt)):
                    continue
                if b_lo > lo:                 # lo, hi = max(lo, b_lo), min(hi, b_hi)
                    lo = b_lo
                if b_hi < hi:
                    hi = b_hi
            if blocked is not None:
                s_b = blocked[0]              # max(min(s_new, s_b), s)
                if s_b < s_new:
                    s_new = s_b
                if s > s_new:
                    s_new = s
                if blocked[1] < v_new:
                    v_new = blocked[1]
            i1 = int((s_new % L) * inv)
            target = eyT[last if last < i1 else i1]
            if lo <= hi:                      # min(max(target, lo), hi)
                if lo > target:
                    target = lo
                if hi < target:
                    target = hi
            d_ey = target - ey                # min(max(target - ey, -rate), rate)
            if -rate > d_ey:
                d_ey = -rate
            if rate < d_ey:
                d_ey = rate
            ey += d_ey
            s, v = s_new, v_new
        return s
