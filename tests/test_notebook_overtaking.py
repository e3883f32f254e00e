"""notebooks/03_overtaking.ipynb runs end to end through papermill and writes every figure.

It races on the repository's offline data (`make data`) on the notebook's default track, the
paper's (`m_shape_icra2022`): skipped when its `laps.csv` is missing.  The smoke profile only
shortens the GIF.
"""

import json
from pathlib import Path

import pytest
from conftest import run_notebook

papermill = pytest.importorskip("papermill")

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "data"

STEMS = ("strategy_diagram", "overtake_snapshots_curve", "overtake_snapshots_straight",
         "planner_candidates",
         "bezier_control_points", "bezier_corner_case", "speed_ey_three_opponents")


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    laps = DATA / "m_shape_icra2022" / "laps.csv"
    if not laps.is_file():
        pytest.skip(f"{laps} is missing: run `make data` first")
    out_dir = tmp_path_factory.mktemp("overtaking")
    out = run_notebook("03_overtaking", out_dir, data_dir=str(DATA), fig_dir=str(out_dir),
                       profile="smoke")
    return out_dir, json.loads(out.read_text(encoding="utf-8"))


def test_overtaking_notebook_writes_every_figure(executed):
    out_dir, _ = executed
    for stem in STEMS:
        for ext in ("pdf", "png"):
            path = out_dir / f"{stem}.{ext}"
            assert path.is_file(), f"{path.name} was not written"
            assert path.stat().st_size > 1000, f"{path.name} is only {path.stat().st_size} bytes"
    for name in ("overtake.gif", "overtake_block.gif"):
        gif = out_dir / name
        assert gif.is_file() and gif.stat().st_size > 1000, name


def test_overtaking_gif_is_an_animation(executed):
    from PIL import Image

    out_dir, _ = executed
    with Image.open(out_dir / "overtake.gif") as im:
        assert im.n_frames >= 2            # smoke: at most 15 frames, but more than one


def test_overtaking_notebook_prints_the_comparison(executed):
    _, nb = executed
    text = "".join("".join(o.get("text", "")) for c in nb["cells"] if c["cell_type"] == "code"
                   for o in c.get("outputs", []) if o.get("name") == "stdout")
    for needle in ("collisions", "planner time, 1 in range", "Fig. 6"):
        assert needle in text, f"the notebook's output lacks {needle!r}"
