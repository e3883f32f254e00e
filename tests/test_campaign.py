"""The campaign engine: seeded cases, local processes = serial = Dask, cache and resume."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import run_notebook

from racepaper.campaign import (deterministic_columns, run_campaign, table2_cases, table3_cases,
                                wilson_interval)

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "data"

needs_data = pytest.mark.skipif(not (DATA / "l_shape" / "laps.csv").is_file(),
                                reason="no LMPC data: run `make data`")


def _cases():
    # 4 one-opponent cases on l_shape, one per bin
    return table3_cases(1, seed=11, counts=(1,), track="l_shape", data_dir=DATA)


def _det(table):
    return table[deterministic_columns(table)].reset_index(drop=True)


@pytest.mark.parametrize("kwargs, match", [
    (dict(bins=[(0.8, 0.4)]), "inverted"),
    (dict(bins=[(-0.2, 0.4)]), "negative"),
    (dict(n_per_cell=-3), "non-negative integer"),
    (dict(n_per_cell="10"), "non-negative integer"),
    (dict(track="monza"), "unknown track"),
    (dict(variant="magic"), "unknown variant"),
    (dict(start=(15.0, 5.0)), "start range"),
])
def test_bad_input_stops_with_one_clear_message(kwargs, match):
    with pytest.raises(ValueError, match=match):
        table3_cases(**dict(dict(data_dir=DATA), **kwargs))


@needs_data
def test_cases_are_seeded_per_cell():
    a, b = (table3_cases(n, seed=5, track="l_shape", data_dir=DATA) for n in (2, 3))
    assert a == table3_cases(2, seed=5, track="l_shape", data_dir=DATA)
    assert [c.opponents for c in a[:2]] == [c.opponents for c in b[:2]]   # first of cell 0
    assert a[2].opponents == b[3].opponents                                 # first of cell 1
    assert all(c.speed_bin[0] <= o[2] <= c.speed_bin[1] for c in b for o in c.opponents)
    t2 = table2_cases(3, seed=5, track="l_shape", data_dir=DATA)
    assert all(10 <= o[0] <= 30 and c.stop == "overtake" for c in t2 for o in c.opponents)
    # the paper's track is the default
    assert {c.track for c in table3_cases(1, seed=5, data_dir=DATA)} == {"m_shape_icra2022"}


@needs_data
def test_drawn_cases_are_physically_possible_and_count_their_redraws():
    """No two cars' rectangles overlap at the start or at any 0.1 s step up to 1.5 minimum lap
    times, driving as drawn; the redraws are counted (slow, crowded cells need some)."""
    from racepaper.experiments import first_overlap
    from racepaper.offline import load_offline
    from racepaper.sim import Opponent
    from racepaper.track import Track

    redraws = 0
    for name in ("l_shape", "m_shape_icra2022"):
        track = Track.from_name(name)
        horizon = 1.5 * load_offline(DATA, name).min_lap_time
        cases = table3_cases(10, seed=2024, counts=(3,), bins=[(0.0, 0.4), (0.4, 0.8)],
                             track=name, data_dir=DATA)
        redraws += sum(c.redraws for c in cases)
        for c in cases:
            opp = [Opponent(*o) for o in c.opponents]
            assert first_overlap(opp, track, horizon) is None, c
            assert c.scenario().redraws == c.redraws
    assert redraws > 0


def test_missing_data_names_make_data_and_writes_nothing(tmp_path):
    with pytest.raises(FileNotFoundError, match="make data"):
        table3_cases(1, seed=11, counts=(1,), track="l_shape", data_dir=tmp_path / "nodata")
    cases = _cases() if (DATA / "l_shape" / "laps.csv").is_file() else []
    if cases:
        with pytest.raises(FileNotFoundError, match="make data"):
            run_campaign(cases, tmp_path / "nodata", cache_dir=tmp_path / "cache", workers=1,
                         progress=False)
    assert not (tmp_path / "cache").exists()


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4901625, abs=1e-6) and hi == pytest.approx(0.9433178, abs=1e-6)
    lo, hi = wilson_interval(0, 20)
    assert lo == pytest.approx(0.0, abs=1e-12) and hi == pytest.approx(0.1611252, abs=1e-6)
    lo, hi = wilson_interval(np.array([0, 3]), np.array([0, 4]))
    assert np.isnan(lo[0]) and np.isnan(hi[0]) and lo[1] == pytest.approx(0.30064, abs=1e-5)
    with pytest.raises(ValueError, match="0 <= k <= n"):
        wilson_interval(5, 4)


def _old_wilson(k, n, z=1.959963984540054):
    """The hand-written interval scipy's replaced (kept here to compare against)."""
    p = k / n
    den = 1 + z ** 2 / n
    centre = (p + z ** 2 / (2 * n)) / den
    half = z * np.sqrt(p * (1 - p) / n + z ** 2 / (4 * n ** 2)) / den
    return centre - half, centre + half


