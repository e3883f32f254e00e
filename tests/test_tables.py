"""Tables I-III, solve times, ablation (racepaper.tables) and the notebooks 05 / 06 that use them."""

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import run_notebook

from racepaper import tables as T
from racepaper.campaign import SPEED_BINS

ROOT = Path(__file__).resolve().parent.parent
SMOKE = ROOT / "build" / "smoke" / "campaigns"
Z = 1.959963984540054


def wilson(k, n, z=Z):
    """Textbook Wilson score interval, written out independently of the package."""
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z / den * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return centre - half, centre + half


def cases(cells, campaign="table3"):
    """Synthetic per-case table: cells = [(n_opponents, bin, outcomes)], one dict per case."""
    rows = []
    for n_opp, b, outs in cells:
        for o in outs:
            i = len(rows)
            row = {"campaign": campaign, "case": i, "seed": 1000 + i, "n_opponents": n_opp,
                   "speed_lo": b[0], "speed_hi": b[1], "complete": True, "success": False,
                   "collisions": 0, "departures": 0, "deadlock": False,
                   "overtake_time_0": np.nan, "overtake_time_max": np.nan,
                   "overtake_steps": 10, "follow_steps": 0,
                   "planner_ms_mean": 2.0, "planner_ms_median": 2.0, "planner_ms_max": 3.0,
                   "controller_ms_mean": 1.0, "controller_ms_median": 1.0,
                   "controller_ms_max": 2.0, "wall_s": 1.0, "collision_cause": "",
                   "bound_success": True, "bound_overtake_time_0": 1.0}
            for j in range(n_opp):
                row.update({f"opp{j}_s0": 5.0 + i + j, f"opp{j}_ey": 0.1 * j,
                            f"opp{j}_vx": b[0] + 0.1})
            row.update(o)
            rows.append(row)
    return pd.DataFrame(rows)


def outcomes(k_success, n, **extra):
    return [{"success": i < k_success, **extra} for i in range(n)]


# --------------------------------------------------------------------------- Table III
def test_table3_counts_rates_and_wilson_bounds():
    b0, b3 = SPEED_BINS[0], SPEED_BINS[3]
    df = cases([
        (1, b0, outcomes(7, 10)),
        (1, b3, outcomes(0, 4) + [{"collisions": 2}, {"departures": 1, "complete": False}]),
        (2, b0, outcomes(5, 5)),
        (3, b3, outcomes(1, 3) + [{"deadlock": True}]),
    ])
    t = T.table3(df).set_index(["n_opponents", "speed_bin"])
    assert len(t) == 12                                # every cell, empty ones included
    r = t.loc[(1, "0.0-0.4")]
    assert (r["cases"], r["successes"]) == (10, 7)
    assert r["success_rate"] == pytest.approx(0.7, abs=1e-12)
    lo, hi = wilson(7, 10)
    assert r["ci_low"] == pytest.approx(lo, abs=1e-9) and r["ci_high"] == pytest.approx(hi, abs=1e-9)
    assert (r["ci_low"], r["ci_high"]) == pytest.approx((0.3968, 0.8922), abs=1e-4)  # textbook
    r = t.loc[(1, "1.2-1.6")]
    assert (r["cases"], r["successes"], r["collision_cases"], r["departure_cases"],
            r["incomplete_cases"]) == (6, 0, 1, 1, 1)
    assert r["ci_low"] == pytest.approx(0.0, abs=1e-12)
    assert r["ci_high"] == pytest.approx(wilson(0, 6)[1], abs=1e-9)
    r = t.loc[(2, "0.0-0.4")]
    assert r["success_rate"] == 1.0 and r["ci_high"] == pytest.approx(1.0, abs=1e-12)
    assert r["ci_low"] == pytest.approx(wilson(5, 5)[0], abs=1e-9)
    r = t.loc[(3, "1.2-1.6")]
    assert (r["cases"], r["successes"], r["deadlocks"]) == (4, 1, 1)
    assert r["success_rate"] == pytest.approx(0.25)
    empty = t.loc[(2, "0.4-0.8")]
    assert empty["cases"] == 0 and np.isnan(empty["success_rate"]) and np.isnan(empty["ci_low"])
    # the paper's Table III beside ours
    assert t.loc[(1, "0.8-1.2"), "paper_success_rate"] == pytest.approx(0.96)
    assert t.loc[(2, "1.2-1.6"), "paper_success_rate"] == pytest.approx(0.66)
    assert t.loc[(3, "1.2-1.6"), "paper_success_rate"] == pytest.approx(0.36)
    assert bool(t.loc[(1, "0.0-0.4"), "paper_in_ci"]) is False      # 100 % outside [0.40, 0.89]
    assert bool(t.loc[(3, "1.2-1.6"), "paper_in_ci"]) is True       # 36 % inside
    assert pd.isna(t.loc[(2, "0.4-0.8"), "paper_in_ci"])
    assert not [c for c in t.columns if "_ms" in c or "wall" in c]
    assert set(t["track"]) == {"m_shape_icra2022"}       # no track column: the paper's


