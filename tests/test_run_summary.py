"""The closing summary of `make figures`: stages from the executed notebooks, campaigns from
their run records (a group's campaigns counted as one run)."""

import json
from datetime import datetime, timezone

from racepaper.run_summary import summary


def _notebook(folder, name, end, duration):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.ipynb").write_text(json.dumps({"metadata": {"papermill": {
        "end_time": end, "duration": duration}}}))


def test_summary_marks_stages_and_counts_grouped_campaigns_as_one_run(tmp_path):
    nb, camp = tmp_path / "nb", tmp_path / "campaigns" / "m_shape_icra2022"
    _notebook(nb, "04_campaign_m_shape_icra2022_table3", "2026-12-20T10:00:00+00:00", 120.0)
    _notebook(nb, "04_campaign_m_shape_icra2022_ablations", "2026-12-20T12:00:00+00:00", 300.0)
    camp.mkdir(parents=True)
    for name, raced, cached, group in [("table3", 0, 1200, None),
                                       ("ablation_a", 300, 0, "ablations"),
                                       ("ablation_b", 290, 10, "ablations")]:
        (camp / f"{name}.run.json").write_text(json.dumps(
            {"campaign": name, "track": "m_shape_icra2022", "raced": raced, "cached": cached,
             **({"group": group} if group else {})}))
    since = datetime(2026, 12, 20, 10, tzinfo=timezone.utc).timestamp()
    text = summary(since + 3600, [nb], tmp_path / "campaigns", [], now=since + 7200)
    lines = text.splitlines()
    assert lines[0] == "make figures: 1 of 2 stages ran now, 3600 s wall in all"
    assert lines[1].endswith("120.0 s  up to date") and "table3" in lines[1]
    assert lines[2].endswith("ran") and "300.0 s" in lines[2]
    assert lines[3] == ("campaigns: 3 in 2 runs, 1800 cases: 590 raced, 1210 read from the "
                        "cache (at each campaign's last run)")


def test_summary_counts_rows_taken_from_identical_races(tmp_path):
    camp = tmp_path / "campaigns" / "l_shape"
    camp.mkdir(parents=True)
    for name, raced, reused, cached in [("table3", 1200, 0, 0), ("ablation_a", 100, 200, 0),
                                        ("ablation_b", 0, 0, 300)]:
        (camp / f"{name}.run.json").write_text(json.dumps(
            {"campaign": name, "track": "l_shape", "raced": raced, "reused": reused,
             "cached": cached}))
    text = summary(0.0, [], tmp_path / "campaigns", [], now=10.0)
    assert text.splitlines()[1] == (
        "campaigns: 3 in 3 runs, 1800 cases: 1300 raced, 200 taken from identical "
        "full-strategy races, 300 read from the cache (at each campaign's last run)")


def test_summary_gives_the_speed_probe_range_of_the_campaign_runs(tmp_path):
    """The probes each run recorded before and after it (``probe_ms``) give one range; runs
    from before the probe was recorded are left out of it, and with none there is no line."""
    camp = tmp_path / "campaigns" / "l_shape"
    camp.mkdir(parents=True)
    for name, probe in [("table2", [3.61, 4.02]), ("table3", [2.05, 3.9]), ("old", None)]:
        (camp / f"{name}.run.json").write_text(json.dumps(
            {"campaign": name, "track": "l_shape", "raced": 1,
             **({"probe_ms": probe} if probe else {})}))
    lines = summary(0.0, [], tmp_path / "campaigns", [], now=10.0).splitlines()
    assert lines[2].startswith("speed probe: 2.05-4.02 ms before and after the campaign runs")
    (camp / "table2.run.json").unlink()
    (camp / "table3.run.json").unlink()
    assert not any(line.startswith("speed probe") for line in
                   summary(0.0, [], tmp_path / "campaigns", [], now=10.0).splitlines())


def test_summary_names_the_probes_read_beside_another_stage(tmp_path):
    """Under ``make -jN`` a probe may be read while another notebook runs: the summary says
    which readings (by their campaign notebook's start and end) and gives the range of the
    others; with no overlap there is no such line."""
    nb, camp = tmp_path / "nb", tmp_path / "campaigns" / "l_shape"
    # the campaign ran 10:00-10:02; a figure notebook 09:59:30-10:00:30 (at its start only)
    _notebook(nb, "04_campaign_l_shape_table3", "2026-12-20T10:02:00+00:00", 120.0)
    _notebook(nb, "03_overtaking", "2026-12-20T10:00:30+00:00", 60.0)
    _notebook(nb, "04_campaign_l_shape_table2", "2026-12-20T10:05:00+00:00", 60.0)
    camp.mkdir(parents=True)
    for name, probe in [("table3", [5.1, 2.4]), ("table2", [2.6, 2.5])]:
        (camp / f"{name}.run.json").write_text(json.dumps(
            {"campaign": name, "track": "l_shape", "raced": 1, "probe_ms": probe}))
    lines = summary(0.0, [nb], tmp_path / "campaigns", [], now=10.0).splitlines()
    i = next(j for j, line in enumerate(lines) if line.startswith("speed probe"))
    assert lines[i].startswith("speed probe: 2.40-5.10 ms")
    assert lines[i + 1] == ("  of those, 5.10 ms read while another stage ran (03_overtaking); "
                            "with none beside: 2.40-2.60 ms")
    (nb / "03_overtaking.ipynb").unlink()
    lines = summary(0.0, [nb], tmp_path / "campaigns", [], now=10.0).splitlines()
    assert not any("another stage" in line for line in lines)