def test_wilson_interval_from_scipy_equals_the_hand_written_one():
    k, n = np.meshgrid(np.arange(0, 101), np.arange(1, 101), indexing="ij")
    ok = k <= n
    lo, hi = wilson_interval(k[ok], n[ok])
    lo0, hi0 = _old_wilson(k[ok].astype(float), n[ok].astype(float))
    assert np.max(np.abs(lo - lo0)) < 1e-14 and np.max(np.abs(hi - hi0)) < 1e-14


@pytest.fixture(scope="module")
def serial():
    if not (DATA / "l_shape" / "laps.csv").is_file():
        pytest.skip("no LMPC data: run `make data`")
    return run_campaign(_cases(), DATA, workers=1, progress=False)


@needs_data
@pytest.mark.slow
def test_order_and_engine_do_not_change_the_table(serial, tmp_path):
    rev = run_campaign(_cases()[::-1], DATA, workers=1, progress=False)
    assert _det(rev.table).equals(_det(serial.table))
    par = run_campaign(_cases(), DATA, workers=2, progress=False)
    assert par.engine == "local" and _det(par.table).equals(_det(serial.table))
    assert serial.table["case"].tolist() == [0, 1, 2, 3]
    assert (serial.table["collisions"] == 0).all()
    # per-step solve times: one row per overtaking/following step of every case
    st = serial.steps
    steps_per_case = (serial.table["overtake_steps"] + serial.table["follow_steps"]).to_numpy()
    assert st.groupby("case").size().reindex(range(4), fill_value=0).tolist() == \
        steps_per_case.tolist()
    assert st["n_in_range"].between(0, 1).all() and (st["controller_ms"] > 0).all()


@needs_data
@pytest.mark.slow
def test_dask_cluster_gives_the_same_table(serial):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        res = run_campaign(_cases(), DATA, scheduler=cluster.scheduler_address, progress=False)
    assert res.engine == "dask"
    assert _det(res.table).equals(_det(serial.table))


_SCRIPT = """
import sys
from racepaper.campaign import run_campaign, table3_cases
cases = table3_cases(2, seed=11, counts=(1,), track="l_shape", data_dir=sys.argv[1])
run_campaign(cases, sys.argv[1], cache_dir=sys.argv[2], workers=1, progress=False)
"""


@needs_data
@pytest.mark.slow
def test_killed_campaign_resumes_without_loss_duplicate_or_recompute(tmp_path):
    cache = tmp_path / "cache"
    proc = subprocess.Popen([sys.executable, "-c", _SCRIPT, str(DATA), str(cache)],
                            start_new_session=True)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and len(list(cache.glob("*.json"))) < 3:
            time.sleep(0.05)
            assert proc.poll() is None, "the campaign ended before it could be killed"
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    before = {p.name: p.read_bytes() for p in cache.glob("*.json")}
    assert 3 <= len(before) < 8
    cases = table3_cases(2, seed=11, counts=(1,), track="l_shape", data_dir=DATA)
    res = run_campaign(cases, DATA, cache_dir=cache, workers=1, progress=False)
    assert res.n_cached == len(before) and res.n_computed == 8 - len(before)
    assert {p.name: p.read_bytes() for p in cache.glob("*.json") if p.name in before} == before
    assert len(list(cache.glob("*.json"))) == 8 and not list(cache.glob(".*.tmp"))
    assert res.table["case"].tolist() == list(range(8))
    ref = run_campaign(cases, DATA, workers=1, progress=False)
    assert _det(res.table).equals(_det(ref.table))


