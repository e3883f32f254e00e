"""The closing summary of ``make figures``: each stage's wall time, the campaigns' cases raced,
taken from identical races and read from the cache, the machine's speed probe around the
campaign runs (and which of its readings shared the machine with another stage: under
``make -jN`` a notebook may run beside a campaign), and where the outputs were written.

Read from what the stages leave behind, nothing else: papermill's record in every executed
notebook (``metadata.papermill``: start, end, duration) and the ``<campaign>.run.json`` that
``04_campaign.ipynb`` writes beside its CSV.  Stages whose notebook ended after ``--since`` (the
time make started) ran in this make; the others were up to date.  The summary is printed and
written to ``--out``::

    python -m racepaper.run_summary --since 1765800000 --out build/full/summary.txt \\
        --notebooks build/data-full-notebooks build/full/notebooks \\
        --campaigns build/full/campaigns --written data tables build/full/timings figures
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from datetime import datetime
from pathlib import Path

__all__ = ["stage_times", "campaign_runs", "summary", "main"]


def _epoch(stamp: str | None) -> float | None:
    if not stamp:
        return None
    return datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp()


def stage_times(folders) -> list[dict]:
    """One record per executed notebook in ``folders`` (failed runs left out): ``name``,
    ``duration_s``, ``end`` (epoch seconds), sorted by end time."""
    out = []
    for folder in folders:
        for f in sorted(Path(folder).glob("*.ipynb")):
            if f.name.endswith(".failed.ipynb"):
                continue
            try:
                pm = json.loads(f.read_text(encoding="utf-8")).get("metadata", {}).get(
                    "papermill", {})
            except (OSError, json.JSONDecodeError):
                continue
            end = _epoch(pm.get("end_time"))
            if end is None:
                continue
            out.append({"name": f.stem, "duration_s": float(pm.get("duration") or 0.0),
                        "end": end})
    return sorted(out, key=lambda r: r["end"])


def _beside(run: dict, stages: list[dict]) -> list[list[str]] | None:
    """For each probe of a campaign run (one at its notebook's start, one at its end), the
    other stages running then (under ``make -jN`` a notebook may run beside the campaign and
    slow the probe, not only the machine's phase); None when the run's notebook
    (``04_campaign_<track>_<group or campaign>``) is not among ``stages``."""
    name = f"04_campaign_{run.get('track')}_{run.get('group') or run.get('campaign')}"
    own = [st for st in stages if st["name"] == name]
    if not own:
        return None
    end = own[-1]["end"]
    start = end - own[-1]["duration_s"]
    return [sorted(st["name"] for st in stages if st["name"] != name
                   and st["end"] - st["duration_s"] < t < st["end"]) for t in (start, end)]


def campaign_runs(folder) -> list[dict]:
    """The ``*.run.json`` records under ``folder`` (one per campaign run)."""
    out = []
    for f in sorted(Path(folder).rglob("*.run.json")):
        try:
            out.append(json.loads(f.read_text(encoding="utf-8")))
        except (OSError, json.JSONDecodeError):
            continue
    return out


def _count(folder: Path) -> str:
    files = [f for f in folder.rglob("*") if f.is_file() and f.name != ".gitkeep"] \
        if folder.is_dir() else []
    return f"{len(files)} files" if files else "nothing"


def _span(values) -> str:
    lo, hi = min(values), max(values)
    return f"{lo:.2f} ms" if lo == hi else f"{lo:.2f}-{hi:.2f} ms"


def summary(since: float, notebooks, campaigns, written, now: float | None = None) -> str:
    """The summary text (see the module docstring)."""
    now = time.time() if now is None else now
    stages = stage_times(notebooks)
    ran = [s for s in stages if s["end"] >= since]
    lines = [f"make figures: {len(ran)} of {len(stages)} stages ran now, "
             f"{now - since:.0f} s wall in all"]
    for s in stages:
        mark = "ran" if s["end"] >= since else "up to date"
        lines.append(f"  {s['name']:<60s} {s['duration_s']:7.1f} s  {mark}")
    runs = campaign_runs(campaigns)
    if runs:
        raced = sum(int(r.get("raced", 0)) for r in runs)
        cached = sum(int(r.get("cached", 0)) for r in runs)
        reused = sum(int(r.get("reused", 0)) for r in runs)
        n_runs = len({(r.get("track"), r.get("group") or r.get("campaign")) for r in runs})
        taken = f"{reused} taken from identical full-strategy races, " if reused else ""
        lines.append(f"campaigns: {len(runs)} in {n_runs} runs, {raced + cached + reused} "
                     f"cases: {raced} raced, {taken}{cached} read from the cache (at each "
                     "campaign's last run)")
        probes = [float(v) for r in runs for v in (r.get("probe_ms") or [])]
        if probes:
            lines.append(f"speed probe: {min(probes):.2f}-{max(probes):.2f} ms before and "
                         "after the campaign runs (racepaper.bench.report.speed_probe: a fixed "
                         "workload, longer when the machine runs slow)")
            alone, shared, names = [], [], set()
            for r in runs:
                beside = _beside(r, stages)
                if beside is None:
                    continue
                for j, v in enumerate((r.get("probe_ms") or [])[:2]):
                    (shared if beside[j] else alone).append(float(v))
                    names.update(beside[j])
            if shared:
                lines.append(f"  of those, {_span(shared)} read while another stage ran "
                             f"({', '.join(sorted(names))}); with none beside: "
                             f"{_span(alone) if alone else 'none'}")
    lines.append("written: " + "; ".join(f"{Path(w)}/ {_count(Path(w))}" for w in written))
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--since", type=float, required=True, help="epoch seconds make started")
    ap.add_argument("--out", required=True, help="where the summary is written too")
    ap.add_argument("--notebooks", nargs="*", default=[], help="folders of executed notebooks")
    ap.add_argument("--campaigns", default=None, help="the profile's campaign folder")
    ap.add_argument("--written", nargs="*", default=[], help="output folders to count")
    a = ap.parse_args(argv)
    text = summary(a.since, a.notebooks, a.campaigns or "/nonexistent", a.written)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