def test_table3_physical_bound_per_cell():
    """bound = share of the cell's cases the unobstructed minimum-time ego passes, with its
    Wilson interval; success_over_bound; paper_exceeds_bound when the paper lies above it."""
    b3 = SPEED_BINS[3]
    df = cases([(1, b3, [{"success": i < 4, "bound_success": i < 8} for i in range(10)]),
                (1, SPEED_BINS[2], [{"success": i < 3, "bound_success": i < 6}
                                    for i in range(10)]),
                (2, b3, [{"success": False, "bound_success": False}] * 4)])
    t = T.table3(df).set_index(["n_opponents", "speed_bin"])
    r = t.loc[(1, "1.2-1.6")]
    assert r["bound"] == pytest.approx(0.8) and r["success_over_bound"] == pytest.approx(0.5)
    assert (r["bound_ci_low"], r["bound_ci_high"]) == pytest.approx(wilson(8, 10), abs=1e-9)
    assert bool(r["paper_exceeds_bound"]) is False          # 0.84 inside [0.49, 0.94]
    r = t.loc[(1, "0.8-1.2")]
    assert r["bound_ci_high"] == pytest.approx(0.8318, abs=1e-4)
    assert bool(r["paper_exceeds_bound"]) is True           # 0.96 above [0.31, 0.83]
    r = t.loc[(2, "1.2-1.6")]
    assert r["bound"] == 0.0 and np.isnan(r["success_over_bound"])
    assert bool(r["paper_exceeds_bound"]) is True           # paper 0.66 > bound's [0, 0.49]
    with pytest.raises(ValueError, match="bound_success"):
        T.table3(df.drop(columns="bound_success"))


def test_tables_have_one_block_per_track_paper_track_first():
    b0 = SPEED_BINS[0]
    a = cases([(1, b0, outcomes(1, 2))]).assign(track="l_shape")
    b = cases([(1, b0, outcomes(2, 2))]).assign(track="m_shape_icra2022")
    t = T.table3(pd.concat([a, b], ignore_index=True))
    assert list(t.columns[:2]) == ["track", "n_opponents"] and len(t) == 24
    assert list(t["track"].iloc[[0, 12]]) == ["m_shape_icra2022", "l_shape"]
    assert t.loc[0, "successes"] == 2 and t.loc[12, "successes"] == 1
    t = T.table3(pd.concat([a, b], ignore_index=True), tracks=["l_shape", "m_shape_icra2022"])
    assert t.loc[0, "track"] == "l_shape"
    with pytest.raises(ValueError, match="not among"):
        T.table3(pd.concat([a, b], ignore_index=True), tracks=["l_shape"])
    with pytest.raises(ValueError, match="no case on track"):
        T.table3(a, tracks=["l_shape", "goggle"])
    t2 = T.table2(pd.concat([a, b], ignore_index=True).assign(campaign="table2"))
    assert len(t2) == 8 and t2["track"].tolist()[::4] == ["m_shape_icra2022", "l_shape"]
    s = T.solve_time_table(pd.concat([a, b], ignore_index=True))
    assert len(s) == 6 and list(s["track"])[::3] == ["m_shape_icra2022", "l_shape"]


def test_table3_reads_booleans_written_as_text():
    df = cases([(1, SPEED_BINS[0], outcomes(2, 3))])
    for c in ("success", "complete", "deadlock"):
        df[c] = df[c].map({True: "True", False: "False"})
    t = T.table3(df)
    assert t.loc[0, "successes"] == 2
    df.loc[0, "success"] = "maybe"
    with pytest.raises(ValueError, match="success"):
        T.table3(df)