@pytest.mark.parametrize("params, match", [
    (dict(track_name="monza"), "unknown track"),
    (dict(speed_bins=[[0.8, 0.4]]), "inverted"),
    (dict(per_cell=-1), "non-negative integer"),
    (dict(workers="two"), "workers"),
    (dict(data_dir="/nonexistent"), "make data"),
])
def test_campaign_notebook_rejects_bad_input_before_writing(tmp_path, params, match):
    papermill = pytest.importorskip("papermill")
    out = tmp_path / "out"
    with pytest.raises(papermill.PapermillExecutionError, match=match):
        run_notebook("04_campaign", tmp_path, timeout=300,
                     **dict(dict(campaign="table3", per_cell=1, out_dir=str(out),
                                 track_name="l_shape",
                                 cache_dir=str(tmp_path / "cache"), profile="smoke",
                                 data_dir=str(DATA)), **params))
    assert not out.exists() and not (tmp_path / "cache").exists()


@needs_data
def test_cases_of_several_tracks_in_one_campaign_are_all_kept():
    """Case indices repeat across tracks: rows are kept by (track, campaign, index)."""
    cases = (table3_cases(1, seed=11, counts=(1,), bins=[(0.8, 1.2)], track="l_shape",
                          data_dir=DATA)
             + table3_cases(1, seed=11, counts=(1,), bins=[(0.8, 1.2)],
                            track="m_shape_icra2022", data_dir=DATA))
    assert [c.index for c in cases] == [0, 0]
    res = run_campaign(cases, DATA, workers=1, progress=False)
    assert sorted(res.table["track"]) == ["l_shape", "m_shape_icra2022"]
    with pytest.raises(ValueError, match="more than once"):
        run_campaign(cases + cases[:1], DATA, workers=1, progress=False)


@needs_data
def test_campaigns_raced_together_give_each_the_table_of_its_own_run():
    """A group's run (one pool for several campaigns, as the ablations race) hands each
    campaign the rows, columns and dtypes of a run of it alone, and counts each one's cases."""
    runs = {v: table3_cases(1, seed=11, counts=(1, 3), bins=[(0.8, 1.2)], track="l_shape",
                            variant=v, data_dir=DATA) for v in ("paper", "single_region")}
    together = run_campaign([c for r in runs.values() for c in r], DATA, workers=1,
                            progress=False)
    assert len(together.table) == 4 and sorted(together.run_counts.values()) == [(2, 0)] * 2
    for v, cases in runs.items():
        alone = run_campaign(cases, DATA, workers=1, progress=False)
        key = ("l_shape", f"ablation_{v}")
        assert list(together.tables) == [("l_shape", "ablation_paper"),
                                         ("l_shape", "ablation_single_region")]
        got = together.tables[key]
        assert list(got.columns) == list(alone.table.columns)
        assert list(got.dtypes) == list(alone.table.dtypes)
        cols = deterministic_columns(got)
        pd.testing.assert_frame_equal(got[cols], alone.table[cols])
        assert len(together.step_tables[key]) == len(alone.steps)


@pytest.mark.parametrize("params, match", [
    (dict(campaign="table3", campaigns=["ablation_paper"]), "name of a group"),
    (dict(campaign="ablations", campaigns=["table3"]), "distinct campaigns of group"),
    (dict(campaign="ablations", campaigns=["ablation_paper", "ablation_paper"]),
     "distinct campaigns"),
    (dict(campaign="ablations", campaigns="ablation_paper"), "expected a list"),
    (dict(campaign="ablations", campaigns=["ablation_paper"], speed_bins=[[0, 1]]),
     "own bins"),
])
def test_campaign_notebook_rejects_a_bad_group_before_writing(tmp_path, params, match):
    papermill = pytest.importorskip("papermill")
    out = tmp_path / "out"
    with pytest.raises(papermill.PapermillExecutionError, match=match):
        run_notebook("04_campaign", tmp_path, timeout=300,
                     **dict(dict(out_dir=str(out), track_name="m_shape_icra2022",
                                 cache_dir=str(tmp_path / "cache"), profile="smoke",
                                 data_dir=str(DATA)), **params))
    assert not out.exists() and not (tmp_path / "cache").exists()


