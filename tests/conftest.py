"""Shared fixtures (tracks and models built once per session) and the notebook runner."""

from pathlib import Path

import numpy as np
import pytest

from racepaper.dynamics import VehicleModel
from racepaper.track import TRACK_NAMES, Track


@pytest.fixture(scope="session")
def model():
    return VehicleModel()


@pytest.fixture(scope="session")
def tracks():
    return {name: Track.from_name(name) for name in TRACK_NAMES}


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"


def run_notebook(name, dest, /, timeout=600, **params):
    """Execute ``notebooks/<name>.ipynb`` with papermill as `make` does (kernel ``racepaper``,
    cwd ``notebooks/``) into ``dest/<name>.out.ipynb``; returns that path.  ``params`` are the
    notebook's parameters (positional-only arguments, so a parameter may be called out_dir)."""
    import papermill
    out = Path(dest) / f"{name}.out.ipynb"
    papermill.execute_notebook(str(NOTEBOOKS / f"{name}.ipynb"), str(out), parameters=params,
                               kernel_name="racepaper", cwd=str(NOTEBOOKS), progress_bar=False,
                               execution_timeout=timeout)
    return out
