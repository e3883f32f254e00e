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
