"""`make bench` machinery on the smoke profile: every row runs and reports (timings are not
asserted, only their presence and the non-timing outcomes)."""

import json
from pathlib import Path

import pytest

from racepaper import bench

DATA = Path(__file__).resolve().parent.parent / "data"


def test_bench_rejects_unknown_names_and_profiles():
    with pytest.raises(ValueError, match="unknown benchmark"):
        bench.run(["no_such_bench"], profile="smoke", echo=None)
    with pytest.raises(ValueError, match="profile"):
        bench.run(["sim_period_ms"], profile="huge", echo=None)


def test_bench_smoke_planner_rows(tmp_path):
    if not (DATA / "l_shape" / "laps.csv").is_file():
        pytest.skip("no LMPC data: run `make data`")
    names = ["sim_period_ms", "safety_set", "cluster_set", "planner_ms_n1", "planner_ms_n3",
             "planner_ms_n1_osqp", "planner_ms_n3_osqp", "planner_ms_n1_all_regions",
             "planner_ms_n3_all_regions", "planner_ms_n3_rebuild_ipopt"]
    out = tmp_path / "bench.json"
    assert bench.main(["--profile", "smoke", "--out", str(out)]
                      + [a for n in names for a in ("--only", n)]) == 0
    rep = json.loads(out.read_text())
    assert list(rep["benchmarks"]) == names
    for n in names:
        assert rep[n] > 0 and rep["benchmarks"][n]["n"] > 0
        assert rep["benchmarks"][n]["probe_ms_before"] > 0 < rep["benchmarks"][n]["probe_ms_after"]
    b = rep["benchmarks"]
    safety = b["safety_set"]["extra"]
    assert safety["races"] == 6 and safety["complete"] == 6 and safety["collision_steps"] == 0
    assert b["cluster_set"]["extra"]["races"] == 2
    for n in ("planner_ms_n3", "planner_ms_n3_osqp", "planner_ms_n3_all_regions"):
        assert b[n]["extra"]["ratio_to_n1"] > 0
    # the same recorded steps for both solvers; skipping closed corridors solves fewer QPs
    for key in ("steps", "region_qps_per_step"):
        assert b["planner_ms_n1"]["extra"][key] == b["planner_ms_n1_osqp"]["extra"][key]
    assert (b["planner_ms_n3_all_regions"]["extra"]["region_qps_per_step"] == 4.0
            >= b["planner_ms_n3"]["extra"]["region_qps_per_step"])
    assert b["planner_ms_n3_rebuild_ipopt"]["extra"]["ratio"] > 1.0
    assert rep["machine"]["daqp"] is not None
    # the README's bench block is drawn from such a report: one row per timed benchmark, the
    # sets' outcomes in words; a smoke report is never published
    from racepaper.bench.report import markdown_report
    from racepaper.readme_results import BENCH_BEGIN, BENCH_END, update_bench
    md = markdown_report(rep)
    assert md.startswith("`make bench` (smoke profile)")
    rows = [line for line in md.splitlines() if line.startswith("| `")]
    assert [r.split("`")[1] for r in rows] == [n for n in names if not n.endswith("_set")]
    assert "Safety set (6 races, one lap each): 6 complete, 0 with a collision" in md
    readme = tmp_path / "README.md"
    readme.write_text(f"{BENCH_BEGIN}\nold\n{BENCH_END}\n", encoding="utf-8")
    with pytest.raises(ValueError, match="'smoke' profile report"):
        update_bench(readme, out)
    assert readme.read_text(encoding="utf-8") == f"{BENCH_BEGIN}\nold\n{BENCH_END}\n"


def test_bench_smoke_whole_race_rows(tmp_path):
    """race_step_ms and campaign_case_s: per-step breakdown whose parts do not exceed the
    whole (a part timed twice, e.g. a solver nested in another timed part, would)."""
    for track in ("l_shape", "m_shape_icra2022"):
        if not (DATA / track / "ocp.csv").is_file():
            pytest.skip(f"no LMPC data for {track}: run `make data`")
    rep = bench.run(["race_step_ms", "campaign_case_s"], profile="smoke", echo=None)
    b = rep["benchmarks"]
    assert b["race_step_ms"]["n"] == 6 and b["campaign_case_s"]["n"] == 3
    assert rep["campaign_case_s"] == pytest.approx(b["campaign_case_s"]["median_ms"] / 1e3)
    for name in ("race_step_ms", "campaign_case_s"):
        e = b[name]["extra"]
        assert e["steps"] > 50 and e["lmpc_calls"] > 0
        parts = sum(e[f"{k}_ms_per_step"] for k in ("sim", "lmpc", "planner", "mpc_cbf"))
        assert e["rest_ms_per_step"] >= 0.0
    # the safety set's races meet opponents: the planner and the MPC-CBF ran
    assert b["race_step_ms"]["extra"]["planner_calls"] > 0
    assert b["race_step_ms"]["extra"]["mpc_cbf_calls"] > 0


def test_bench_smoke_lmpc_rows_time_both_qp_forms(tmp_path):
    """lmpc_ms (the condensed QP on DAQP) and lmpc_ms_piqp (the sparse form on PIQP) time the
    same closed-loop LMPC laps, each with its own solver."""
    out = tmp_path / "bench.json"
    assert bench.main(["--profile", "smoke", "--out", str(out), "--only", "lmpc_ms",
                       "--only", "lmpc_ms_piqp"]) == 0
    b = json.loads(out.read_text())["benchmarks"]
    assert list(b) == ["lmpc_ms", "lmpc_ms_piqp"]
    # one LMPC lap of about 50 solves each, the five warm-up solves dropped; the laps differ
    # only by the solvers' tolerances (measured: the same count)
    assert 30 < b["lmpc_ms"]["n"] and abs(b["lmpc_ms"]["n"] - b["lmpc_ms_piqp"]["n"]) <= 2
    assert "PIQP" in b["lmpc_ms_piqp"]["description"]
