"""What every benchmark row reports: the statistics of its timings, the speed probe, the machine
and the printed table."""

from __future__ import annotations

import os
import platform
import subprocess
import time
from pathlib import Path

import numpy as np

__all__ = ["speed_probe", "summarize", "machine_info", "format_table"]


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

    from .. import __version__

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
        "piqp": _dist_version("piqp"),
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


def _ms(r: dict, name: str) -> str:
    """A row's median (p90) in its unit (ms, or s for the ``*_s`` rows)."""
    if name.endswith("_s"):
        return f"{r['median_ms'] / 1e3:.3f} s ({r['p90_ms'] / 1e3:.3f})"
    return f"{r['median_ms']:.2f} ms ({r['p90_ms']:.2f})"


def markdown_report(report: dict) -> str:
    """The README's bench block from a :func:`racepaper.bench.run` report: the machine and
    time, one row per benchmark (median (p90), target, the probe), where a control step's time
    goes, and the outcome of the safety and cluster sets."""
    m, rows = report["machine"], report["benchmarks"]
    out = [f"`make bench` ({report['profile']} profile) at {report['timestamp']} on "
           f"{m.get('cpu_model')} ({m.get('cpu_count')} cpus), Python {m.get('python')}, "
           f"casadi {m.get('casadi')}, osqp {m.get('osqp')}, daqp {m.get('daqp')}, "
           f"piqp {m.get('piqp')}; code {(m.get('git_commit') or 'unknown')[:7]}"
           f"{' (with uncommitted changes)' if m.get('git_dirty') else ''}; "
           f"{report['wall_time_s']:.0f} s in all. Medians with the 90th percentile in brackets; "
           "the targets are reported, not asserted. The probe is a fixed workload timed before "
           "and after each row (about 3 ms at this machine's normal speed, up to 6 ms in its "
           "slow phases).", "",
           "| benchmark | what is timed | median (p90) | target | probe ms |",
           "| --- | --- | --- | --- | --- |"]
    for name, r in rows.items():
        if name in ("safety_set", "cluster_set"):
            continue
        target = "-" if r["target_ms"] is None else (
            f"<= {r['target_ms']:g} ms " + ("(met)" if r["within_target"] else "(**missed**)"))
        extra = r.get("extra", {})
        what = r.get("description", "")
        if "region_qps_per_step" in extra:
            what += f"; {extra['region_qps_per_step']:.2f} region QPs per step"
        if "ratio_to_n1" in extra:
            what += f"; {extra['ratio_to_n1']:.2f} x n1"
        if name == "mpc_cbf_ms_n3":
            what += f"; p99 {r['p99_ms']:.2f} ms, max {r['max_ms']:.2f} ms"
        if "built_once_all_regions_median_ms" in extra:
            what += (f"; {r['median_ms'] / extra['built_once_all_regions_median_ms']:.0f} x "
                     "the built-once planner solving every region")
        probe = 0.5 * (r["probe_ms_before"] + r["probe_ms_after"])
        out.append(f"| `{name}` | {what} | {_ms(r, name)} | {target} | {probe:.1f} |")
    parts = [(n, rows[n]["extra"]) for n in ("race_step_ms", "campaign_case_s")
             if n in rows and "steps" in rows[n].get("extra", {})]
    if parts:
        out += ["", "Where a control step's time goes [ms per 0.1 s step, mean over all steps]:",
                "", "| | steps | simulator | LMPC | planner | MPC-CBF | the rest | total |",
                "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for n, e in parts:
            out.append(f"| `{n}` | {e['steps']:,} | " + " | ".join(
                f"{e.get(k + '_ms_per_step', float('nan')):.2f}"
                for k in ("sim", "lmpc", "planner", "mpc_cbf", "rest", "mean")) + " |")
    for n, label in (("safety_set", "Safety set"), ("cluster_set", "Cluster set")):
        e = rows.get(n, {}).get("extra")
        if e:
            out += ["", f"{label} ({e['races']} races, one lap each): {e['complete']} complete, "
                    f"{e['races_with_collision']} with a collision, {e['races_with_departure']} "
                    f"with a departure; {e['overtaken']} of {e['opponents']} opponents overtaken, "
                    f"{e['all_overtaken']} races overtake everyone; {e['controller_fallbacks']} "
                    f"controller fallbacks, {e['barrier_relaxed_steps']} steps with a relaxed "
                    f"barrier, {e['planner_failures']} planner failures, {e['follow_steps']} "
                    "steps following."]
    return "\n".join(out) + "\n"
