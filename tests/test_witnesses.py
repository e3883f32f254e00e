"""The witnesses: a full-strategy race judges, at every step, whether a variant with one field
changed would have decided otherwise, and a campaign takes the full strategy's row for a
variant's race it shows identical (:meth:`RacingStrategy.divergences`,
``run_campaign(reference=)``)."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from racepaper.campaign import deterministic_columns, run_campaign, run_case, table3_cases
from racepaper.planning.trajectory import WITNESSED_CHANGES
from racepaper.strategy import VARIANTS, WITNESSES
from racepaper.track import PAPER_TRACK

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "data"

needs_data = pytest.mark.skipif(not (DATA / PAPER_TRACK / "laps.csv").is_file(),
                                reason="no LMPC data: run `make data`")

#: Columns that name the race, not what happened in it.
_NAMING = ("campaign", "variant", "identical_variants", "reused_from", "steps", "wall_s")


def _same_race(a: dict, b: dict) -> bool:
    keys = [k for k in deterministic_columns(pd.DataFrame([a])) if k not in _NAMING]
    if sorted(keys) != sorted(k for k in deterministic_columns(pd.DataFrame([b]))
                              if k not in _NAMING):
        return False
    return all(a[k] == b[k] or (isinstance(a[k], float) and isinstance(b[k], float)
                                and np.isnan(a[k]) and np.isnan(b[k])) for k in keys)


def test_each_witnessed_variant_is_the_full_strategy_with_its_one_change():
    """The witness of a variant judges exactly the change :data:`VARIANTS` makes: one field,
    of the part the witness watches, to the value it names."""
    parts = {"planner": 1, "strategy": 2, "controller": 3}
    assert set(WITNESSES) <= set(VARIANTS)
    for variant, (part, change) in WITNESSES.items():
        use_planner, *changes = VARIANTS[variant]
        assert use_planner is True
        if part == "margins":        # the planner's and the barrier's slow margins together
            assert change == "margin_slow=None"
            assert changes == [{"separation_margin_slow": None}, {}, {"margin_slow": None}]
            continue
        field, value = change.split("=")
        for i, ch in enumerate(changes, start=1):
            if i != parts[part]:
                assert ch == {}, (variant, ch)
                continue
            assert list(ch) == [field], (variant, ch)
            named = {"inf": float("inf"), "False": False, "width": "width", "None": None}
            want = named[value] if value in named else float(value)
            assert ch[field] == want, (variant, ch)
        if part == "planner":
            assert change in WITNESSED_CHANGES


@needs_data
@pytest.mark.slow
def test_a_variant_the_full_race_shows_identical_races_the_same_bit_for_bit():
    """Six races of the paper's track (two and three opponents at 0.8-1.6 m/s, development
    seed 7, where the strategy follows, keeps passes and iterates its SQP): every variant a
    full race names in ``identical_variants`` gives the same row when raced; and the
    witnesses are not empty claims (some variant differs in some race, some is identical)."""
    cases = table3_cases(1, seed=7, counts=(2, 3), bins=[(0.8, 1.2), (1.2, 1.6)],
                         track=PAPER_TRACK, data_dir=DATA)
    shown = differs = 0
    for case in cases:
        full = run_case(case, DATA)
        named = [v for v in full["identical_variants"].split(";") if v]
        assert all(v in WITNESSES for v in named)
        differs += len(WITNESSES) - len(named)
        for variant in named:
            row = run_case(replace(case, variant=variant, campaign=f"ablation_{variant}"), DATA)
            assert _same_race(full, row), (case.index, variant)
            shown += 1
    assert shown > 0 and differs > 0


@needs_data
def test_follow_margin_witness_counts_the_steps_the_margin_changes_the_speed():
    """Behind a car 1.5 m ahead in the lane the follow speed depends on the margin: the
    witness counts that step; with the margin 0 already there is nothing to witness."""
    from racepaper.campaign import _racer
    racer, _ = _racer(PAPER_TRACK, "full", str(DATA))
    racer.reset()
    x = np.array([3.0, 0.0, 0.0, 0.0, 10.0, 0.0])
    near = np.array([[11.5, 0.0, 1.0]])
    racer._follow_reference(x, near)
    assert racer.divergences()["no_follow_margin"] == 1
    saved = racer.follow_margin
    try:
        racer.follow_margin = 0.0
        racer._follow_reference(x, near)
        assert racer.divergences()["no_follow_margin"] == 1
    finally:
        racer.follow_margin = saved
        racer.reset()
    assert racer.divergences()["no_follow_margin"] == 0


@needs_data
def test_a_campaign_takes_the_rows_of_races_its_reference_shows_identical(tmp_path):
    """An ablation of ``no_keep_pass`` with Table III's races as reference: the cases the
    full strategy's rows show identical are not raced, their rows equal the raced ones but
    for ``reused_from``; a reference not in its cache, or a variant no race witnesses, is
    raced."""
    kw = dict(seed=11, counts=(1,), track="l_shape", data_dir=DATA)
    ref = table3_cases(1, **kw)
    full = run_campaign(ref, DATA, cache_dir=tmp_path / "table3", workers=1, progress=False)
    assert full.table["reused_from"].eq("").all()
    cases = table3_cases(1, variant="no_keep_pass", **kw)
    got = run_campaign(cases, DATA, workers=1, progress=False,
                       reference=(ref, tmp_path / "table3"))
    raced = run_campaign(cases, DATA, workers=1, progress=False)
    n_shown = int(full.table["identical_variants"].str.split(";").map(
        lambda v: "no_keep_pass" in v).sum())
    assert n_shown > 0
    assert got.n_reused == n_shown and got.n_computed == len(cases) - n_shown
    assert got.reused_counts == {("l_shape", "ablation_no_keep_pass"): n_shown}
    assert got.run_counts == {("l_shape", "ablation_no_keep_pass"): (len(cases) - n_shown, 0)}
    taken = got.table["reused_from"] != ""
    assert int(taken.sum()) == n_shown
    assert (got.table.loc[taken, "reused_from"]
            == [f"table3:{i}" for i in got.table.loc[taken, "case"]]).all()
    assert list(got.table.columns) == list(raced.table.columns)
    assert list(got.table.dtypes) == list(raced.table.dtypes)
    cols = deterministic_columns(got.table)
    assert "reused_from" not in cols
    pd.testing.assert_frame_equal(got.table[cols], raced.table[cols])
    assert set(got.steps["case"]) == set(got.table.loc[~taken, "case"])
    # no cache to take from, or a variant no race witnesses: every case raced
    miss = run_campaign(cases, DATA, workers=1, progress=False,
                        reference=(ref, tmp_path / "elsewhere"))
    assert miss.n_reused == 0 and miss.n_computed == len(cases)
    paper = table3_cases(1, variant="paper", **kw)[:1]
    assert run_campaign(paper, DATA, workers=1, progress=False,
                        reference=(ref, tmp_path / "table3")).n_reused == 0


@needs_data
@pytest.mark.parametrize("reference, match", [
    (42, "expected \\(list of Case, cache folder\\)"),
    (("not cases", "x"), "not full-strategy Cases"),
])
def test_bad_reference_stops_with_a_clear_message(tmp_path, reference, match):
    cases = table3_cases(1, seed=11, counts=(1,), track="l_shape", data_dir=DATA)[:1]
    with pytest.raises(ValueError, match=match):
        run_campaign(cases, DATA, workers=1, progress=False, reference=reference)


@needs_data
def test_constant_margins_witness_counts_the_steps_below_the_margins_full_speed():
    """The slow-speed margins change nothing at a step where the ego is fast enough for
    both margins' full value; a slower step is counted (whatever the strategy then runs)."""
    from racepaper.campaign import _racer
    from racepaper.experiments import flying_start
    from racepaper.sim import RaceState
    racer, data = _racer(PAPER_TRACK, "full", str(DATA))
    v_full = max(racer.planner.params.slow_margin_speeds[1],
                 racer.controller.params.slow_margin_speeds[1])
    x = flying_start(data)
    racer.reset()
    for vx, counted in ((v_full + 0.5, 0), (v_full, 0), (v_full - 0.5, 1)):
        x[0] = vx
        racer.control(RaceState(t=0.0, x=x.copy(), track=racer.track, opponents=()))
        assert racer.divergences()["constant_margins"] == counted, vx
    racer.reset()
    assert racer.divergences()["constant_margins"] == 0
