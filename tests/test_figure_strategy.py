"""Fig. 2 (the strategy diagram) is drawn by code, each block named after the object that
implements it: every name it shows must exist, so the diagram cannot drift from the code."""

import importlib

import matplotlib
import pytest

matplotlib.use("Agg")

from matplotlib.patches import FancyBboxPatch  # noqa: E402

from racepaper.figures.strategy import ARROWS, BLOCKS, plot_strategy_diagram  # noqa: E402


def _resolve(dotted: str):
    module, name = dotted.rsplit(".", 1)
    return getattr(importlib.import_module(f"racepaper.{module}"), name)


@pytest.mark.parametrize("block", BLOCKS, ids=[b.key for b in BLOCKS])
def test_every_block_names_an_object_that_exists(block):
    for part in block.implementation.split(" / "):       # "module.Name", one or two
        assert callable(_resolve(part)), part


def test_the_diagram_draws_every_block_and_arrow():
    fig = plot_strategy_diagram()
    ax = fig.axes[0]
    boxes = [p for p in ax.patches if isinstance(p, FancyBboxPatch)]
    assert len(boxes) == len(BLOCKS)
    texts = {t.get_text() for t in ax.texts}
    for b in BLOCKS:
        assert b.title in texts and f"racepaper.{b.implementation}" in texts
    assert {a[2] for a in ARROWS if a[2]} <= texts
    # the paper's two branches and the feedback from the vehicles are there
    keys = {(a, b) for a, b, _ in ARROWS}
    assert {("strategy", "lmpc"), ("strategy", "bezier"), ("qps", "mpccbf"),
            ("sim", "range")} <= keys


def test_an_arrow_to_a_missing_block_is_refused():
    with pytest.raises(ValueError, match="unknown blocks"):
        plot_strategy_diagram(arrows=ARROWS + (("lmpc", "nowhere", ""),))