# --------------------------------------------------------------------------- Table II
def test_table2_overtaking_times_over_completed_overtakes():
    b = SPEED_BINS
    df = cases([
        (1, b[0], [{"overtake_time_0": 1.0}, {"overtake_time_0": 2.0},
                   {"overtake_time_0": 4.5, "collisions": 1}]),
        (1, b[1], [{"overtake_time_0": 3.0}, {"overtake_time_0": np.nan, "departures": 2}]),
        (1, b[2], [{"overtake_time_0": np.nan, "bound_overtake_time_0": np.nan}]),
    ], campaign="table2")
    df.loc[1, "bound_overtake_time_0"] = 0.5
    t = T.table2(df).set_index("speed_bin")
    assert list(t.index) == ["0.0-0.4", "0.4-0.8", "0.8-1.2", "1.2-1.6"]
    r = t.loc["0.0-0.4"]
    assert (r["cases"], r["overtakes"], r["clean_overtakes"], r["collision_cases"]) == (3, 3, 2, 1)
    assert r["overtake_time_mean_s"] == pytest.approx(2.5, abs=1e-12)
    assert (r["overtake_time_min_s"], r["overtake_time_max_s"]) == (1.0, 4.5)
    r = t.loc["0.4-0.8"]
    assert (r["cases"], r["overtakes"], r["departure_cases"]) == (2, 1, 1)
    assert r["overtake_rate"] == 0.5 and r["overtake_time_mean_s"] == 3.0
    r = t.loc["0.8-1.2"]
    assert r["overtakes"] == 0 and np.isnan(r["overtake_time_mean_s"])
    assert r["bound_overtakes"] == 0 and np.isnan(r["bound_time_mean_s"])
    # the unobstructed minimum-time ego on the same cases
    r = t.loc["0.0-0.4"]
    assert (r["bound_overtakes"], r["bound_time_min_s"]) == (3, 0.5)
    assert r["bound_time_mean_s"] == pytest.approx(2.5 / 3)
    assert t.loc["1.2-1.6", "cases"] == 0
    # the paper's Table II
    assert list(t["paper_mean_s"]) == [1.613, 2.312, 3.857, 13.095]
    assert list(t["paper_min_s"]) == [0.8, 1.2, 1.8, 3.5]
    assert list(t["paper_max_s"]) == [3.6, 5.2, 21.6, 36.1]
    assert not [c for c in t.columns if "_ms" in c or "wall" in c]


def test_table2_rejects_more_than_one_opponent_and_unknown_bins():
    df = cases([(2, SPEED_BINS[0], [{}])], campaign="table2")
    with pytest.raises(ValueError, match="one opponent"):
        T.table2(df)
    df = cases([(1, (0.0, 0.5), [{}])], campaign="table2")
    with pytest.raises(ValueError, match="speed bin"):
        T.table2(df)


# --------------------------------------------------------------------------- malformed input
@pytest.mark.parametrize("column", ["success", "speed_hi", "collisions", "deadlock"])
def test_table3_missing_column_names_it(column):
    df = cases([(1, SPEED_BINS[0], outcomes(1, 2))]).drop(columns=column)
    with pytest.raises(ValueError, match=rf"missing column\(s\) {column}"):
        T.table3(df)


@pytest.mark.parametrize("fn, column", [
    (T.table2, "overtake_time_0"),
    (T.solve_time_table, "planner_ms_mean"),
    (T.solve_time_table, "follow_steps"),
    (lambda d: T.ablation_table({"full": d}), "departures"),
])
def test_missing_column_names_it(fn, column):
    df = cases([(1, SPEED_BINS[0], outcomes(1, 2))]).drop(columns=column)
    with pytest.raises(ValueError, match=column):
        fn(df)


@pytest.mark.parametrize("fn", [T.table2, T.table3, T.solve_time_table,
                                lambda d: T.ablation_table({"full": d})])
def test_empty_table_is_an_error(fn):
    df = cases([(1, SPEED_BINS[0], outcomes(1, 2))]).iloc[:0]
    with pytest.raises(ValueError, match="empty"):
        fn(df)


def test_duplicated_cases_and_unknown_counts_are_errors():
    df = cases([(1, SPEED_BINS[0], outcomes(1, 2))])
    with pytest.raises(ValueError, match="duplicated"):
        T.table3(pd.concat([df, df.iloc[:1]], ignore_index=True))
    with pytest.raises(ValueError, match="n_opponents"):
        T.table3(cases([(4, SPEED_BINS[0], outcomes(1, 1))]))


