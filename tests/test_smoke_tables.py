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


def test_every_cell_is_present_and_rates_are_proportions():
    t2 = pd.read_csv(TABLES / "table2.csv")
    t3 = pd.read_csv(TABLES / "table3.csv")
    assert len(t2) == len(SPEED_BINS) and (t2["cases"] > 0).all()
    assert len(t3) == 3 * len(SPEED_BINS) and (t3["cases"] > 0).all()
    assert sorted(set(t3["n_opponents"])) == [1, 2, 3]
    for t, col in ((t2, "overtake_rate"), (t3, "success_rate")):
        assert t[col].between(0, 1).all()
    assert (t3["ci_low"] <= t3["success_rate"] + 1e-9).all()
    assert (t3["success_rate"] <= t3["ci_high"] + 1e-9).all()
    ab = pd.read_csv(TABLES / "ablation.csv")
    assert ab["success_rate"].between(0, 1).all() and len(ab) == 4


def test_the_strategy_never_collides_in_the_smoke_campaigns():
    t2 = pd.read_csv(TABLES / "table2.csv")
    t3 = pd.read_csv(TABLES / "table3.csv")
    assert (t2["collision_cases"] == 0).all()
    assert (t3["collision_cases"] == 0).all()
    for name in ("table2", "table3"):
        per_case = pd.read_csv(SMOKE / "campaigns" / f"{name}.csv")
        assert (per_case["collisions"] == 0).all(), per_case.loc[per_case["collisions"] > 0, "case"]


def test_same_seed_gives_identical_table_bytes(tmp_path):
    per_case = pd.read_csv(SMOKE / "campaigns" / "table3.csv")
    n = int(per_case.groupby(["n_opponents", "speed_lo"]).size().iloc[0])
    cases = table3_cases(n, seed=int(2023))[::-1]        # reversed: order must not matter
    res = run_campaign(cases, ROOT / "data", cache_dir=None, workers=2, progress=False)
    out = T.write_table(T.table3(res.table), tmp_path / "table3", T.CAPTIONS["table3"])
    assert Path(out["csv"]).read_bytes() == (TABLES / "table3.csv").read_bytes()
