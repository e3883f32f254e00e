"""Benchmarks of whole races: the safety and cluster sets (recorded once, their planner steps
replayed by :mod:`racepaper.bench.planner`), one control step with everything included, and one
campaign case; :class:`_Breakdown` splits their time into the simulator, the solvers and the
rest."""

from __future__ import annotations

import time

from .settings import DATA_DIR, EXTRAS, _TRACK, reps

__all__ = ["bench_safety_set", "bench_cluster_set", "bench_race_step", "bench_campaign_case"]

_RACES: dict[str, list] = {}


def _racer():
    """The racer of every recorded race (built once; its planner is the replays' base)."""
    if "racer" not in _RACES:
        from ..offline import load_offline
        from ..strategy import make_racer
        from ..track import Track

        track = Track.from_name(_TRACK)
        data = load_offline(DATA_DIR, _TRACK,
                            require_ocp=True)
        racer = make_racer(track, data)
        racer.record = True
        _RACES["racer"] = (racer, data)
    return _RACES["racer"]


def _record(key: str, scenarios) -> list:
    """Run and record the races of ``scenarios`` once: list of ``(scenario, RaceMetrics,
    records, wall time [s])``."""
    if key in _RACES:
        return _RACES[key]
    from ..experiments import run_scenario
    racer, data = _racer()
    out = []
    for j, sc in enumerate(scenarios):
        t0 = time.perf_counter()
        res, m = run_scenario(racer, sc, data, case=j)
        out.append((sc, m, list(racer.records), time.perf_counter() - t0))
    _RACES[key] = out
    return out


def _horizon() -> float:
    """Scenarios are drawn physically possible over 1.5 minimum lap times of the track."""
    from ..params import HORIZON_LAPS
    racer, data = _racer()
    return HORIZON_LAPS * data.min_lap_time


def _safety_races(profile: str) -> list:
    """The safety set's races (recorded once per profile)."""
    from ..experiments import safety_scenarios
    racer, _ = _racer()
    return _record("safety_" + profile,
                   safety_scenarios(racer.track, _horizon(),
                                    reps("safety_set", profile)["per_count"]))


def _cluster_races(profile: str) -> list:
    """Races with three opponents starting close together (recorded once per profile)."""
    from ..experiments import safety_scenarios
    r = reps("cluster_set", profile)
    racer, _ = _racer()
    return _record("cluster_" + profile,
                   safety_scenarios(racer.track, _horizon(), r["per_count"], counts=(3,),
                                    seed=r["seed"], start=(5.0, 8.0)))


def _outcome(races) -> dict:
    """Collisions, departures, overtakes and solver counts of recorded races."""
    ms = [m for _, m, _, _ in races]
    return {
        "races": len(ms),
        "complete": sum(m.complete for m in ms),
        "collision_steps": sum(m.collisions for m in ms),
        "races_with_collision": sum(m.collisions > 0 for m in ms),
        "departure_steps": sum(m.departures for m in ms),
        "races_with_departure": sum(m.departures > 0 for m in ms),
        "opponents": sum(m.n_opponents for m in ms),
        "overtaken": sum(m.overtaken for m in ms),
        "all_overtaken": sum(m.all_overtaken for m in ms),
        "controller_fallbacks": sum(m.solver["cbf_failures"] for m in ms),
        "barrier_relaxed_steps": sum(m.solver["cbf_barrier_relaxed"] for m in ms),
        "planner_failures": sum(m.solver["planner_fallback_steps"] for m in ms),
        "follow_steps": sum(m.follow_steps for m in ms),
    }


def bench_safety_set(profile: str = "full") -> list[float]:
    """Wall time [s] per race of the safety set; its outcome goes to ``EXTRAS["safety_set"]``.

    The set: :func:`racepaper.experiments.safety_scenarios` (1, 2 and 3 opponents, speeds
    0.2-1.4 m/s, starts 5-15 m ahead) on ``l_shape``, one lap each from the origin with the
    stored LMPC data (``make data``).
    """
    races = _safety_races(profile)
    EXTRAS["safety_set"] = _outcome(races)
    return [wall for _, _, _, wall in races]


def bench_cluster_set(profile: str = "full") -> list[float]:
    """Wall time [s] per race of the cluster set: three opponents starting 5-8 m ahead (so
    that all three are in range together, which the safety set gives in one race only);
    its outcome goes to ``EXTRAS["cluster_set"]`` and its planner steps join the replays."""
    races = _cluster_races(profile)
    EXTRAS["cluster_set"] = _outcome(races)
    return [wall for _, _, _, wall in races]



class _Breakdown:
    """Accumulate the wall time spent in the closed loop's parts while active: the
    simulator's period, the LMPC, the planner and the MPC-CBF (each whole call, timed by
    wrapping the class's method), the rest being strategy logic, logging and metrics."""

    PARTS = {"sim": ("racepaper.sim", "Simulator", "_advance"),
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
    from ..experiments import run_scenario, safety_scenarios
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
    from .. import campaign
    from ..track import PAPER_TRACK
    data_dir = str(DATA_DIR)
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
