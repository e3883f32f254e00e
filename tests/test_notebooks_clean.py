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
