"""Committed notebooks must be clean: no outputs, no execution counts, papermill-parameterized.

Run `make strip` to clean them. The project must ship notebooks, so having none is a failure.
"""

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK_DIR = ROOT / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))


# With no notebooks, a single None case that fails (an empty parametrization would only skip).
@pytest.mark.parametrize(
    "path", NOTEBOOKS or [None], ids=[p.name for p in NOTEBOOKS] or ["no-notebooks"]
)
def test_notebook_is_clean(path):
    if path is None:
        pytest.fail(f"no notebooks found in {NOTEBOOK_DIR}: the project must ship its notebooks")
    nb = json.loads(path.read_text(encoding="utf-8"))
    cells = nb.get("cells", [])
    assert cells, f"{path.name}: notebook has no cells"
    assert cells[0].get("cell_type") == "markdown", (
        f"{path.name}: the first cell must be markdown (title/description), "
        f"got {cells[0].get('cell_type')!r}"
    )

    problems = []
    code_cells = [(i, c) for i, c in enumerate(cells) if c.get("cell_type") == "code"]
    for i, cell in code_cells:
        if cell.get("outputs") != []:
            problems.append(f"cell {i}: has outputs")
        if cell.get("execution_count") is not None:
            problems.append(f"cell {i}: execution_count={cell.get('execution_count')!r}")
    assert not problems, f"{path.name} is not stripped (run `make strip`): " + "; ".join(problems)

    tagged = [i for i, c in code_cells if "parameters" in c.get("metadata", {}).get("tags", [])]
    assert tagged, f"{path.name}: no code cell tagged 'parameters' (needed by papermill -p)"


def _source(cell):
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else src


def test_make_strip_clears_what_the_hand_written_stripper_cleared(tmp_path):
    """`make strip` runs `jupyter nbconvert --clear-output`: on an executed copy it leaves the
    committed notebook (sources, metadata, no outputs, no execution counts), as the stripper it
    replaced did."""
    import subprocess
    import sys
    src = NOTEBOOK_DIR / "05_tables.ipynb"
    nb = json.loads(src.read_text(encoding="utf-8"))
    dirty = json.loads(src.read_text(encoding="utf-8"))
    for i, cell in enumerate(dirty["cells"]):
        if cell["cell_type"] == "code":
            cell["execution_count"] = i + 1
            cell["outputs"] = [{"name": "stdout", "output_type": "stream", "text": ["x\n"]}]
    path = tmp_path / "dirty.ipynb"
    path.write_text(json.dumps(dirty), encoding="utf-8")
    subprocess.run([sys.executable, "-m", "jupyter", "nbconvert", "--clear-output", "--inplace",
                    "--log-level=WARN", str(path)], check=True)
    clean = json.loads(path.read_text(encoding="utf-8"))
    assert [_source(c) for c in clean["cells"]] == [_source(c) for c in nb["cells"]]
    assert [c["cell_type"] for c in clean["cells"]] == [c["cell_type"] for c in nb["cells"]]
    for c in clean["cells"]:
        if c["cell_type"] == "code":
            assert c["outputs"] == [] and c["execution_count"] is None
    assert [c.get("metadata", {}).get("tags") for c in clean["cells"]] == \
        [c.get("metadata", {}).get("tags") for c in nb["cells"]]
