"""Scenarios and closed-loop races on them (the paper's Sec. IV), seeded and reproducible.

A :class:`Scenario` is a set of constant-speed opponents placed ahead of the ego.  The ego
starts at the track's origin (``s = 0``) on the time-optimal lap of the offline data, with
that lap's state there (a flying start: the LMPC's safe set is the racing laps), and races
one lap with :class:`racepaper.strategy.RacingStrategy`.

Definitions used in every result:

* an overtake of opponent ``i`` *starts* at the first step the opponent is in the overtaking
  range (eq. (5)) and *ends* at the first step the ego's rear is ahead of the opponent's
  front, ``s_ego - l/2 > s_i + l/2`` (cumulative ``s``);
* a race is *complete* when the ego crosses the finish line once without error;
* it is *safe* when the oriented-rectangle check finds no collision and the footprint never
  leaves the track;
* it *succeeds* when it is complete and safe and every opponent has been overtaken by the end
  of the lap.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .sim import Opponent, Simulator, run_closed_loop

__all__ = ["Scenario", "sample_scenario", "safety_scenarios", "run_scenario", "race_metrics"]


@dataclass(frozen=True)
class Scenario:
    """Opponents placed ahead of an ego that starts at ``s = 0``."""

    seed: int
    """Seed of the case (the scenario draw and the race's noise come from it)."""
    opponents: tuple[Opponent, ...]
    """The opponents (``s0`` relative to the ego's start)."""
    label: str = ""
    """Free text (e.g. the campaign cell)."""

    @property
    def n_opponents(self) -> int:
        """Number of opponents."""
        return len(self.opponents)


def sample_scenario(rng: np.random.Generator, n_opponents: int, speed=(0.2, 1.4),
                    start=(5.0, 15.0), ey=(-0.7, 0.7), length: float = 0.4,
                    width: float = 0.2, seed: int = 0, label: str = "",
                    max_tries: int = 1000, lap_length: float | None = None,
                    clear_ahead: float = 5.0, clear_behind: float = 1.0) -> Scenario:
    """Draw ``n_opponents`` opponents: start ``U(start)`` ahead, ``e_y ~ U(ey)``, speed ``U(speed)``.

    No two opponents overlap at the start: their footprints (plus 0.1 m) are disjoint, i.e.
    ``|ds| >= length + 0.1`` or ``|de_y| >= width + 0.1``.  With ``lap_length``, a start that
    wraps around the lap to less than ``clear_ahead`` ahead of the ego's start, or less than
    ``clear_behind`` behind it, is drawn again: Table II's 10-30 m on the 19.23 m ``l_shape``
    would otherwise put a car right in front of an ego that starts at racing speed (measured:
    8 of 400 cases collided within the first second, all with starts of 18.9-20.5 m).

    Raises
    ------
    ValueError
        For an empty or inverted range, a negative count, or when ``max_tries`` draws fail.
    """
    if int(n_opponents) < 0:
        raise ValueError(f"n_opponents must be >= 0, got {n_opponents}")
    for name, (lo, hi) in (("speed", speed), ("start", start), ("ey", ey)):
        if not lo <= hi:
            raise ValueError(f"{name} range {lo}..{hi} is inverted")
    if speed[0] < 0:
        raise ValueError(f"speed range {speed} must be non-negative")
    for _ in range(max_tries):
        s0 = rng.uniform(*start, size=n_opponents)
        e = rng.uniform(*ey, size=n_opponents)
        v = rng.uniform(*speed, size=n_opponents)
        ok = True
        if lap_length is not None:
            w = np.mod(s0, float(lap_length))
            ok = bool(np.all((w >= clear_ahead) & (w <= float(lap_length) - clear_behind)))
        for i in range(n_opponents):
            for j in range(i):
                if abs(s0[i] - s0[j]) < length + 0.1 and abs(e[i] - e[j]) < width + 0.1:
                    ok = False
        if ok:
            opp = tuple(Opponent(float(a), float(b), float(c)) for a, b, c in zip(s0, e, v))
            return Scenario(seed=int(seed), opponents=opp, label=label)
    raise ValueError(f"could not place {n_opponents} non-overlapping opponents in {max_tries} draws")


def safety_scenarios(n_per_count: int = 10, counts=(1, 2, 3), seed: int = 2022, speed=(0.2, 1.4),
                     start=(5.0, 15.0)) -> list[Scenario]:
    """The fixed safety set: ``n_per_count`` scenarios for each number of opponents.

    Scenario ``i`` with ``n`` opponents is drawn from ``numpy.random.default_rng([seed, n, i])``
    and gets the seed ``1000 n + i``, so a case depends on nothing else and the set with
    ``n_per_count = 2`` (``make test``) is the first two of each count of the full set
    (``n_per_count = 10``, ``make bench``).
    """
    if int(n_per_count) < 0:
        raise ValueError(f"n_per_count must be >= 0, got {n_per_count}")
    out = []
    for n in counts:
        for i in range(int(n_per_count)):
            rng = np.random.default_rng([seed, int(n), i])
            out.append(sample_scenario(rng, int(n), speed, start, seed=1000 * int(n) + i,
                                       label=f"n={n}"))
    return out


def race_metrics(res, scenario: Scenario, track, length: float = 0.4, racer=None,
                 planner_params=None, dt: float = 0.1) -> dict:
    """Outcome of one race, one flat dict (see the module docstring for the definitions).

    Keys: ``seed, label, n_opponents, status, message, complete, collisions, departures,
    failures`` (ego steps whose solver failed), ``lap_time`` (first lap, NaN if none),
    ``overtaken``, ``all_overtaken``, ``success``, ``overtake_time_<i>`` (per opponent: end
    minus start of its overtake [s], NaN if it did not end), ``overtake_start_<i>``,
    ``overtake_end_<i>``, ``pass_times`` (the list of the ends), ``overtake_time_max``, ``min_distance`` (smallest centre distance to
    any opponent [m]), ``deadlock`` (the ego stayed behind an opponent in range for more than
    10 s), ``mode_switches``, ``overtake_steps``, ``follow_steps``, the solve-time statistics
    ``planner_ms_{mean,median,max}``, ``controller_ms_{mean,median,max}`` (the MPC-CBF),
    ``lmpc_ms_median``, ``steps`` (per overtaking step: ``[opponents in range, planner_ms,
controller_ms]``), and with ``racer`` its failure and fallback counters by solver.
    """
    from .planning.geometry import in_overtaking_range

    ego_all = res.ego
    ego = ego_all[~ego_all["mode"].isin(["done", "timeout"])] if len(ego_all) > 1 else ego_all
    t = ego["t"].to_numpy()
    s = ego["s"].to_numpy()
    vx = ego["vx"].to_numpy()
    final = ego_all.iloc[-1]

    def stat(col, mask, fn):
        v = ego.loc[mask, col].to_numpy(float)
        v = v[np.isfinite(v)]
        return float(fn(v)) if v.size else np.nan

    ot = ego["mode"].isin(["overtake", "follow"]).to_numpy()
    out = {"seed": scenario.seed, "label": scenario.label, "n_opponents": scenario.n_opponents,
           "status": res.status, "message": res.message,
           "complete": res.status == "ok", "collisions": res.n_collisions,
           "departures": res.n_departures, "failures": res.n_failures,
           "lap_time": float(res.laps["lap_time"].iloc[0]) if len(res.laps) else np.nan,
           "overtake_steps": int((ego["mode"] == "overtake").sum()),
           "follow_steps": int((ego["mode"] == "follow").sum())}
    for name, fn in (("mean", np.mean), ("median", np.median), ("max", np.max)):
        out[f"planner_ms_{name}"] = stat("planner_ms", ot, fn)
        out[f"controller_ms_{name}"] = stat("controller_ms", ot, fn)
    out["lmpc_ms_median"] = stat("controller_ms", (ego["mode"] == "lmpc").to_numpy(), np.median)
    # per opponent: overtake start (first step in range), end (ego's rear ahead of its front)
    overtaken, durations, dead = [], [], False
    n_in_range = np.zeros(len(t), dtype=int)
    dmin = np.inf
    log = res.log
    exy = ego[["X", "Y"]].to_numpy()
    for i, o in enumerate(scenario.opponents):
        so = o.s_at(t)
        inr = np.array([bool(in_overtaking_range(s[k], vx[k], so[k], o.vx, track,
                                                 planner_params)[0]) for k in range(len(t))])
        n_in_range += inr
        ahead = s - length / 2 > so + length / 2
        passed = bool(final["s"] - length / 2 > o.s_at(final["t"]) + length / 2)
        overtaken.append(passed)
        k0 = int(np.argmax(inr)) if inr.any() else None
        k1 = int(np.argmax(ahead)) if ahead.any() else None
        start = float(t[k0]) if k0 is not None else np.nan
        end = float(t[k1]) if k1 is not None else (float(final["t"]) if passed else np.nan)
        out[f"overtake_start_{i}"] = start
        out[f"overtake_end_{i}"] = end
        dur = end - start if np.isfinite(start) and np.isfinite(end) and end >= start else np.nan
        out[f"overtake_time_{i}"] = dur
        durations.append(dur)
        # deadlock: behind and in range for more than 10 s in a row
        behind = inr & ~ahead
        run = best = 0
        for b in behind:
            run = run + 1 if b else 0
            best = max(best, run)
        dead |= best * dt > 10.0
        oxy = log.loc[log["vehicle"] == f"opp{i}", ["X", "Y"]].to_numpy()[:len(exy)]
        if len(oxy):
            dmin = min(dmin, float(np.min(np.hypot(*(exy[:len(oxy)] - oxy).T))))
    # per-step solve times of the overtaking steps, with the opponents in range at each
    pm = ego["planner_ms"].to_numpy(float)
    cm = ego["controller_ms"].to_numpy(float)
    out["steps"] = [[int(n_in_range[k]), float(pm[k]), float(cm[k])] for k in np.flatnonzero(ot)]
    out["overtaken"] = int(sum(overtaken))
    out["all_overtaken"] = bool(all(overtaken))
    out["pass_times"] = [out[f"overtake_end_{i}"] for i in range(len(scenario.opponents))]
    out["overtake_time_max"] = float(np.max(durations)) if durations and np.all(np.isfinite(durations)) else np.nan
    out["min_distance"] = dmin if np.isfinite(dmin) else np.nan
    out["deadlock"] = bool(dead)
    out["success"] = bool(out["complete"] and out["collisions"] == 0 and out["departures"] == 0
                          and out["all_overtaken"])
    if racer is not None:
        c = racer.controller
        out.update({
            "mode_switches": int(racer.n_mode_switches),
            "lmpc_failures": int(racer.lmpc.n_failures),
            "lmpc_fallback_shifted": int(racer.lmpc.fallback.counts["shifted"]),
            "lmpc_fallback_brake": int(racer.lmpc.fallback.counts["brake"]),
            "planner_region_failures": int(racer.planner.n_failed_solves),
            "planner_no_candidate": int(racer.planner.n_no_candidate),
            "planner_fallback_steps": int(racer.n_planner_failures),
            "cbf_failures": int(c.n_failures),
            "cbf_barrier_relaxed": int(c.n_relaxed),
            "cbf_fallback_shifted": int(c.fallback.counts["shifted"]),
            "cbf_fallback_brake": int(c.fallback.counts["brake"]),
        })
    return out


def flying_start(data) -> np.ndarray:
    """The ego's initial state: the stored time-optimal lap's state at the origin, ``s = 0``."""
    from .params import STATE_NAMES
    to = data.time_optimal.sort_values("s")
    x0 = to.iloc[0][list(STATE_NAMES)].to_numpy(float)
    x0[4] = 0.0
    return x0


def run_scenario(racer, scenario: Scenario, data, config=None, t_max: float = 60.0,
                 case: int = 0, model=None, stop: str = "lap"):
    """Race ``scenario`` with ``racer`` (a :class:`RacingStrategy`) from the origin.

    ``stop="lap"``: one lap (Table III); ``stop="overtake"``: until every opponent has been
    overtaken plus one second, or ``t_max`` (Table II).  The noise comes from
    ``numpy.random.default_rng([scenario.seed, 1])``.  Returns ``(ClosedLoopResult, metrics)``.
    """
    if stop not in ("lap", "overtake"):
        raise ValueError(f"stop must be 'lap' or 'overtake', got {stop!r}")
    track = racer.track
    sim = Simulator(track, config, rng=np.random.default_rng([scenario.seed, 1]), model=model)
    length = config.vehicle.length if config else 0.4
    stop_fn, n_laps = None, 1
    if stop == "overtake":
        n_laps = 10 ** 6
        passed_at = [None]

        def stop_fn(t, x):
            done = all(x[4] - length / 2 > o.s_at(t) + length / 2 for o in scenario.opponents)
            if done and passed_at[0] is None:
                passed_at[0] = t
            return passed_at[0] is not None and t >= passed_at[0] + 1.0

    res = run_closed_loop(sim, racer, flying_start(data), scenario.opponents, n_laps=n_laps,
                          t_max=t_max, case=case, stop=stop_fn)
    return res, race_metrics(res, scenario, track, length, racer=racer,
                             planner_params=racer.planner.params, dt=sim.dt)
