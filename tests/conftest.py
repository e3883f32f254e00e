"""Shared fixtures: tracks and models are built once per test session."""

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
