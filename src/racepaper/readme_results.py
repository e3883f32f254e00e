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
committed tables give.  Machine timings are not here: they live in ``build/`` (see the README).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

__all__ = ["BEGIN", "END", "render", "update", "main"]

BEGIN = "<!-- BEGIN generated: results (python -m racepaper.readme_results) -->"
END = "<!-- END generated: results -->"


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
    return "\n".join(out) + "\n"


def update(readme, table_dir) -> bool:
    """Write :func:`render` between the markers of ``readme``; True if the file changed.
    A README without both markers (in order) is a ``ValueError``, and is left as it is."""
    path = Path(readme)
    text = path.read_text(encoding="utf-8")
    i, j = text.find(BEGIN), text.find(END)
    if i < 0 or j < i:
        raise ValueError(f"{path}: no '{BEGIN}' ... '{END}' block to fill")
    new = text[:i + len(BEGIN)] + "\n" + render(table_dir) + text[j:]
    if new == text:
        return False
    path.write_text(new, encoding="utf-8")
    return True


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("readme", help="the README to update")
    ap.add_argument("table_dir", help="folder of table2.csv, table3.csv, ablation.csv")
    a = ap.parse_args(argv)
    changed = update(a.readme, a.table_dir)
    print(f"{a.readme}: results {'updated' if changed else 'unchanged'} from {a.table_dir}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
