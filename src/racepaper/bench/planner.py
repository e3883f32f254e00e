"""Benchmarks of the planner and the MPC-CBF on the recorded steps of the safety and cluster
sets: DAQP against OSQP, every region solved, a thread pool, and each region rebuilt and solved
by IPOPT (the paper's way)."""

from __future__ import annotations

import time

import numpy as np

from .races import _cluster_races, _racer, _safety_races
from .settings import EXTRAS, reps

__all__ = ["bench_planner_n1", "bench_planner_n2", "bench_planner_n3", "bench_planner_n1_osqp",
           "bench_planner_n3_osqp", "bench_planner_n1_all_regions",
           "bench_planner_n3_all_regions", "bench_planner_n1_threads", "bench_planner_n3_threads",
           "bench_mpc_cbf_n3", "bench_planner_n3_rebuild_ipopt"]

def _planner_steps(profile: str, n: int) -> list:
    """The recorded planner steps (:class:`racepaper.strategy.StepRecord`) with ``n``
    opponents in range (safety and cluster sets)."""
    return [r for _, _, recs, _ in _safety_races(profile) + _cluster_races(profile) for r in recs
            if len(r.in_range) == n]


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

    from ..planning.trajectory import TrajectoryPlanner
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
                t0 = time.perf_counter()
                res = r.replan(pl)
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
    t = [r.controller.solve_time for r in _planner_steps(profile, 3)]
    if not t:
        raise RuntimeError("the safety set recorded no controller step with 3 opponents in range")
    return t


def bench_planner_n3_rebuild_ipopt(profile: str = "full") -> list[float]:
    """The recorded 3-opponent planner steps, every region problem rebuilt and solved by IPOPT.

    The built-once planner is timed on the same steps in the same run; the ratio of the
    medians goes to ``EXTRAS["planner_ms_n3_rebuild_ipopt"]``.
    """
    from .ipopt_reference import plan_rebuilt_ipopt
    steps = _planner_steps(profile, 3)[: reps("planner_ms_n3_rebuild_ipopt", profile)["steps"]]
    if not steps:
        raise RuntimeError("the safety set recorded no planner step with 3 opponents in range")
    from dataclasses import replace

    from ..planning.trajectory import TrajectoryPlanner
    base = _racer()[0].planner
    every = TrajectoryPlanner(base.track, base.model, base.time_optimal,
                              replace(base.params, skip_closed=False), base.limits, base.vehicle)
    rebuilt, once, once_all = [], [], []
    for r in steps:
        t0 = time.perf_counter()
        plan_rebuilt_ipopt(base, r.x, r.opponents[r.in_range], r.in_range, r.u_prev)
        rebuilt.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        r.replan(base)
        once.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        r.replan(every)
        once_all.append(time.perf_counter() - t0)
    # the rebuilt planner solves every region: the like-for-like ratio is against `every`
    EXTRAS["planner_ms_n3_rebuild_ipopt"] = {
        "steps": len(steps), "rebuild_ipopt_median_ms": 1e3 * float(np.median(rebuilt)),
        "built_once_median_ms": 1e3 * float(np.median(once)),
        "built_once_all_regions_median_ms": 1e3 * float(np.median(once_all)),
        "ratio": float(np.median(rebuilt) / np.median(once)),
        "ratio_all_regions": float(np.median(rebuilt) / np.median(once_all))}
    return rebuilt
