"""The registry declares tracks, profiles and campaigns once; the Makefile, the campaign
engine and the tables read it.  Adding a campaign (or a track) is one edit there."""

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from racepaper import registry as R
from racepaper import tables as T
from racepaper.campaign import campaign_cases
from racepaper.strategy import VARIANTS
from racepaper.track import PAPER_TRACK, TRACK_NAMES

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "data"


def test_every_strategy_variant_is_an_ablation_in_table_order():
    assert ("full",) + R.ABLATION_VARIANTS == tuple(VARIANTS)
    assert T.ABLATION_VARIANTS == tuple(VARIANTS)
    assert T.CAMPAIGN_NAMES == ("table2", "table3") + tuple(
        f"ablation_{v}" for v in R.ABLATION_VARIANTS) + ("table4",)
    assert R.DATA_TRACKS == TRACK_NAMES and R.TABLE_TRACKS[0] == PAPER_TRACK


def _make_vars(words):
    """The values a Makefile gets from the registry's words (:= and +=)."""
    out = {}
    for w in words:
        if "+=" in w:
            k, v = w.split("+=", 1)
            out[k] = (out.get(k, "") + " " + v).strip()
        else:
            k, v = w.split(":=", 1)
            out[k] = v
    return out


def test_the_makefile_reads_the_registry():
    printed = subprocess.run([sys.executable, "-I", "src/racepaper/registry.py", "make"],
                             cwd=ROOT, check=True, capture_output=True, text=True).stdout
    v = _make_vars(printed.split())
    assert v["PROFILES"].split() == list(R.PROFILES)
    assert v["TRACKS"].split() == list(TRACK_NAMES)
    assert v["CAMPAIGN_RUNS"].split()[:4] == [f"{t}/{n}" for n in ("table2", "table3")
                                              for t in R.TABLE_TRACKS]
    assert len(v["CAMPAIGN_RUNS"].split()) == 2 * len(R.TABLE_TRACKS) + len(R.ABLATION_VARIANTS) + 1
    assert v["CAMPAIGN_RUNS"].split()[-1] == f"{PAPER_TRACK}/table4"
    assert v["PER_CELL_table3_full"] == "100" and v["SEED_table2"] == "2022"
    assert v["N_LMPC_LAPS_full"] == "15" and v["N_LMPC_LAPS_smoke"] == "4"
    # make itself: the campaign recipes are the registry's runs
    res = subprocess.run(["make", "-n", "-B", "campaigns", "PROFILE=smoke"], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    # one papermill run per campaign outside a group, one per group (the ablations)
    groups = R.campaign_groups()
    assert list(groups) == ["ablations"]
    assert groups["ablations"] == tuple(f"ablation_{a}" for a in R.ABLATION_VARIANTS)
    assert v["CAMPAIGN_GROUPS"].split() == [f"{PAPER_TRACK}/ablations"]
    assert v["GROUP_ablations"].split() == list(groups["ablations"])
    alone = [r for r in v["CAMPAIGN_RUNS"].split() if r.split("/")[1] not in groups["ablations"]]
    assert res.stdout.count("04_campaign.ipynb build/") == len(alone) + 1
    assert res.stdout.count("-y \"campaigns: [ablation_mpc_cbf_only, ") == 1
    for run in alone:
        assert f"04_campaign_{run.replace('/', '_')}.ipynb" in res.stdout


def test_a_group_runs_on_one_set_of_tracks_and_names_no_campaign():
    odd = R.CampaignSpec("ablation_l", "table3", "paper", (("full", 1), ("smoke", 1)), 7,
                         ("l_shape",), group="ablations")
    with pytest.raises(ValueError, match="different tracks"):
        R.make_vars(R.CAMPAIGNS + (odd,))
    clash = R.CampaignSpec("table9", "table3", "paper", (("full", 1), ("smoke", 1)), 7,
                           (PAPER_TRACK,), group="table2")
    with pytest.raises(ValueError, match="names no campaign"):
        R.campaign_groups(R.CAMPAIGNS + (clash,))


def test_adding_a_campaign_is_one_entry():
    extra = R.CampaignSpec("table3_single_region_l", "table3", "single_region",
                           (("full", 10), ("smoke", 1)), 7, ("l_shape",))
    campaigns = R.CAMPAIGNS + (extra,)
    v = _make_vars(R.make_vars(campaigns))
    assert "l_shape/table3_single_region_l" in v["CAMPAIGN_RUNS"].split()
    assert v["PER_CELL_table3_single_region_l_smoke"] == "1"
    assert v["SEED_table3_single_region_l"] == "7"
    assert R.campaign_names("l_shape", campaigns)[-1] == "table3_single_region_l"
    if (DATA / "l_shape" / "laps.csv").is_file():
        cases = campaign_cases("table3_single_region_l", 1, track="l_shape", data_dir=DATA,
                               campaigns=campaigns)
        assert len(cases) == 12 and {c.variant for c in cases} == {"single_region"}
        assert {c.seed for c in cases} == {c.seed for c in campaign_cases(
            "table3", 1, 7, track="l_shape", data_dir=DATA)}       # same draws as its seed
    with pytest.raises(ValueError, match="runs on l_shape, not on 'm_shape_icra2022'"):
        campaign_cases("table3_single_region_l", 1, track=PAPER_TRACK, data_dir=DATA,
                       campaigns=campaigns)


def test_bad_registry_entries_fail_clearly():
    with pytest.raises(ValueError, match="unknown campaign 'table5'"):
        R.campaign("table5")
    spec = replace(R.campaign("table2"), per_cell=(("full", 100),))
    with pytest.raises(ValueError, match="no size for profile 'smoke'"):
        spec.cases_per_cell("smoke")
    with pytest.raises(ValueError, match="not one make word"):
        R.make_vars((replace(spec, name="two words", per_cell=(("full", 1), ("smoke", 1))),))
    with pytest.raises(ValueError, match="unknown kind"):
        campaign_cases("x", 1, track="l_shape", data_dir=DATA,
                       campaigns=(replace(spec, name="x", kind="table9", tracks=("l_shape",)),))


def test_editing_the_registry_keeps_the_cache(tmp_path):
    import shutil
    from racepaper.campaign import code_fingerprint
    from racepaper.sources import PACKAGE_DIR
    pkg = tmp_path / "racepaper"
    shutil.copytree(PACKAGE_DIR, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    before = code_fingerprint(tmp_path, "l_shape", package_dir=pkg)
    with open(pkg / "registry.py", "a") as fh:
        fh.write("\n# 50 cases per cell instead\n")
    assert code_fingerprint(tmp_path, "l_shape", package_dir=pkg) == before