def test_load_campaigns_names_make_campaigns(tmp_path):
    with pytest.raises(FileNotFoundError, match="make campaigns"):
        T.load_campaigns(tmp_path)


# --------------------------------------------------------------------------- solve times, Table I
def test_solve_time_means_are_step_weighted():
    b = SPEED_BINS[0]
    df = cases([
        (1, b, [{"planner_ms_mean": 1.0, "planner_ms_median": 1.0, "planner_ms_max": 2.0,
                 "overtake_steps": 2, "follow_steps": 1, "controller_ms_mean": 2.0},
                {"planner_ms_mean": 4.0, "planner_ms_median": 3.0, "planner_ms_max": 9.0,
                 "overtake_steps": 1, "follow_steps": 0, "controller_ms_mean": 6.0},
                {"planner_ms_mean": np.nan, "planner_ms_median": np.nan,
                 "planner_ms_max": np.nan, "overtake_steps": 0, "follow_steps": 0,
                 "controller_ms_mean": np.nan, "controller_ms_max": np.nan}]),
        (2, b, [{"planner_ms_mean": 5.0, "planner_ms_median": 5.0, "overtake_steps": 4}]),
    ])
    s = T.solve_time_table(df).set_index("n_opponents")
    r = s.loc[1]
    assert (r["cases"], r["cases_with_planner"], r["planner_steps"]) == (3, 2, 4)
    assert r["planner_ms_mean"] == pytest.approx((3 * 1.0 + 1 * 4.0) / 4, abs=1e-12)
    assert r["controller_ms_mean"] == pytest.approx((3 * 2.0 + 6.0) / 4, abs=1e-12)
    assert r["planner_ms_median_cases"] == pytest.approx(2.0)
    assert r["planner_ms_p90_cases"] == pytest.approx(1.0 + 0.9 * 2.0)
    assert r["planner_ms_max"] == 9.0
    assert r["planner_rate_hz"] == pytest.approx(1000 / 1.75)
    assert r["step_rate_hz"] == pytest.approx(1000 / (1.75 + 3.0))
    assert r["paper_planner_ms_mean"] == 39.21
    assert s.loc[2, "planner_ms_mean"] == 5.0 and s.loc[2, "paper_planner_ms_mean"] == 39.41
    assert s.loc[3, "cases"] == 0 and np.isnan(s.loc[3, "planner_ms_mean"])
    assert s.loc[3, "paper_planner_ms_mean"] == 40.23

    t1 = T.table1(s.reset_index())
    assert list(t1["publication"].iloc[:3]) == ["hewing2018cautious", "fuchs2021super",
                                                "stahl2019multilayer"]
    assert t1.loc[t1["publication"] == "Ours", "update_frequency_hz"].item() == ">25"
    assert t1.loc[t1["publication"] == "zeng2021safety", "update_frequency_hz"].item() == "<10"
    ours = t1.iloc[-1]
    assert ours["publication"] == "racepaper"
    assert ours["update_frequency_hz"] == "200"            # worst count: 1000 / 5 ms
    assert len(t1) == len(T.PAPER_TABLE1) + 1 == 14


def test_table1_needs_a_measured_rate():
    s = T.solve_time_table(cases([(1, SPEED_BINS[0], outcomes(1, 1))]))
    s["planner_rate_hz"] = np.nan
    with pytest.raises(ValueError, match="planner_rate_hz"):
        T.table1(s)
    with pytest.raises(ValueError, match="step_rate_hz"):
        T.table1(s.drop(columns="step_rate_hz"))


