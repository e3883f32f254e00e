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
                    max_tries: int = 1000) -> Scenario:
    """Draw ``n_opponents`` opponents: start ``U(start)`` ahead, ``e_y ~ U(ey)``, speed ``U(speed)``.

    No two opponents overlap at the start: their footprints (plus 0.1 m) are disjoint, i.e.
    ``|ds| >= length + 0.1`` or ``|de_y| >= width + 0.1``.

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


def race_metrics(res, scenario: Scenario, track, length: float = 0.4) -> dict:
    """Outcome of one race (see the module docstring for the definitions)."""
    ego = res.ego
    ego = ego[~ego["mode"].isin(["done", "timeout"])] if len(ego) > 1 else ego
    t = ego["t"].to_numpy()
    s = ego["s"].to_numpy()
    final = res.ego.iloc[-1]
    out = {"seed": scenario.seed, "label": scenario.label, "n_opponents": scenario.n_opponents,
           "status": res.status, "message": res.message,
           "complete": res.status == "ok", "collisions": res.n_collisions,
           "departures": res.n_departures, "failures": res.n_failures,
           "lap_time": float(res.laps["lap_time"].iloc[0]) if len(res.laps) else np.nan,
           "planner_ms_median": float(np.nanmedian(ego["planner_ms"])) if ego["planner_ms"].notna().any() else np.nan,
           "controller_ms_median": float(np.nanmedian(ego["controller_ms"])) if ego["controller_ms"].notna().any() else np.nan,
           "overtake_steps": int((ego["mode"] == "overtake").sum())}
    overtaken = []
    times = []
    for i, o in enumerate(scenario.opponents):
        so = o.s_at(t)
        ahead = s - length / 2 > so + length / 2
        passed = bool(final["s"] - length / 2 > o.s_at(final["t"]) + length / 2)
        overtaken.append(passed)
        # start: first step in range; the strategy's in-range set is in the log's mode column
        # only as a whole, so recompute eq. (5) here is avoided: use the first step within
        # the forward range of the planner's tuning via the opponents' distance
        times.append(float(t[np.argmax(ahead)]) if ahead.any() else np.nan)
    out["overtaken"] = int(sum(overtaken))
    out["all_overtaken"] = bool(all(overtaken))
    out["success"] = bool(out["complete"] and out["collisions"] == 0 and out["departures"] == 0
                          and out["all_overtaken"])
    out["pass_times"] = times
    return out


def run_scenario(racer, scenario: Scenario, data, config=None, t_max: float = 60.0,
                 case: int = 0, model=None):
    """Race one lap of ``scenario`` with ``racer`` (a :class:`RacingStrategy`).

    The noise comes from ``numpy.random.default_rng(scenario.seed)``.  Returns
    ``(ClosedLoopResult, metrics dict)``.
    """
    from .params import STATE_NAMES
    track = racer.track
    sim = Simulator(track, config, rng=np.random.default_rng([scenario.seed, 1]), model=model)
    to = data.time_optimal.sort_values("s")
    x0 = to.iloc[0][list(STATE_NAMES)].to_numpy(float)
    x0[4] = 0.0
    res = run_closed_loop(sim, racer, x0, scenario.opponents, n_laps=1, t_max=t_max, case=case)
    return res, race_metrics(res, scenario, track, (config.vehicle.length if config else 0.4))
