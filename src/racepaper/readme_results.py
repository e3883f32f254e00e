"""The README's measured tables, written from the committed tables, never retyped.

:func:`render` turns ``tables/{table2,table3,ablation}.csv`` into the Markdown blocks the README
shows (Table III per track: ours with its Wilson interval / the physical bound / the paper,
``(!)`` where the paper lies above the bound's interval, and one summary line; Table II per
track: ours / the bound / the paper; the ablation).  :func:`update` puts them between the
README's markers::

    <!-- BEGIN generated: results (python -m racepaper.readme_results) -->
    ...
    <!-- END generated: results -->

``make tables`` runs it for the full profile (the tables are deterministic, so the README
changes only when a result does), and a test checks that the README holds exactly what the
committed tables give.

The machine's timings have a block of their own, written by ``make bench`` (full profile) from
its report (:func:`racepaper.bench.report.markdown_report`, ``--bench build/full/bench.json``)
between ``<!-- BEGIN generated: bench ... -->`` and ``<!-- END generated: bench -->``: they
are one machine's measurement at one time, dated and with the probe, never retyped.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["BEGIN", "END", "BENCH_BEGIN", "BENCH_END", "LAPS_BEGIN", "LAPS_END", "render",
           "render_laps", "update", "update_bench", "update_laps", "main"]

BEGIN = "<!-- BEGIN generated: results (python -m racepaper.readme_results) -->"
END = "<!-- END generated: results -->"
BENCH_BEGIN = "<!-- BEGIN generated: bench (make bench) -->"
BENCH_END = "<!-- END generated: bench -->"
LAPS_BEGIN = "<!-- BEGIN generated: laps (python -m racepaper.readme_results --laps data) -->"
LAPS_END = "<!-- END generated: laps -->"


def _plural(n: int) -> str:
    return f"{n} opponent{'s' if n > 1 else ''}"


def _table3(t3: pd.DataFrame, track: str) -> list[str]:
    a = t3[t3["track"] == track]
    bins = list(dict.fromkeys(a["speed_bin"]))
    out = [f"| Table III, `{track}` | " + " | ".join(f"{b} m/s" for b in bins) + " |",
           "| --- |" + " --- |" * len(bins)]
    for n in sorted(set(a["n_opponents"])):
        r = a[a["n_opponents"] == n]
        cells = [f"{x.success_rate:.2f} [{x.ci_low:.2f}, {x.ci_high:.2f}] / {x.bound:.2f} / "
                 f"{x.paper_success_rate:.2f}" + (" (!)" if bool(x.paper_exceeds_bound) else "")
                 for x in r.itertuples()]
        out.append(f"| {_plural(int(n))} | " + " | ".join(cells) + " |")
    k, n = int(a["successes"].sum()), int(a["cases"].sum())
    bound = float((a["bound"] * a["cases"]).sum() / n)
    at_least = int((a["success_rate"] >= a["paper_success_rate"] - 1e-9).sum())
    out += ["", f"`{track}`, Table III: success {k:,} / {n:,} = {k / n:.3f} against a bound of "
                f"{bound:.3f}; at or above the paper's value in {at_least} of {len(a)} cells; "
                f"{int(a['collision_cases'].sum())} collision, "
                f"{int(a['departure_cases'].sum())} departure and {int(a['deadlocks'].sum())} "
                f"deadlock cases; {int(a['paper_exceeds_bound'].astype(bool).sum())} of the "
                f"paper's cells above the bound's interval; `success_over_bound` "
                f"{a['success_over_bound'].min():.2f}-{a['success_over_bound'].max():.2f}."]
    return out


def _table2(t2: pd.DataFrame, track: str) -> list[str]:
    a = t2[t2["track"] == track]
    out = [f"| Table II, `{track}` [s] | " + " | ".join(f"{b} m/s" for b in a["speed_bin"]) + " |",
           "| --- |" + " --- |" * len(a),
           "| ours: mean (min-max) | " + " | ".join(
               f"{x.overtake_time_mean_s:.2f} ({x.overtake_time_min_s:.1f}-"
               f"{x.overtake_time_max_s:.1f})" for x in a.itertuples()) + " |",
           "| bound: mean (min) | " + " | ".join(
               f"{x.bound_time_mean_s:.2f} ({x.bound_time_min_s:.1f})"
               for x in a.itertuples()) + " |",
           "| paper: mean (min-max) | " + " | ".join(
               f"{x.paper_mean_s:.2f} ({x.paper_min_s:.1f}-{x.paper_max_s:.1f})"
               for x in a.itertuples()) + " |"]
    below = int((a["overtake_time_mean_s"] <= a["paper_mean_s"]).sum())
    out += ["", f"`{track}`, Table II: {int(a['overtakes'].sum())} of {int(a['cases'].sum())} "
                f"races overtook; {int(a['collision_cases'].sum())} collision, "
                f"{int(a['departure_cases'].sum())} departure and {int(a['deadlocks'].sum())} "
                f"deadlock cases; mean at or below the paper's in {below} of {len(a)} bins."]
    return out


def _ablation(ab: pd.DataFrame) -> list[str]:
    out = ["| variant | cases | success [95 %] | collisions (ego into / from behind / side) "
           "| departures | deadlocks | full on the same scenarios |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
    for x in ab.itertuples():
        out.append(f"| `{x.variant}` | {x.cases} | {x.success_rate:.3f} [{x.ci_low:.3f}, "
                   f"{x.ci_high:.3f}] | {x.collision_cases} ({x.collision_ego_into_opponent} / "
                   f"{x.collision_opponent_from_behind} / {x.collision_side_contact}) | "
                   f"{x.departure_cases} | {x.deadlocks} | "
                   f"{x.reference_success_rate_on_shared:.3f} |")
    return out


def _table4(t4: pd.DataFrame) -> list[str]:
    bins = list(dict.fromkeys(t4["speed_bin"].astype(str)))
    out = ["| Table IV, behaviour | " + " | ".join(f"{b} m/s" for b in bins) + " |",
           "| --- |" + " --- |" * len(bins)]
    for (b, n), a in t4.groupby(["behaviour", "n_opponents"], sort=False):
        out.append(f"| {b}, {_plural(int(n))} | " + " | ".join(
            f"{x.success_rate:.2f} [{x.ci_low:.2f}, {x.ci_high:.2f}] / {x.bound:.2f}"
            for x in a.itertuples()) + " |")
    tot = t4.groupby("behaviour", sort=False)[["successes", "cases", "collision_cases",
                                               "ego_fault_collision_cases", "deadlocks"]].sum()
    out += ["", "Table IV: " + "; ".join(
        f"{b} {x.successes:,} / {x.cases:,} ({x.collision_cases} collision, "
        f"{x.ego_fault_collision_cases} ego-caused collision and {x.deadlocks} deadlock cases)"
        for b, x in tot.iterrows()) + "."]
    return out


def render(table_dir) -> str:
    """The generated block (markers excluded) from ``table_dir``'s CSVs."""
    d = Path(table_dir)
    t3 = pd.read_csv(d / "table3.csv")
    t2 = pd.read_csv(d / "table2.csv")
    ab = pd.read_csv(d / "ablation.csv")
    out = ["Full profile (`make figures`, 100 cases per cell, seeds 2022 / 2023), written from "
           "`tables/*.csv` by `make tables`. Each Table III cell reads: ours [Wilson 95 %] / "
           "bound / paper; (!) marks a paper value above the bound's 95 % interval.", ""]
    for tr in dict.fromkeys(t3["track"]):
        out += _table3(t3, tr) + [""]
    out += ["Table II: one opponent 10-30 m ahead, the race stopped 1 s after the pass. "
            "Overtaking time: ours / the unobstructed ego's / the paper's.", ""]
    for tr in dict.fromkeys(t2["track"]):
        out += _table2(t2, tr) + [""]
    out += ["Ablation on the paper's track (the Table III scenarios; the last column is the full "
            "strategy on the same scenarios):", ""] + _ablation(ab)
    if (d / "table4.csv").is_file():
        out += ["", "Beyond the paper, on the paper's track: opponents that react "
                "(`racepaper.traffic`), the Table III draw raced once per behaviour; each cell "
                "reads: success [Wilson 95 %] / bound.", ""] + _table4(pd.read_csv(d / "table4.csv"))
    return "\n".join(out) + "\n"