# --------------------------------------------------------------------------- ablation
def test_ablation_rates_and_shared_scenarios():
    b = SPEED_BINS[1]
    full = cases([(1, b, outcomes(8, 10))])
    full["overtake_time_max"] = [1.0 + 0.1 * i for i in range(10)]
    variant = full.copy()
    variant["overtake_time_max"] = [2.0] * 5 + [np.nan] * 5      # 5 races without a pass
    variant["success"] = [i < 3 for i in range(10)]
    variant.loc[0, "collisions"] = 1
    variant.loc[0, "collision_cause"] = "side_contact"
    variant.loc[2, "collisions"] = 3
    variant.loc[2, "collision_cause"] = "ego_into_opponent"
    variant.loc[1, "deadlock"] = True
    variant.loc[:3, "opp0_vx"] += 0.05                   # 4 scenarios differ from the full's
    ab = T.ablation_table({"full": full, "mpc_cbf_only": variant}).set_index("variant")
    assert list(ab.index) == ["full", "mpc_cbf_only"]
    r = ab.loc["mpc_cbf_only"]
    assert (r["cases"], r["successes"], r["collision_cases"], r["deadlocks"]) == (10, 3, 2, 1)
    assert (r["collision_ego_into_opponent"], r["collision_opponent_from_behind"],
            r["collision_side_contact"]) == (1, 0, 1)
    assert ab.loc["full", "collision_cases"] == 0
    bad = variant.copy()
    bad.loc[0, "collision_cause"] = "bad luck"
    with pytest.raises(ValueError, match="collision_cause"):
        T.ablation_table({"full": full, "x": bad})
    assert r["ci_low"] == pytest.approx(wilson(3, 10)[0], abs=1e-9)
    assert r["ci_high"] == pytest.approx(wilson(3, 10)[1], abs=1e-9)
    assert r["success_rate_minus_reference"] == pytest.approx(0.3 - 0.8)
    assert r["shared_scenarios"] == 6 and ab.loc["full", "shared_scenarios"] == 10
    # paired over cases 4-9: the variant succeeds in none, the full strategy in 4 (cases 4-7)
    assert r["shared_success_rate"] == 0.0
    assert r["reference_success_rate_on_shared"] == pytest.approx(4 / 6)
    assert ab.loc["full", "shared_success_rate"] == pytest.approx(0.8)
    # the mean longest overtake over the races with one; the full's on the shared cases 4-9
    assert r["overtake_time_mean_s"] == pytest.approx(2.0)
    assert ab.loc["full", "overtake_time_mean_s"] == pytest.approx(1.45)
    assert r["reference_overtake_time_on_shared_s"] == pytest.approx(1.0 + 0.1 * 6.5)
    with pytest.raises(ValueError, match="reference"):
        T.ablation_table({"single_region": variant})
    assert not [c for c in ab.columns if "_ms" in c or "wall" in c]


# --------------------------------------------------------------------------- writers
def test_write_table_is_byte_stable_and_complete(tmp_path):
    df = cases([(1, SPEED_BINS[0], outcomes(1, 3)), (2, SPEED_BINS[2], outcomes(2, 3))])
    t = T.table3(df)
    t.loc[0, "ci_low"] = -1e-7                           # must not come out as "-0.0000"
    a = T.write_table(t, tmp_path / "a" / "table3", T.CAPTIONS["table3"])
    b = T.write_table(t.copy(), tmp_path / "b" / "table3", T.CAPTIONS["table3"])
    for kind in ("csv", "md", "tex"):
        assert a[kind].read_bytes() == b[kind].read_bytes()
        assert a[kind].stat().st_size > 200
    csv = a["csv"].read_text()
    assert csv.splitlines()[0].startswith("track,n_opponents,speed_bin,speed_lo,speed_hi,cases")
    assert "-0.0000" not in csv and "0.3333" in csv and "\r" not in csv
    back = pd.read_csv(a["csv"])
    assert list(back.columns) == list(t.columns) and len(back) == 12
    md = a["md"].read_text()
    lines = md.splitlines()
    assert lines[0].startswith("Table: Table III") and "eq. (5)" in lines[0]
    assert "oriented-rectangle" in lines[0] and "rear is ahead" in lines[0]
    table = [ln for ln in lines if ln.startswith("|")]
    assert len(table) == 2 + 12 and all(ln.count("|") == table[0].count("|") for ln in table)
    tex = a["tex"].read_text()
    assert r"\caption{" in tex and r"\label{tab:table3}" in tex and r"n\_opponents" in tex
    assert r"95 \%" in tex
    with pytest.raises(ValueError, match="caption"):
        T.write_table(t, tmp_path / "c", "  ")
    with pytest.raises(ValueError, match="non-empty"):
        T.write_table(t.iloc[:0], tmp_path / "c", "x")


