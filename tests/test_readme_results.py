"""The README's measured tables are written from the committed tables, never retyped."""

from pathlib import Path

import pytest

from racepaper.readme_results import (BEGIN, BENCH_BEGIN, BENCH_END, END, LAPS_BEGIN, LAPS_END,
                                      render, render_laps, update, update_laps)

ROOT = Path(__file__).resolve().parent.parent


def test_the_readme_holds_exactly_what_the_committed_tables_give():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    i, j = text.index(BEGIN), text.index(END)
    assert text[i + len(BEGIN) + 1:j] == render(ROOT / "tables"), \
        "README results differ from tables/*.csv: run `make tables` (or python -m " \
        "racepaper.readme_results README.md tables)"


def test_update_fills_the_block_and_changes_nothing_else(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\nbefore\n{BEGIN}\nstale numbers\n{END}\nafter\n", encoding="utf-8")
    assert update(readme, ROOT / "tables") is True
    text = readme.read_text(encoding="utf-8")
    assert text.startswith("# x\n\nbefore\n" + BEGIN + "\n") and text.endswith(END + "\nafter\n")
    assert "stale numbers" not in text and "| Table III, `m_shape_icra2022` |" in text
    assert update(readme, ROOT / "tables") is False          # same tables: same bytes


def test_a_readme_without_the_block_is_refused_and_left_alone(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("no markers\n", encoding="utf-8")
    with pytest.raises(ValueError, match="no .* block to fill"):
        update(readme, ROOT / "tables")
    assert readme.read_text(encoding="utf-8") == "no markers\n"


def test_the_readme_laps_are_the_stored_data_and_its_bench_block_is_generated():
    """The lap-time block is what data/ gives (written by `make tables`); the bench block is a
    full-profile `make bench` report, not an empty or hand-written one."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    if not (ROOT / "data" / "l_shape" / "lap_times.csv").is_file():
        pytest.skip("no LMPC data: run `make data`")
    i, j = text.index(LAPS_BEGIN), text.index(LAPS_END)
    assert text[i + len(LAPS_BEGIN) + 1:j] == render_laps(ROOT / "data"), \
        "README lap times differ from data/: run `make tables`"
    i, j = text.index(BENCH_BEGIN), text.index(BENCH_END)
    block = text[i + len(BENCH_BEGIN) + 1:j]
    assert block.startswith("`make bench` (full profile) at "), "run `make bench`"
    assert "| `race_step_ms` |" in block and "| `mpc_cbf_ms_n3` |" in block


def test_render_laps_reads_every_track_and_refuses_an_empty_folder(tmp_path):
    with pytest.raises(ValueError, match="no <track>/lap_times.csv"):
        render_laps(tmp_path)
    (tmp_path / "l_shape").mkdir()
    (tmp_path / "l_shape" / "lap_times.csv").write_text(
        "lap,controller,lap_time\n0,pid,20.0\n1,mpc,19.0\n2,lmpc,6.0\n3,lmpc,5.0\n4,lmpc,5.2\n",
        encoding="utf-8")
    (tmp_path / "l_shape" / "ocp.csv").write_text("t\n0.0\n4.0\n", encoding="utf-8")
    md = render_laps(tmp_path)
    # best 5.0 against 4.0: a 25 % gap; 5.2 after a best of 5.0: the worst slow-down 0.20
    assert "| `l_shape` | 20.00, 19.00 | 6.00, 5.00, 5.20 | 5.00 | 4.00 | 25.0 % | 0.20 |" in md
    readme = tmp_path / "README.md"
    readme.write_text(f"{LAPS_BEGIN}\n{LAPS_END}\n", encoding="utf-8")
    assert update_laps(readme, tmp_path) is True and update_laps(readme, tmp_path) is False
