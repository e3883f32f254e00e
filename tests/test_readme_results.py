"""The README's measured tables are written from the committed tables, never retyped."""

from pathlib import Path

import pytest

from racepaper.readme_results import BEGIN, END, render, update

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