def test_markdown_formatter_escapes_and_aligns():
    df = pd.DataFrame({"name": ["a|b", "c"], "x": [1.23456, np.nan], "n": [1, 20],
                       "ok": [True, False]})
    md = T.markdown_table(df, decimals=2)
    lines = md.splitlines()
    assert lines[0] == "| name   |    x |   n | ok   |"
    assert lines[3] == "| c      |      |  20 | no   |"         # NaN: an empty cell
    assert r"a\|b" in md and "1.23" in md and "yes" in md and "no" in md
    assert lines[1].split("|")[2].strip().endswith(":")      # numeric column right-aligned
    assert not lines[1].split("|")[1].strip().endswith(":")  # text column left-aligned


# --------------------------------------------------------------------------- notebooks
def _run(papermill, name, out_dir, **params):
    return run_notebook(name, out_dir, timeout=300, **params)


TRACKS = ("m_shape_icra2022", "l_shape")


@pytest.fixture(scope="module")
def papermill():
    pm = pytest.importorskip("papermill")
    need = [SMOKE / "m_shape_icra2022" / f"{n}.csv" for n in T.CAMPAIGN_NAMES] + \
        [SMOKE / "l_shape" / f"{n}.csv" for n in ("table2", "table3")]
    if not all(f.is_file() for f in need):
        pytest.skip(f"no smoke campaigns in {SMOKE}: run `make campaigns PROFILE=smoke`")
    return pm


def test_tables_notebook_writes_every_table(papermill, tmp_path):
    out = tmp_path / "tables"
    timings = tmp_path / "timings"
    _run(papermill, "05_tables", tmp_path, campaign_dir=str(SMOKE), table_dir=str(out),
         timing_dir=str(timings), profile="smoke")
    # the deterministic tables in table_dir, the wall-clock ones (this machine's) apart
    for folder, stems in ((out, ("table2", "table3", "ablation", "table4")),
                          (timings, ("solve_time", "table1"))):
        for stem in stems:
            for ext in ("csv", "md", "tex"):
                f = folder / f"{stem}.{ext}"
                assert f.is_file() and f.stat().st_size > 300, f
    assert not list(out.glob("solve_time.*")) and not list(out.glob("table1.*"))
    t3 = pd.read_csv(out / "table3.csv")
    assert len(t3) == 24 and (t3["cases"] > 0).all()
    assert list(t3["track"].iloc[[0, 12]]) == list(TRACKS)
    assert t3["success_rate"].between(0, 1).all() and t3["bound"].between(0, 1).all()
    t2 = pd.read_csv(out / "table2.csv")
    assert len(t2) == 8 and {"bound_time_mean_s", "bound_time_min_s"} <= set(t2.columns)
    assert len(pd.read_csv(timings / "solve_time.csv")) == 6
    assert len(pd.read_csv(timings / "table1.csv")) == 14
    ab = pd.read_csv(out / "ablation.csv")
    assert {"collision_ego_into_opponent", "collision_side_contact"} <= set(ab.columns)
    # the deterministic tables are exactly what the package writes from the same inputs
    camp = {tr: T.load_campaigns(SMOKE / tr, ("table2", "table3")) for tr in TRACKS}
    ref = tmp_path / "ref"
    for stem, fn in (("table2", T.table2), ("table3", T.table3)):
        df = pd.concat([camp[tr][stem] for tr in TRACKS], ignore_index=True)
        T.write_table(fn(df), ref / stem, T.CAPTIONS[stem])
    for stem in ("table2", "table3"):
        for ext in ("csv", "md", "tex"):
            assert (out / f"{stem}.{ext}").read_bytes() == (ref / f"{stem}.{ext}").read_bytes()
    # the notebook's summary in words (racepaper.table_report), one paragraph per table
    from racepaper.table_report import describe_tables
    text = describe_tables(t2, t3, pd.read_csv(timings / "solve_time.csv"),
                           pd.read_csv(timings / "table1.csv"), ab, TRACKS, "smoke")
    for tr in TRACKS:
        assert f"Table II on {tr}" in text and f"Table III on {tr}" in text
        assert f"On {tr}, " in text and "95 % interval" in text
    assert "Ablation on m_shape_icra2022" in text and "Table I, update frequency" in text


def test_tables_notebook_names_make_campaigns_when_inputs_are_missing(papermill, tmp_path):
    with pytest.raises(papermill.PapermillExecutionError, match="make campaigns"):
        _run(papermill, "05_tables", tmp_path, campaign_dir=str(tmp_path / "none"),
             table_dir=str(tmp_path / "tables"), profile="smoke")
    assert not (tmp_path / "tables").exists()