def test_ctrl_c_during_the_pool_is_raised_by_the_loop_not_inside_a_lock():
    """Inside the pool loop a SIGINT only sets the event (the loop raises KeyboardInterrupt
    itself, between waits); the previous handler is back afterwards, and in another thread
    the context changes nothing."""
    import threading

    from racepaper.campaign import _interrupt_at_safe_points
    before = signal.getsignal(signal.SIGINT)
    with _interrupt_at_safe_points() as interrupted:
        assert signal.getsignal(signal.SIGINT) is not before
        os.kill(os.getpid(), signal.SIGINT)
        deadline = time.time() + 2.0
        while not interrupted.is_set() and time.time() < deadline:
            time.sleep(0.01)
        assert interrupted.is_set()
    assert signal.getsignal(signal.SIGINT) is before
    seen = []

    def other():
        with _interrupt_at_safe_points() as ev:
            seen.append((signal.getsignal(signal.SIGINT) is before, ev.is_set()))
    t = threading.Thread(target=other)
    t.start()
    t.join()
    assert seen == [(True, False)]


def test_workers_get_one_blas_thread_unless_the_user_chose(monkeypatch):
    """Spawned campaign workers inherit OPENBLAS/OMP/MKL_NUM_THREADS = 1 (the workers fill the
    cores); a value the user set is kept, and the parent's environment is restored after."""
    import os

    from racepaper.campaign import _BLAS_THREAD_VARS, _single_threaded_blas
    for k in _BLAS_THREAD_VARS:
        monkeypatch.delenv(k, raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    with _single_threaded_blas():
        assert os.environ["OPENBLAS_NUM_THREADS"] == "1" and os.environ["MKL_NUM_THREADS"] == "1"
        assert os.environ["OMP_NUM_THREADS"] == "3"
    assert "OPENBLAS_NUM_THREADS" not in os.environ and "MKL_NUM_THREADS" not in os.environ
    assert os.environ["OMP_NUM_THREADS"] == "3"


_SCRIPT_POOL = """
import sys
from racepaper.campaign import run_campaign, table3_cases
cases = table3_cases(15, seed=11, counts=(1, 2), track="m_shape_icra2022",
                     data_dir=sys.argv[1])       # 120 cases: half a minute on 2 workers
run_campaign(cases, sys.argv[1], cache_dir=sys.argv[2], workers=2, progress=False)
"""


def _children(pid):
    """Pids whose parent is ``pid`` (from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid):
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@needs_data
@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["kill-9", "ctrl-c"])
def test_killing_the_campaign_leaves_no_worker_behind(tmp_path, sig):
    """kill -9 of the campaign's process, or a Ctrl-C that reaches it alone (as a kernel's
    interrupt does): within a few seconds no worker is left, and nothing writes to the cache."""
    cache = tmp_path / "cache"
    proc = subprocess.Popen([sys.executable, "-c", _SCRIPT_POOL, str(DATA), str(cache)],
                            start_new_session=True)
    workers = []
    try:
        deadline = time.time() + 120
        while time.time() < deadline and len(list(cache.glob("*.json"))) < 1:
            time.sleep(0.05)
            assert proc.poll() is None, "the campaign ended before it could be killed"
        workers = [p for p in _children(proc.pid) if _alive(p)]
        assert len(workers) >= 2            # the pool's workers (and its resource tracker)
    finally:
        os.kill(proc.pid, sig)              # the parent only: its workers must follow alone
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            pytest.fail(f"the campaign's process outlived {sig.name} by 5 s")
    deadline = time.time() + 5.0
    while time.time() < deadline and any(_alive(p) for p in workers):
        time.sleep(0.1)
    left = [p for p in workers if _alive(p)]
    for p in left:                          # do not leave them to the rest of the suite
        os.kill(p, signal.SIGKILL)
    assert not left, f"workers {left} outlived the campaign's process"
    n = len(list(cache.glob("*.json")))
    time.sleep(1.0)
    assert len(list(cache.glob("*.json"))) == n       # nobody writes to the cache any more
