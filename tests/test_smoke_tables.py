"""The smoke profile's tables, as `make test` regenerates them first (`make smoke-tables`).

Checks what CI must guarantee: every cell present, rates in [0, 1] inside their Wilson
intervals, zero collisions for the strategy (Tables II and III), and the same seed gives the
same CSV bytes (Table III raced again here, in another order, on another engine, no cache).
"""

from pathlib import Path

import pandas as pd
import pytest

from racepaper import tables as T
from racepaper.campaign import SPEED_BINS, run_campaign, table3_cases

ROOT = Path(__file__).resolve().parent.parent
SMOKE = ROOT / "build" / "smoke"
TABLES = SMOKE / "tables"

pytestmark = pytest.mark.skipif(not (TABLES / "table3.csv").is_file(),
                                reason="no smoke tables: run `make smoke-tables` (make test does)")


TRACKS = ("m_shape_icra2022", "l_shape")


def test_every_cell_is_present_and_rates_are_proportions():
    t2 = pd.read_csv(TABLES / "table2.csv")
    t3 = pd.read_csv(TABLES / "table3.csv")
    assert len(t2) == 2 * len(SPEED_BINS) and (t2["cases"] > 0).all()
    assert len(t3) == 2 * 3 * len(SPEED_BINS) and (t3["cases"] > 0).all()
    assert list(dict.fromkeys(t3["track"])) == list(TRACKS)
    assert sorted(set(t3["n_opponents"])) == [1, 2, 3]
    for t, col in ((t2, "overtake_rate"), (t3, "success_rate"), (t3, "bound")):
        assert t[col].between(0, 1).all()
    assert (t3["ci_low"] <= t3["success_rate"] + 1e-9).all()
    assert (t3["success_rate"] <= t3["ci_high"] + 1e-9).all()
    ab = pd.read_csv(TABLES / "ablation.csv")
    assert ab["success_rate"].between(0, 1).all() and len(ab) == len(T.ABLATION_VARIANTS) == 24


def test_no_success_above_the_physical_bound():
    """Case by case: a race the ego won, the unobstructed ego on the minimum-lap-time lap
    wins too (nothing is faster than that lap, and nothing is in its way)."""
    for tr in TRACKS:
        per_case = pd.read_csv(SMOKE / "campaigns" / tr / "table3.csv")
        won = per_case["success"].astype(bool)
        assert per_case.loc[won, "bound_success"].astype(bool).all(), \
            per_case.loc[won & ~per_case["bound_success"].astype(bool), "case"].tolist()


def test_the_strategy_never_collides_in_the_smoke_campaigns():
    t2 = pd.read_csv(TABLES / "table2.csv")
    t3 = pd.read_csv(TABLES / "table3.csv")
    assert (t2["collision_cases"] == 0).all()
    assert (t3["collision_cases"] == 0).all()
    for tr in TRACKS:
        for name in ("table2", "table3"):
            per_case = pd.read_csv(SMOKE / "campaigns" / tr / f"{name}.csv")
            assert (per_case["collisions"] == 0).all(), \
                per_case.loc[per_case["collisions"] > 0, "case"]


def test_same_seed_gives_identical_table_bytes(tmp_path):
    cases = []
    for tr in TRACKS:
        per_case = pd.read_csv(SMOKE / "campaigns" / tr / "table3.csv")
        n = int(per_case.groupby(["n_opponents", "speed_lo"]).size().iloc[0])
        cases += table3_cases(n, seed=2023, track=tr, data_dir=ROOT / "data")
    res = run_campaign(cases[::-1], ROOT / "data", cache_dir=None, workers=2,
                       progress=False)                  # reversed: order must not matter
    out = T.write_table(T.table3(res.table), tmp_path / "table3", T.CAPTIONS["table3"])
    assert Path(out["csv"]).read_bytes() == (TABLES / "table3.csv").read_bytes()
