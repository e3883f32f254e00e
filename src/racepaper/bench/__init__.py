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
import time
from collections.abc import Callable
from pathlib import Path

from .kernels import bench_lmpc, bench_lmpc_piqp, bench_mpc_tracking, bench_sim_period
from .planner import (bench_mpc_cbf_n3, bench_planner_n1, bench_planner_n1_all_regions,
                      bench_planner_n1_osqp, bench_planner_n1_threads, bench_planner_n2,
                      bench_planner_n3, bench_planner_n3_all_regions, bench_planner_n3_osqp,
                      bench_planner_n3_rebuild_ipopt, bench_planner_n3_threads)
from .races import bench_campaign_case, bench_cluster_set, bench_race_step, bench_safety_set
from .report import _fmt, format_table, machine_info, speed_probe, summarize
from .settings import EXTRAS, PROFILES, REPS, reps

__all__ = ["BENCHMARKS", "TARGETS_MS", "DESCRIPTIONS", "PROFILES", "REPS", "reps",
           "bench_sim_period", "bench_mpc_tracking", "bench_lmpc", "bench_lmpc_piqp",
           "bench_safety_set",
           "bench_cluster_set",
           "bench_planner_n1", "bench_planner_n2", "bench_planner_n3", "bench_planner_n1_osqp",
           "bench_planner_n3_osqp", "bench_planner_n1_all_regions", "bench_planner_n3_all_regions",
           "bench_planner_n1_threads", "bench_planner_n3_threads",
           "bench_mpc_cbf_n3",
           "bench_planner_n3_rebuild_ipopt", "bench_race_step",
           "bench_campaign_case", "EXTRAS", "speed_probe", "summarize", "machine_info",
           "run", "main"]

#: The benchmarks, in the order they run: name -> callable(profile) -> list of seconds.  The
#: two whole-race rows run before the safety and cluster sets are recorded: a campaign worker
#: holds no recorded races, and with them in memory (for the planner replays) the same race
#: steps took 6 % longer (measured on 6739793: 1.88 ms fresh, 2.00 after the recordings).
BENCHMARKS: dict[str, Callable[[str], list[float]]] = {
    "sim_period_ms": bench_sim_period,
    "mpc_tracking_ms": bench_mpc_tracking,
    "lmpc_ms": bench_lmpc,
    "lmpc_ms_piqp": bench_lmpc_piqp,
    "race_step_ms": bench_race_step,
    "campaign_case_s": bench_campaign_case,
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
    "lmpc_ms_piqp": "as lmpc_ms, the QP in the sparse form on PIQP instead of condensed on DAQP",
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
    "mpc_cbf_ms_n3": "MPCCBF.solve (SQP on DAQP, the whole call), 3 opponents in range, "
                     "timed in the safety and cluster sets' races",
    "planner_ms_n3_rebuild_ipopt": "planner step, each region problem rebuilt (Opti) + IPOPT",
    "race_step_ms": "one 0.1 s control step of a safety-set race, everything included",
    "campaign_case_s": "one Table III case on the paper's track, one worker, racer reused [per case]",
}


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
    # the MPC-CBF row reads the solve times the safety and cluster sets' races recorded: the
    # machine's speed is that of those rows, not of the moment the row is read
    if "mpc_cbf_ms_n3" in results and "safety_set" in results:
        r = results["mpc_cbf_ms_n3"]
        r["probe_ms_before"] = results["safety_set"]["probe_ms_before"]
        r["probe_ms_after"] = results.get("cluster_set", results["safety_set"])["probe_ms_after"]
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