def test_campaign_figures_notebook_writes_its_figures(papermill, tmp_path):
    _run(papermill, "06_campaign_figures", tmp_path, campaign_dir=str(SMOKE),
         fig_dir=str(tmp_path), profile="smoke")
    for stem in ("solve_time_boxplot", "success_rates", "overtaking_time_distributions",
                 "success_by_behaviour"):
        for ext in ("pdf", "png"):
            assert (tmp_path / f"{stem}.{ext}").stat().st_size > 5000


def _old_markdown_table(df, decimals, caption=None):
    """The hand-written pipe table that pandas' to_markdown (tabulate) replaced, kept here to
    compare against."""
    from racepaper.table_writers import _cell

    def esc(s):
        return str(s).replace("|", r"\|").replace("\n", " ")

    header = [esc(c) for c in df.columns]
    body = [[esc(_cell(v, decimals)) for v in row] for row in df.itertuples(index=False)]
    numeric = [pd.api.types.is_numeric_dtype(df[c]) and not pd.api.types.is_bool_dtype(df[c])
               for c in df.columns]
    width = [max([len(h), 3, *(len(r[j]) for r in body)]) for j, h in enumerate(header)]

    def line(cells):
        return "| " + " | ".join(c.rjust(w) if num else c.ljust(w)
                                 for c, w, num in zip(cells, width, numeric)) + " |"

    sep = "| " + " | ".join(("-" * (w - 1) + ":") if num else ("-" * w)
                            for w, num in zip(width, numeric)) + " |"
    text = "\n".join([line(header), sep, *(line(r) for r in body)]) + "\n"
    return f"Table: {esc(caption)}\n\n" + text if caption else text


def _pipe_cells(md):
    """(caption, header, alignment per column, rows) of a pipe table."""
    import re
    caption = md.split("\n\n")[0] if md.startswith("Table: ") else None
    rows = [r for r in md.splitlines() if r.startswith("|")]
    split = [[c.strip() for c in re.split(r"(?<!\\)\|", r)[1:-1]] for r in rows]
    return caption, split[0], ["right" if c.endswith(":") else "left" for c in split[1]], split[2:]


def test_markdown_tables_from_tabulate_read_as_the_hand_written_ones():
    from racepaper.table_writers import DECIMALS, _rounded, markdown_table
    frames = [pd.DataFrame({"track": ["a|b", "c\nd", None], "n": [1, 2, 3],
                            "rate": [0.5, np.nan, -0.00001], "ok": [True, False, True]})]
    for stem in ("table2", "table3", "ablation"):
        frames.append(pd.read_csv(ROOT / "tables" / f"{stem}.csv"))
    for df in frames:
        df = _rounded(df, DECIMALS)
        new = markdown_table(df, DECIMALS, "cap | tion")
        assert new.endswith("\n") and not new.endswith("\n\n")
        assert _pipe_cells(new) == _pipe_cells(_old_markdown_table(df, DECIMALS, "cap | tion"))


def test_check_table_names_what_is_wrong():
    ok = pd.DataFrame({"cases": [3, 4], "rate": [0.5, 1.0]})
    T.check_table("t", ok, 2, ["rate"])
    with pytest.raises(ValueError, match="t: 2 rows, expected 3"):
        T.check_table("t", ok, 3, ["rate"])
    with pytest.raises(ValueError, match=r"no case in row\(s\) \[1\]"):
        T.check_table("t", ok.assign(cases=[3, 0]), 2, ["rate"])
    with pytest.raises(ValueError, match="rate outside"):
        T.check_table("t", ok.assign(rate=[0.5, 1.2]), 2, ["rate"])
    with pytest.raises(ValueError, match="rate outside"):
        T.check_table("t", ok.assign(rate=[0.5, np.nan]), 2, ["rate"])


def test_stack_tracks_concatenates_in_track_order_and_names_a_missing_campaign():
    a = pd.DataFrame({"track": ["t1", "t1"], "case": [0, 1]})
    b = pd.DataFrame({"track": ["t2"], "case": [0]})
    both = T.stack_tracks({"t1": {"table3": a}, "t2": {"table3": b}}, "table3")
    assert both["track"].tolist() == ["t1", "t1", "t2"] and both.index.tolist() == [0, 1, 2]
    with pytest.raises(KeyError, match=r"'table2' not loaded for track\(s\) \['t2'\]"):
        T.stack_tracks({"t1": {"table2": a}, "t2": {"table3": b}}, "table2")