def render_laps(data_dir) -> str:
    """The lap-time block from the stored LMPC data (``<data_dir>/<track>/lap_times.csv`` and
    ``ocp.csv`` of every track there): the tracking laps, the first LMPC laps, the best, the
    minimum-lap-time limit, the gap and the worst slow-down (the most a lap is slower than the
    best lap before it), then every later lap."""
    from .track import TRACK_NAMES
    d = Path(data_dir)
    tracks = [t for t in TRACK_NAMES if (d / t / "lap_times.csv").is_file()]
    if not tracks:
        raise ValueError(f"{d}: no <track>/lap_times.csv (run `make data`)")
    rows, later = [], []
    n_laps = set()
    for t in tracks:
        lt = pd.read_csv(d / t / "lap_times.csv")
        ocp = float(pd.read_csv(d / t / "ocp.csv")["t"].iloc[-1])
        track_laps = lt.loc[lt["controller"].isin(["pid", "mpc"]), "lap_time"].to_numpy()
        laps = lt.loc[lt["controller"] == "lmpc", "lap_time"].to_numpy()
        n_laps.add(len(laps))
        slow = float(np.max(laps[1:] - np.minimum.accumulate(laps)[:-1])) if len(laps) > 1 \
            else float("nan")
        rows.append(f"| `{t}` | {', '.join(f'{v:.2f}' for v in track_laps)} | "
                    f"{', '.join(f'{v:.2f}' for v in laps[:5])} | {laps.min():.2f} | {ocp:.2f} | "
                    f"{100 * (laps.min() / ocp - 1):.1f} % | {slow:.2f} |")
        if len(laps) > 5:
            later.append(f"- `{t}`: {' '.join(f'{v:.2f}' for v in laps[5:])}.")
    n = "/".join(str(k) for k in sorted(n_laps))
    out = [f"Lap times [s] of the stored offline data (`{d.name}/`, `make data`: {n} LMPC laps per "
           "track, seed 0, noise on) against the minimum-lap-time OCP over the same model and "
           "bounds:", "",
           "| track | tracking (PID, MPC) | LMPC laps 1-5 | best LMPC lap | OCP limit | gap | "
           "worst slow-down |", "| --- | --- | --- | --- | --- | --- | --- |", *rows]
    if later:
        out += ["", "LMPC laps from the sixth on:", *later]
    return "\n".join(out) + "\n"


