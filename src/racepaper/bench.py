"""Timing benchmarks of the project's hot paths: ``python -m racepaper.bench``.

Usage::

    python -m racepaper.bench [--profile full|smoke] [--out build/bench.json] [--only NAME]...

Every benchmark is a function in :data:`BENCHMARKS` (name -> callable). It takes the profile
name (``"full"`` or ``"smoke"``, which sets how many repetitions it makes) and returns the wall
times of the timed calls in **seconds**, warm-up excluded.  The command prints, per benchmark,
the number of repetitions, the median and the 90th percentile in milliseconds next to its target
in :data:`TARGETS_MS` (targets are reported, never asserted: the exit status is 0 whatever the
numbers), and writes a JSON file::

    {
      "sim_period_ms": <median>, "mpc_tracking_ms": <median>,        # one key per benchmark
      "benchmarks": {NAME: {"median_ms", "p90_ms", "mean_ms", "min_ms", "max_ms",
                            "n", "target_ms", "within_target", "description"}},
      "profile": ..., "timestamp": <ISO 8601, UTC>, "machine": {...}, "wall_time_s": ...
    }

To add a benchmark, write ``def bench_x(profile: str) -> list[float]`` (use :func:`reps` for
the per-profile counts), then register it in :data:`BENCHMARKS`, :data:`TARGETS_MS` and
:data:`DESCRIPTIONS`.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import gc
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

__all__ = ["BENCHMARKS", "TARGETS_MS", "DESCRIPTIONS", "PROFILES", "REPS", "reps",
           "bench_sim_period", "bench_mpc_tracking", "bench_lmpc", "bench_safety_set", "bench_cluster_set",
           "bench_planner_n1", "bench_planner_n2", "bench_planner_n3", "bench_planner_n1_osqp",
           "bench_planner_n3_osqp", "bench_planner_n1_all_regions", "bench_planner_n3_all_regions",
           "bench_planner_n1_threads", "bench_planner_n3_threads",
           "bench_mpc_cbf_n3",
           "bench_planner_n3_rebuild_ipopt", "bench_race_step",
           "bench_campaign_case", "EXTRAS", "speed_probe", "summarize", "machine_info",
           "run", "main"]

#: Accepted values of ``--profile``.
PROFILES: tuple[str, ...] = ("full", "smoke")

#: Repetition counts per benchmark and profile: ``REPS[name][profile] -> dict``.
REPS: dict[str, dict[str, dict[str, int]]] = {
    # `calls` timed Simulator.step calls after `warmup` untimed ones.
    "sim_period_ms": {"full": {"warmup": 200, "calls": 2000},
                      "smoke": {"warmup": 20, "calls": 200}},
    # `laps` closed-loop MPC laps on l_shape; the first `warmup` solves are not counted.
    "mpc_tracking_ms": {"full": {"warmup": 10, "laps": 3},
                        "smoke": {"warmup": 5, "laps": 1}},
    # `laps` LMPC laps after the two tracking laps on l_shape; every LMPC solve is timed.
    "lmpc_ms": {"full": {"warmup": 5, "laps": 4}, "smoke": {"warmup": 5, "laps": 1}},
    # the safety set: `per_count` seeded scenarios for each of 1, 2, 3 opponents on l_shape;
    # its overtaking steps are replayed by the planner benchmarks
    "safety_set": {"full": {"per_count": 10}, "smoke": {"per_count": 2}},
    # the cluster set: `per_count` seeded races with three opponents starting 5-8 m ahead
    # (scenario seed `seed`); its planner steps are replayed too
    "cluster_set": {"full": {"per_count": 10, "seed": 2023},
                    "smoke": {"per_count": 2, "seed": 2023}},
    # planner steps with each problem rebuilt and solved by IPOPT: the first `steps` of
    # the recorded 3-opponent steps (every one is also timed the built-once way)
    "planner_ms_n3_rebuild_ipopt": {"full": {"steps": 30}, "smoke": {"steps": 3}},
    # the planner benchmarks replay the recorded steps `repeat` times, interleaving the steps
    # with 1, 2 and 3 opponents in range (reset before each)
    "planner_replay": {"full": {"repeat": 5}, "smoke": {"repeat": 1}},
    # the first `per_cell` Table III cases of each of the 12 cells on the paper's track, of
    # which the first `cases` (in the campaign's order) are timed
    "campaign_case_s": {"full": {"per_cell": 3, "cases": 36},
                        "smoke": {"per_cell": 1, "cases": 3}},
}

#: Results of the benchmarks that are not timings (the safety set's outcome), by name.
EXTRAS: dict[str, dict] = {}

_SEED = 0
_TRACK = "l_shape"
_V_TARGET = 0.8


def reps(name: str, profile: str) -> dict[str, int]:
    """Repetition counts of benchmark ``name`` under ``profile`` (see :data:`REPS`)."""
    if profile not in PROFILES:
        raise ValueError(f"profile {profile!r}: expected one of {PROFILES}")
    return REPS[name][profile]


# --------------------------------------------------------------------------- benchmarks
def bench_sim_period(profile: str = "full") -> list[float]:
    """Wall time of one :meth:`racepaper.sim.Simulator.step` call (0.1 s of simulated time).

    Ego only, process noise on, on ``l_shape``.  The inputs come from a PID tracking the centre
    line at 0.8 m/s, so the states are those of real laps (curvature changes included); the PID
    and the bookkeeping run outside the timed region.

    Parameters
    ----------
    profile : str
        ``"full"`` (2000 timed calls) or ``"smoke"`` (200).

    Returns
    -------
    list of float
        Seconds per call, warm-up calls excluded.
    """
    from .controllers.tracking import PIDController
    from .params import PIDParams
    from .sim import RaceState, Simulator
    from .track import Track

    n = reps("sim_period_ms", profile)
    track = Track.from_name(_TRACK)
    sim = Simulator(track, rng=np.random.default_rng(_SEED))
    pid = PIDController(PIDParams(v_target=_V_TARGET))
    xg = sim.initial_state()
    times: list[float] = []
    step, clock = sim.step, time.perf_counter
    for k in range(n["warmup"] + n["calls"]):
        u = pid.control(RaceState(t=k * sim.dt, x=xg[:6], track=track, dt=sim.dt)).u
        t0 = clock()
        xg = step(xg, u)
        t1 = clock()
        if k >= n["warmup"]:
            times.append(t1 - t0)
    return times


def bench_mpc_tracking(profile: str = "full") -> list[float]:
    """Wall time of :meth:`racepaper.controllers.tracking.TrackingMPC.solve` in closed loop.

    The MPC drives laps on ``l_shape`` at 0.8 m/s with the noise on (through
    :func:`racepaper.sim.run_closed_loop`, so the states, warm starts and curvature previews are
    those of a real lap); every ``solve(x)`` call is timed from outside (QP vector updates, the
    curvature lookup and the OSQP solve, i.e. everything but the controller's bookkeeping).

    Parameters
    ----------
    profile : str
        ``"full"`` (3 laps, about 730 solves) or ``"smoke"`` (1 lap, about 240).

    Returns
    -------
    list of float
        Seconds per solve, the first warm-up solves excluded.

    Raises
    ------
    RuntimeError
        If the laps do not complete: a timing of a broken run would mean nothing.
    """
    from .controllers.tracking import TrackingMPC
    from .params import TrackingMPCParams
    from .sim import Simulator, run_closed_loop
    from .track import Track

    n = reps("mpc_tracking_ms", profile)
    track = Track.from_name(_TRACK)
    sim = Simulator(track, rng=np.random.default_rng(_SEED))
    mpc = TrackingMPC(track, TrackingMPCParams(v_target=_V_TARGET))
    times: list[float] = []
    solve, clock = mpc.solve, time.perf_counter

    def timed_solve(x):
        t0 = clock()
        res = solve(x)
        times.append(clock() - t0)
        return res

    mpc.solve = timed_solve  # instance attribute: control() calls self.solve
    res = run_closed_loop(sim, mpc, np.zeros(6), n_laps=n["laps"])
    if res.status != "ok":
        raise RuntimeError(f"MPC benchmark run did not complete: {res.status} {res.message}")
    return times[n["warmup"]:]


def bench_lmpc(profile: str = "full") -> list[float]:
    """Wall time of :meth:`racepaper.controllers.lmpc.LMPC.solve` in closed loop.

    Two tracking laps then LMPC laps on ``l_shape`` with the noise on
    (:func:`racepaper.offline.collect_laps`); each ``solve(x)`` call is timed from outside: the
    LTV linearization along the previous plan, the safe-set selection, the matrix updates and
    the OSQP solve.

    Returns
    -------
    list of float
        Seconds per solve, the first warm-up solves excluded.
    """
    from .controllers import lmpc as lmpc_mod
    from .offline import collect_laps
    from .track import Track

    n = reps("lmpc_ms", profile)
    times: list[float] = []
    clock = time.perf_counter
    orig = lmpc_mod.LMPC.solve

    def timed_solve(self, x):
        t0 = clock()
        res = orig(self, x)
        times.append(clock() - t0)
        return res

    lmpc_mod.LMPC.solve = timed_solve
    try:
        collect_laps(Track.from_name(_TRACK), n["laps"], np.random.default_rng(_SEED),
                     progress=False)
    finally:
        lmpc_mod.LMPC.solve = orig
    return times[n["warmup"]:]


_RACES: dict[str, list] = {}


def _racer():
    """The racer of every recorded race (built once; its planner is the replays' base)."""
    if "racer" not in _RACES:
        from .offline import load_offline
        from .strategy import make_racer
        from .track import Track

        track = Track.from_name(_TRACK)
        data = load_offline(Path(__file__).resolve().parents[2] / "data", _TRACK,
                            require_ocp=True)
        racer = make_racer(track, data)
        racer.record = True
        _RACES["racer"] = (racer, data)
    return _RACES["racer"]


def _record(key: str, scenarios) -> list:
    """Run and record the races of ``scenarios`` once: list of (scenario, metrics, records)."""
    if key in _RACES:
        return _RACES[key]
    from .experiments import run_scenario
    racer, data = _racer()
    out = []
    for j, sc in enumerate(scenarios):
        t0 = time.perf_counter()
        res, m = run_scenario(racer, sc, data, case=j)
        m["wall_s"] = time.perf_counter() - t0
        m["fallbacks"] = int(racer.controller.n_failures)
        m["relaxed"] = int(racer.controller.n_relaxed)
        m["planner_failures"] = int(racer.n_planner_failures)
        m["follow_steps"] = int(racer.n_follow)
        out.append((sc, m, list(racer.records)))
    _RACES[key] = out
    return out


def _horizon() -> float:
    """Scenarios are drawn physically possible over 1.5 minimum lap times of the track."""
    from .campaign import HORIZON_LAPS
    racer, data = _racer()
    return HORIZON_LAPS * data.min_lap_time


def _safety_races(profile: str) -> list:
    """The safety set's races (recorded once per profile)."""
    from .experiments import safety_scenarios
    racer, _ = _racer()
    return _record("safety_" + profile,
                   safety_scenarios(racer.track, _horizon(),
                                    reps("safety_set", profile)["per_count"]))


def _cluster_races(profile: str) -> list:
    """Races with three opponents starting close together (recorded once per profile)."""
    from .experiments import safety_scenarios
    r = reps("cluster_set", profile)
    racer, _ = _racer()
    return _record("cluster_" + profile,
                   safety_scenarios(racer.track, _horizon(), r["per_count"], counts=(3,),
                                    seed=r["seed"], start=(5.0, 8.0)))


def _outcome(races) -> dict:
    """Collisions, departures, overtakes and solver counts of recorded races."""
    ms = [m for _, m, _ in races]
    return {
        "races": len(ms),
        "complete": sum(m["complete"] for m in ms),
        "collision_steps": sum(m["collisions"] for m in ms),
        "races_with_collision": sum(m["collisions"] > 0 for m in ms),
        "departure_steps": sum(m["departures"] for m in ms),
        "races_with_departure": sum(m["departures"] > 0 for m in ms),
        "opponents": sum(m["n_opponents"] for m in ms),
        "overtaken": sum(m["overtaken"] for m in ms),
        "all_overtaken": sum(m["all_overtaken"] for m in ms),
        "controller_fallbacks": sum(m["fallbacks"] for m in ms),
        "barrier_relaxed_steps": sum(m["relaxed"] for m in ms),
        "planner_failures": sum(m["planner_failures"] for m in ms),
        "follow_steps": sum(m["follow_steps"] for m in ms),
    }


def bench_safety_set(profile: str = "full") -> list[float]:
    """Wall time [s] per race of the safety set; its outcome goes to ``EXTRAS["safety_set"]``.

    The set: :func:`racepaper.experiments.safety_scenarios` (1, 2 and 3 opponents, speeds
    0.2-1.4 m/s, starts 5-15 m ahead) on ``l_shape``, one lap each from the origin with the
    stored LMPC data (``make data``).
    """
    races = _safety_races(profile)
    EXTRAS["safety_set"] = _outcome(races)
    return [m["wall_s"] for _, m, _ in races]


def bench_cluster_set(profile: str = "full") -> list[float]:
    """Wall time [s] per race of the cluster set: three opponents starting 5-8 m ahead (so
    that all three are in range together, which the safety set gives in one race only);
    its outcome goes to ``EXTRAS["cluster_set"]`` and its planner steps join the replays."""
    races = _cluster_races(profile)
    EXTRAS["cluster_set"] = _outcome(races)
    return [m["wall_s"] for _, m, _ in races]


def _planner_steps(profile: str, n: int) -> list[dict]:
    """The recorded planner steps with ``n`` opponents in range (safety and cluster sets)."""
    return [r for _, _, recs in _safety_races(profile) + _cluster_races(profile) for r in recs
            if len(r["in_range"]) == n]


_REPLAYS: dict = {}


def _replay_all(profile: str, **changes) -> dict:
    """Re-time the recorded planner steps on a fresh planner (``PlannerParams`` changed by
    ``changes``): ``planner_replay["repeat"]`` rounds, each replaying the steps with 1, 2 and
    3 opponents in range one after another (reset before each), so the rows compared by
    ``ratio_to_n1`` are measured interleaved, under the same machine conditions.  Cached
    per ``(profile, changes)``: ``{n: (times, qps_solved)}``."""
    key = (profile, tuple(sorted(changes.items())))
    if key in _REPLAYS:
        return _REPLAYS[key]
    from dataclasses import replace

    from .planning.trajectory import TrajectoryPlanner
    base = _racer()[0].planner
    pl = TrajectoryPlanner(base.track, base.model, base.time_optimal,
                           replace(base.params, **changes), base.limits, base.vehicle)
    steps = {n: _planner_steps(profile, n) for n in (1, 2, 3)}
    out = {n: ([], []) for n in steps}
    for _ in range(reps("planner_replay", profile)["repeat"]):
        for n, recs in steps.items():
            pl.reset()
            times, solved = out[n]
            for r in recs:
                near = r["opponents"][r["in_range"]]
                t0 = time.perf_counter()
                res = pl.plan(r["x"], near, ids=r["in_range"], u_prev=r["u_prev"],
                              others=r.get("others"))
                times.append(time.perf_counter() - t0)
                solved.append(len(res.candidates) - res.n_skipped)
    pl.close()
    _REPLAYS[key] = out
    return out


def _replay_planner(profile: str, n: int, name: str, **changes) -> list[float]:
    """The replayed planner step times with ``n`` opponents in range (:func:`_replay_all`);
    the mean number of region QPs solved per step goes to ``EXTRAS[name]``."""
    times, solved = _replay_all(profile, **changes)[n]
    if not times:
        raise RuntimeError(f"the recorded races have no planner step with {n} opponents in range")
    solving = [t for t, k in zip(times, solved) if k > 0]
    EXTRAS[name] = {"steps": len(solved), "region_qps_per_step": float(np.mean(solved)),
                    # the steps that solve at least one QP (not every corridor closed)
                    "steps_solving": len(solving),
                    "median_ms_solving": 1e3 * float(np.median(solving)) if solving else np.nan}
    return times


def bench_planner_n1(profile: str = "full") -> list[float]:
    """One planner step (regions, Beziers, n+1 QPs, selection) with 1 opponent in range."""
    return _replay_planner(profile, 1, "planner_ms_n1")


def bench_planner_n2(profile: str = "full") -> list[float]:
    """One planner step with 2 opponents in range (recorded safety-set steps, replayed)."""
    return _replay_planner(profile, 2, "planner_ms_n2")


def bench_planner_n3(profile: str = "full") -> list[float]:
    """One planner step with 3 opponents in range (recorded safety-set steps, replayed)."""
    return _replay_planner(profile, 3, "planner_ms_n3")


def bench_planner_n1_osqp(profile: str = "full") -> list[float]:
    """As ``planner_ms_n1`` with the region QPs solved by OSQP (``qp_solver="osqp"``)."""
    return _replay_planner(profile, 1, "planner_ms_n1_osqp", qp_solver="osqp")


def bench_planner_n3_osqp(profile: str = "full") -> list[float]:
    """As ``planner_ms_n3`` with the region QPs solved by OSQP (``qp_solver="osqp"``)."""
    return _replay_planner(profile, 3, "planner_ms_n3_osqp", qp_solver="osqp")


def bench_planner_n1_all_regions(profile: str = "full") -> list[float]:
    """As ``planner_ms_n1`` with the QPs of closed corridors solved too (both regions)."""
    return _replay_planner(profile, 1, "planner_ms_n1_all_regions", skip_closed=False)


def bench_planner_n3_all_regions(profile: str = "full") -> list[float]:
    """As ``planner_ms_n3`` with the QPs of closed corridors solved too (all 4, one after
    another): what skipping them saves."""
    return _replay_planner(profile, 3, "planner_ms_n3_all_regions", skip_closed=False)


def bench_planner_n1_threads(profile: str = "full") -> list[float]:
    """As ``planner_ms_n1_all_regions`` with the 2 region QPs on a persistent 2-thread pool."""
    return _replay_planner(profile, 1, "planner_ms_n1_threads", skip_closed=False,
                           parallel="threads")


def bench_planner_n3_threads(profile: str = "full") -> list[float]:
    """As ``planner_ms_n3_all_regions`` with the 4 region QPs on a persistent 2-thread pool."""
    return _replay_planner(profile, 3, "planner_ms_n3_threads", skip_closed=False,
                           parallel="threads")


def bench_mpc_cbf_n3(profile: str = "full") -> list[float]:
    """MPC-DCBF solve times in closed loop at the steps with 3 opponents in range."""
    t = [r["controller"].solve_time for r in _planner_steps(profile, 3)]
    if not t:
        raise RuntimeError("the safety set recorded no controller step with 3 opponents in range")
    return t


def bench_planner_n3_rebuild_ipopt(profile: str = "full") -> list[float]:
    """The recorded 3-opponent planner steps, every region problem rebuilt and solved by IPOPT.

    The built-once planner is timed on the same steps in the same run; the ratio of the
    medians goes to ``EXTRAS["planner_ms_n3_rebuild_ipopt"]``.
    """
    from .planning.trajectory import plan_rebuilt_ipopt
    steps = _planner_steps(profile, 3)[: reps("planner_ms_n3_rebuild_ipopt", profile)["steps"]]
    if not steps:
        raise RuntimeError("the safety set recorded no planner step with 3 opponents in range")
    from dataclasses import replace

    from .planning.trajectory import TrajectoryPlanner
    base = _racer()[0].planner
    every = TrajectoryPlanner(base.track, base.model, base.time_optimal,
                              replace(base.params, skip_closed=False), base.limits, base.vehicle)
    rebuilt, once, once_all = [], [], []
    for r in steps:
        near = r["opponents"][r["in_range"]]
        t0 = time.perf_counter()
        plan_rebuilt_ipopt(base, r["x"], near, r["in_range"], r["u_prev"])
        rebuilt.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        base.plan(r["x"], near, ids=r["in_range"], u_prev=r["u_prev"], others=r.get("others"))
        once.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        every.plan(r["x"], near, ids=r["in_range"], u_prev=r["u_prev"], others=r.get("others"))
        once_all.append(time.perf_counter() - t0)
    # the rebuilt planner solves every region: the like-for-like ratio is against `every`
    EXTRAS["planner_ms_n3_rebuild_ipopt"] = {
        "steps": len(steps), "rebuild_ipopt_median_ms": 1e3 * float(np.median(rebuilt)),
        "built_once_median_ms": 1e3 * float(np.median(once)),
        "built_once_all_regions_median_ms": 1e3 * float(np.median(once_all)),
        "ratio": float(np.median(rebuilt) / np.median(once)),
        "ratio_all_regions": float(np.median(rebuilt) / np.median(once_all))}
    return rebuilt


# --------------------------------------------------------------------------- whole races
class _Breakdown:
    """Accumulate the wall time spent in the closed loop's parts while active: the
    simulator's period, the LMPC, the planner and the MPC-CBF (each whole call, timed by
    wrapping the class's method), the rest being strategy logic, logging and metrics."""

    PARTS = {"sim": ("racepaper.sim", "Simulator", "step"),
             "lmpc": ("racepaper.controllers.lmpc", "LMPC", "solve"),
             "planner": ("racepaper.planning.trajectory", "TrajectoryPlanner", "plan"),
             "mpc_cbf": ("racepaper.controllers.mpc_cbf", "MPCCBF", "solve")}

    def __init__(self):
        self.seconds = dict.fromkeys(self.PARTS, 0.0)
        self.calls = dict.fromkeys(self.PARTS, 0)
        self._orig = {}

    def __enter__(self):
        import importlib
        clock = time.perf_counter
        for part, (mod, cls, meth) in self.PARTS.items():
            klass = getattr(importlib.import_module(mod), cls)
            orig = getattr(klass, meth)
            self._orig[part] = (klass, meth, orig)

            def wrapped(*a, _orig=orig, _part=part, **k):
                t0 = clock()
                try:
                    return _orig(*a, **k)
                finally:
                    self.seconds[_part] += clock() - t0
                    self.calls[_part] += 1
            setattr(klass, meth, wrapped)
        return self

    def __exit__(self, *exc):
        for klass, meth, orig in self._orig.values():
            setattr(klass, meth, orig)
        return False

    def shares(self, total_s: float) -> dict:
        """Per control step (one simulator period) [ms]: each part and the rest of
        ``total_s``, with the number of steps and of calls per part."""
        steps = self.calls["sim"]
        out = {f"{k}_ms_per_step": 1e3 * v / max(steps, 1) for k, v in self.seconds.items()}
        out["rest_ms_per_step"] = 1e3 * (total_s - sum(self.seconds.values())) / max(steps, 1)
        out["steps"] = int(steps)
        out.update({f"{k}_calls": int(v) for k, v in self.calls.items() if k != "sim"})
        out["mean_ms_per_step"] = 1e3 * total_s / max(steps, 1)
        return out


def bench_race_step(profile: str = "full") -> list[float]:
    """Wall time of one 0.1 s control step, everything included, over the safety set's races.

    Each race of :func:`racepaper.experiments.safety_scenarios` (the safety set, one process)
    is raced again from the start with :func:`racepaper.experiments.run_scenario`: simulation,
    strategy, solves, logging and the race's metrics.  Returns, per race, its wall time divided
    by its control steps [s]; ``EXTRAS["race_step_ms"]`` has the mean over all steps and where
    the time goes (ms per step in the simulator, the LMPC, the planner, the MPC-CBF, and the
    rest).
    """
    from .experiments import run_scenario, safety_scenarios
    racer, data = _racer()
    racer.record = False
    scenarios = safety_scenarios(racer.track, _horizon(), reps("safety_set", profile)["per_count"])
    per_race, total = [], 0.0
    try:
        with _Breakdown() as bd:
            for j, sc in enumerate(scenarios):
                n0 = bd.calls["sim"]
                t0 = time.perf_counter()
                run_scenario(racer, sc, data, case=j)
                wall = time.perf_counter() - t0
                per_race.append(wall / max(bd.calls["sim"] - n0, 1))
                total += wall
    finally:
        racer.record = True
    EXTRAS["race_step_ms"] = bd.shares(total)
    return per_race


def bench_campaign_case(profile: str = "full") -> list[float]:
    """Wall time of one Table III case on the paper's track, as a campaign worker runs it.

    The first ``per_cell`` cases of every cell of :func:`racepaper.campaign.table3_cases` on
    :data:`racepaper.track.PAPER_TRACK` (the tables' seed: the workload ``make figures``
    races), one after another in this process through :func:`racepaper.campaign.run_case`
    (the racer built once and reused, the physical bound included, no cache).  Returns seconds
    per case; ``EXTRAS["campaign_case_s"]`` has the breakdown per control step.
    """
    from . import campaign
    from .track import PAPER_TRACK
    data_dir = str(Path(__file__).resolve().parents[2] / "data")
    r = reps("campaign_case_s", profile)
    cases = campaign.table3_cases(r["per_cell"], track=PAPER_TRACK,
                                  data_dir=data_dir)[:r["cases"]]
    campaign.run_case(cases[0], data_dir)          # build the racer outside the timing
    walls = []
    with _Breakdown() as bd:
        for case in cases:
            t0 = time.perf_counter()
            campaign.run_case(case, data_dir)
            walls.append(time.perf_counter() - t0)
    EXTRAS["campaign_case_s"] = {**bd.shares(sum(walls)), "cases": len(cases)}
    return walls


#: The benchmarks, in the order they run: name -> callable(profile) -> list of seconds.
BENCHMARKS: dict[str, Callable[[str], list[float]]] = {
    "sim_period_ms": bench_sim_period,
    "mpc_tracking_ms": bench_mpc_tracking,
    "lmpc_ms": bench_lmpc,
    "safety_set": bench_safety_set,
    "cluster_set": bench_cluster_set,
    "planner_ms_n1": bench_planner_n1,
    "planner_ms_n2": bench_planner_n2,
    "planner_ms_n3": bench_planner_n3,
    "planner_ms_n1_osqp": bench_planner_n1_osqp,
    "planner_ms_n3_osqp": bench_planner_n3_osqp,
    "planner_ms_n1_all_regions": bench_planner_n1_all_regions,
    "planner_ms_n3_all_regions": bench_planner_n3_all_regions,
    "planner_ms_n1_threads": bench_planner_n1_threads,
    "planner_ms_n3_threads": bench_planner_n3_threads,
    "mpc_cbf_ms_n3": bench_mpc_cbf_n3,
    "planner_ms_n3_rebuild_ipopt": bench_planner_n3_rebuild_ipopt,
    "race_step_ms": bench_race_step,
    "campaign_case_s": bench_campaign_case,
}

#: Targets of the medians [ms] (reported next to the numbers, not asserted).
TARGETS_MS: dict[str, float] = {
    "sim_period_ms": 0.2,
    "mpc_tracking_ms": 2.0,
    "lmpc_ms": 1.5,
    "planner_ms_n1": 2.5,
    "planner_ms_n2": 2.5,
    "planner_ms_n3": 0.5,
    "mpc_cbf_ms_n3": 0.8,
    "race_step_ms": 2.0,
}

#: One line per benchmark for the table and the JSON.
DESCRIPTIONS: dict[str, str] = {
    "sim_period_ms": "Simulator.step, ego only, noise on (0.1 s = 100 Euler sub-steps)",
    "mpc_tracking_ms": "TrackingMPC.solve(x) over closed-loop MPC laps on l_shape",
    "lmpc_ms": "LMPC.solve(x) (LTV model, safe set, QP) over closed-loop LMPC laps on l_shape",
    "safety_set": "one lap of a safety-set race (1-3 opponents), whole closed loop [per race]",
    "cluster_set": "one lap of a cluster-set race (3 opponents 5-8 m ahead) [per race]",
    "planner_ms_n1": "TrajectoryPlanner.plan, 1 opponent in range (open corridors' QPs), replayed",
    "planner_ms_n2": "TrajectoryPlanner.plan, 2 opponents in range, replayed",
    "planner_ms_n3": "TrajectoryPlanner.plan, 3 opponents in range, replayed",
    "planner_ms_n1_osqp": "as planner_ms_n1, region QPs solved by OSQP instead of DAQP",
    "planner_ms_n3_osqp": "as planner_ms_n3, region QPs solved by OSQP instead of DAQP",
    "planner_ms_n1_all_regions": "as planner_ms_n1, both region QPs solved (closed corridors too)",
    "planner_ms_n3_all_regions": "as planner_ms_n3, all 4 region QPs solved (closed corridors too)",
    "planner_ms_n1_threads": "as planner_ms_n1_all_regions, on a persistent 2-thread pool",
    "planner_ms_n3_threads": "as planner_ms_n3_all_regions, on a persistent 2-thread pool",
    "mpc_cbf_ms_n3": "MPCCBF.solve (SQP on OSQP), 3 opponents in range, closed loop",
    "planner_ms_n3_rebuild_ipopt": "planner step, each region problem rebuilt (Opti) + IPOPT",
    "race_step_ms": "one 0.1 s control step of a safety-set race, everything included",
    "campaign_case_s": "one Table III case on the paper's track, one worker, racer reused [per case]",
}


# --------------------------------------------------------------------------- reporting
def speed_probe(repeat: int = 7) -> float:
    """Median wall time [ms] of a fixed small workload (numpy and interpreter, like our solve
    loops): recorded next to every benchmark, so a row measured while the machine ran slow
    (it varied by 2x on this project's machine) can be recognised."""
    a = np.linspace(0.0, 1.0, 64)
    M = np.eye(24) + 0.01
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(200):
            b = np.sin(a) @ np.cos(a)
            np.linalg.solve(M, M[:, 0] * b)
            sum(i * 0.5 for i in range(20))
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def summarize(seconds, target_ms: float | None = None) -> dict:
    """Statistics of a list of wall times.

    Parameters
    ----------
    seconds : sequence of float
        Wall times [s].
    target_ms : float, optional
        Target of the median [ms].

    Returns
    -------
    dict
        ``n, median_ms, p90_ms, p99_ms, mean_ms, min_ms, max_ms, target_ms, within_target``
        (``within_target`` is None without a target).
    """
    ms = 1e3 * np.asarray(seconds, dtype=float)
    if ms.size == 0:
        raise ValueError("no timings to summarize")
    median = float(np.median(ms))
    return {
        "n": int(ms.size),
        "median_ms": median,
        "p90_ms": float(np.percentile(ms, 90)),
        "p99_ms": float(np.percentile(ms, 99)),
        "mean_ms": float(ms.mean()),
        "min_ms": float(ms.min()),
        "max_ms": float(ms.max()),
        "target_ms": target_ms,
        "within_target": None if target_ms is None else bool(median <= target_ms),
    }


def _cpu_model() -> str | None:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def _git(*args: str) -> str | None:
    """Output of a git command in the package's folder, None when git or the repository is missing."""
    try:
        out = subprocess.run(["git", *args], capture_output=True, text=True, timeout=10,
                             cwd=Path(__file__).resolve().parent)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def _dist_version(name: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version(name)
    except PackageNotFoundError:
        return None


def machine_info() -> dict:
    """Platform, CPU, Python and solver versions of this machine (for the JSON)."""
    import casadi
    import osqp
    import scipy

    from . import __version__

    try:
        affinity = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        affinity = None
    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpus_available": affinity,
        "python": platform.python_version(),
        "implementation": platform.python_implementation(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "casadi": casadi.__version__,
        "osqp": getattr(osqp, "__version__", None),
        "daqp": _dist_version("daqp"),
        "racepaper": __version__,
        "git_commit": _git("rev-parse", "HEAD") or None,
        # True when the working tree differs from that commit (untracked files included).
        "git_dirty": None if (st := _git("status", "--porcelain")) is None else bool(st),
    }


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.4f}"


def format_table(results: dict[str, dict]) -> str:
    """Fixed-width table of :func:`summarize` outputs, one row per benchmark."""
    head = (f"{'benchmark':<27} {'n':>6} {'median ms':>10} {'p90 ms':>10} {'target ms':>10}  ok"
            f"  {'probe ms':>8}")
    lines = [head, "-" * len(head)]
    for name, r in results.items():
        ok = "-" if r["within_target"] is None else ("yes" if r["within_target"] else "NO")
        target = "-" if r["target_ms"] is None else f"<= {r['target_ms']:g}"
        probe = "-" if "probe_ms_before" not in r else (
            f"{0.5 * (r['probe_ms_before'] + r['probe_ms_after']):.2f}")
        lines.append(f"{name:<27} {r['n']:>6} {_fmt(r['median_ms']):>10} {_fmt(r['p90_ms']):>10} "
                     f"{target:>10}  {ok:<3}  {probe:>8}")
    return "\n".join(lines)


def run(names=None, profile: str = "full", echo: Callable[[str], None] | None = print) -> dict:
    """Run benchmarks and collect the report.

    Parameters
    ----------
    names : sequence of str, optional
        Benchmarks to run (keys of :data:`BENCHMARKS`); all of them by default.
    profile : str
        ``"full"`` or ``"smoke"``.
    echo : callable, optional
        Progress messages (``None`` for silence).

    Returns
    -------
    dict
        The report written as JSON by :func:`main`.
    """
    if profile not in PROFILES:
        raise ValueError(f"profile {profile!r}: expected one of {PROFILES}")
    names = list(BENCHMARKS) if not names else list(dict.fromkeys(names))
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        raise ValueError(f"unknown benchmark(s) {unknown}; known: {', '.join(BENCHMARKS)}")
    wall0 = time.perf_counter()
    results: dict[str, dict] = {}
    for name in names:
        if echo:
            echo(f"running {name} ({profile}) ...")
        probe = speed_probe()
        gc_was_enabled = gc.isenabled()
        gc.collect()
        gc.disable()  # as timeit does: no collector pauses inside the timed calls
        try:
            seconds = BENCHMARKS[name](profile)
        finally:
            if gc_was_enabled:
                gc.enable()
        results[name] = {**summarize(seconds, TARGETS_MS.get(name)),
                         "description": DESCRIPTIONS.get(name, ""),
                         "probe_ms_before": probe, "probe_ms_after": speed_probe()}
        if name in EXTRAS:
            results[name]["extra"] = EXTRAS[name]
    for a, b in (("planner_ms_n3", "planner_ms_n1"),
                 ("planner_ms_n3_all_regions", "planner_ms_n1_all_regions"),
                 ("planner_ms_n3_threads", "planner_ms_n1_threads"),
                 ("planner_ms_n3_osqp", "planner_ms_n1_osqp")):
        if a in results and b in results:
            ea, eb = results[a].setdefault("extra", {}), results[b].get("extra", {})
            ea["ratio_to_n1"] = results[a]["median_ms"] / results[b]["median_ms"]
            if "median_ms_solving" in ea and "median_ms_solving" in eb:
                ea["ratio_to_n1_solving"] = ea["median_ms_solving"] / eb["median_ms_solving"]
    # top-level: the median in the name's unit (ms, or s for the *_s rows)
    report: dict = {name: r["median_ms"] / (1e3 if name.endswith("_s") else 1.0)
                    for name, r in results.items()}
    report.update({
        "benchmarks": results,
        "profile": profile,
        "repetitions": {name: REPS.get(name, {}).get(profile) for name in names},
        "timestamp": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "machine": machine_info(),
        "wall_time_s": round(time.perf_counter() - wall0, 3),
    })
    return report


def main(argv=None) -> int:
    """Command-line entry point (see the module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m racepaper.bench", description=__doc__.splitlines()[0])
    ap.add_argument("--profile", choices=PROFILES, default="full",
                    help="full: the reported numbers; smoke: few repetitions (default: full)")
    ap.add_argument("--out", type=Path, default=None, help="write the JSON report here")
    ap.add_argument("--only", action="append", choices=list(BENCHMARKS), metavar="NAME",
                    help=f"run only this benchmark (repeatable); one of {', '.join(BENCHMARKS)}")
    args = ap.parse_args(argv)
    report = run(args.only, args.profile)
    m = report["machine"]
    print(f"\nprofile {report['profile']}, {m['cpu_model']} ({m['cpu_count']} cpus), "
          f"python {m['python']}, casadi {m['casadi']}, osqp {m['osqp']}, "
          f"daqp {m['daqp']}")
    print(format_table(report["benchmarks"]))
    for name, r in report["benchmarks"].items():
        if "extra" in r:
            print(f"{name}: " + ", ".join(f"{k} {_fmt(v) if isinstance(v, float) else v}"
                                        for k, v in r["extra"].items()))
    print("(targets are informative, not asserted; probe ms: a fixed workload timed before and "
          "after each row, larger when the machine runs slow)")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
