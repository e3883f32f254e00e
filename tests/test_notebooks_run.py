"""The notebooks run end to end through papermill (small parameters), as `make figures` runs them."""


import pandas as pd
import pytest

from conftest import run_notebook as _run

papermill = pytest.importorskip("papermill")


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("data")
    _run("00_offline_lmpc", d, track_name="l_shape", n_lmpc_laps=2, seed=1, ocp_ds=0.2,
         data_dir=str(d), profile="smoke")
    return d


def test_offline_notebook_writes_the_lmpc_data(data_dir):
    folder = data_dir / "l_shape"
    for name in ("laps.csv", "lap_times.csv", "time_optimal.csv", "ocp.csv"):
        assert (folder / name).stat().st_size > 0
    lt = pd.read_csv(folder / "lap_times.csv")
    assert list(lt["controller"]) == ["pid", "mpc", "lmpc", "lmpc"]
    ocp = pd.read_csv(folder / "ocp.csv")
    assert 0 < ocp["t"].iloc[-1] < lt["lap_time"].min()   # the limit is below every lap


def test_offline_notebook_rejects_a_bad_track(tmp_path):
    with pytest.raises(papermill.PapermillExecutionError, match="unknown track"):
        _run("00_offline_lmpc", tmp_path, track_name="monza", data_dir=str(tmp_path))
    assert not any(tmp_path.glob("*/laps.csv"))


def test_tracking_notebook_writes_its_figures(tmp_path):
    _run("01_tracks_and_tracking", tmp_path, fig_dir=str(tmp_path), profile="smoke")
    for stem in ("tracks", "tracking_lap"):
        for ext in ("pdf", "png"):
            assert (tmp_path / f"{stem}.{ext}").stat().st_size > 1000


def test_lmpc_notebook_writes_its_figures(data_dir, tmp_path):
    _run("02_lmpc", tmp_path, track_name="l_shape", lap=3, step=20, tracks=["l_shape"],
         data_dir=str(data_dir), fig_dir=str(tmp_path), profile="smoke")
    for stem in ("lmpc_illustration", "lmpc_lap_times"):
        for ext in ("pdf", "png"):
            assert (tmp_path / f"{stem}.{ext}").stat().st_size > 1000