def _fill(readme, begin: str, end: str, body: str) -> bool:
    """Write ``body`` between the markers of ``readme``; True if the file changed.  A README
    without both markers (in order) is a ``ValueError``, and is left as it is."""
    path = Path(readme)
    text = path.read_text(encoding="utf-8")
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise ValueError(f"{path}: no '{begin}' ... '{end}' block to fill")
    new = text[:i + len(begin)] + "\n" + body + text[j:]
    if new == text:
        return False
    path.write_text(new, encoding="utf-8")
    return True


def update(readme, table_dir) -> bool:
    """Write :func:`render` of ``table_dir`` between the results markers of ``readme``; True
    if the file changed."""
    return _fill(readme, BEGIN, END, render(table_dir))


def update_laps(readme, data_dir) -> bool:
    """Write :func:`render_laps` of ``data_dir`` between the laps markers of ``readme``; True
    if the file changed."""
    return _fill(readme, LAPS_BEGIN, LAPS_END, render_laps(data_dir))


def update_bench(readme, bench_json) -> bool:
    """Write the bench block of ``readme`` from a ``make bench`` report; True if it changed.
    Only a full-profile report is accepted (a smoke run's few repetitions are no measurement
    to publish): anything else is a ``ValueError`` and the README is left as it is."""
    from .bench.report import markdown_report
    report = json.loads(Path(bench_json).read_text(encoding="utf-8"))
    if report.get("profile") != "full":
        raise ValueError(f"{bench_json}: a {report.get('profile')!r} profile report; the README "
                         "shows the full profile's (make bench PROFILE=full)")
    return _fill(readme, BENCH_BEGIN, BENCH_END, markdown_report(report))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("readme", help="the README to update")
    ap.add_argument("table_dir", nargs="?",
                    help="folder of table2.csv, table3.csv, ablation.csv (the results block)")
    ap.add_argument("--laps", metavar="DATA_DIR", help="the offline data (the laps block)")
    ap.add_argument("--bench", metavar="JSON", help="a make bench report (the bench block)")
    a = ap.parse_args(argv)
    if a.table_dir is None and a.laps is None and a.bench is None:
        ap.error("nothing to write: give table_dir, --laps DATA_DIR and/or --bench JSON")
    for what, src, fn in (("results", a.table_dir, update), ("laps", a.laps, update_laps),
                          ("bench", a.bench, update_bench)):
        if src is not None:
            changed = fn(a.readme, src)
            print(f"{a.readme}: {what} {'updated' if changed else 'unchanged'} from {src}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
