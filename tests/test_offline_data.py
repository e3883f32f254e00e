"""The stored LMPC data are checked on load: damaged copies fail naming the file and the line."""

import shutil
from pathlib import Path

import pandas as pd
import pytest

from racepaper.offline import load_offline

DATA = Path(__file__).resolve().parent.parent / "data"

pytestmark = pytest.mark.skipif(not (DATA / "l_shape" / "ocp.csv").is_file(),
                                reason="no LMPC data: run `make data`")


@pytest.fixture
def copy(tmp_path):
    """A fresh copy of data/l_shape/ under tmp_path/l_shape/."""
    shutil.copytree(DATA / "l_shape", tmp_path / "l_shape")
    return tmp_path


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines(keepends=True)


def test_the_stored_data_pass_the_checks():
    for name in ("l_shape", "m_shape_icra2022"):
        d = load_offline(DATA, name, require_ocp=True)
        assert d.min_lap_time == pytest.approx(float(d.ocp["t"].iloc[-1]))


def test_laps_cut_at_a_line_end_are_an_incomplete_lap(copy):
    f = copy / "l_shape" / "laps.csv"
    lines = _lines(f)
    f.write_text("".join(lines[:1000]))
    with pytest.raises(ValueError, match=r"laps\.csv: line 1000: lap \d+ ends at s = .* "
                                         r"incomplete"):
        load_offline(copy, "l_shape")


def test_laps_cut_mid_line_name_the_file_the_line_and_the_column(copy):
    f = copy / "l_shape" / "laps.csv"
    text = f.read_text()
    f.write_text(text[:50000])
    row = text[:50000].count("\n") + 1              # the cut line, the header being line 1
    with pytest.raises(ValueError, match=rf"laps\.csv: line {row}: column \w+ must be a finite "
                                         r"number, got empty"):
        load_offline(copy, "l_shape")


@pytest.mark.parametrize("col, value, match", [
    ("vx", "abc", r"line 12: column vx must be a finite number, got 'abc'"),
    ("s", "inf", r"line 12: column s must be a finite number"),
    ("cost_to_go", "7", r"line 12: lap 0: cost_to_go 7"),
    ("t", "99.0", r"line 12: t = 99 s does not follow"),
    ("s", "-1.0", r"line 12: lap 0: s decreases"),
])
def test_a_corrupted_value_names_the_line(copy, col, value, match):
    f = copy / "l_shape" / "laps.csv"
    df = pd.read_csv(f, dtype=str)
    df.loc[10, col] = value                          # line 12 of the file
    df.to_csv(f, index=False)
    with pytest.raises(ValueError, match=match):
        load_offline(copy, "l_shape")


def test_files_that_do_not_match_each_other(copy):
    folder = copy / "l_shape"
    lt = pd.read_csv(folder / "lap_times.csv")
    lt.iloc[:-1].to_csv(folder / "lap_times.csv", index=False)
    with pytest.raises(ValueError, match=r"lap_times\.csv: line \d+: \d+ laps listed, laps\.csv "
                                         r"holds \d+"):
        load_offline(copy, "l_shape")
    lt.assign(lap_time=lt["lap_time"] + 1.0).to_csv(folder / "lap_times.csv", index=False)
    with pytest.raises(ValueError, match=r"lap_times\.csv: line 2: lap 0: lap_time .* does not "
                                         r"match"):
        load_offline(copy, "l_shape")
    lt.to_csv(folder / "lap_times.csv", index=False)
    to = pd.read_csv(folder / "time_optimal.csv")
    to.loc[5, "ey"] += 0.01
    to.to_csv(folder / "time_optimal.csv", index=False)
    with pytest.raises(ValueError, match=r"time_optimal\.csv: line 7: differs from the fastest"):
        load_offline(copy, "l_shape")


def test_a_damaged_ocp_lap_and_missing_columns(copy):
    folder = copy / "l_shape"
    f = folder / "ocp.csv"
    f.write_text("".join(_lines(f)[:200]))
    with pytest.raises(ValueError, match=r"ocp\.csv: line 200: ends at s = .* incomplete"):
        load_offline(copy, "l_shape", require_ocp=True)
    f.unlink()
    assert load_offline(copy, "l_shape").ocp is None
    with pytest.raises(FileNotFoundError, match="make data"):
        load_offline(copy, "l_shape", require_ocp=True)
    pd.read_csv(folder / "laps.csv").drop(columns="delta").to_csv(folder / "laps.csv",
                                                                  index=False)
    with pytest.raises(ValueError, match=r"laps\.csv: missing column\(s\) delta"):
        load_offline(copy, "l_shape")
