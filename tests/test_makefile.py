"""The Makefile's contract with its user: bad variables stop it before anything is written,
`make help` documents every public variable, and each profile has its own folders."""

import glob
import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make")


def _snapshot(folder: Path):
    if not folder.is_dir():
        return {}
    return {p: p.stat().st_mtime_ns for p in folder.rglob("*")}


def _make(*args):
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
    return subprocess.run(["make", "--no-print-directory", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("args, message", [
    (("figures", "PROFILE=bogus"), "PROFILE=bogus is not a profile"),
    (("data", "DATA_PROFILE=tiny"), "DATA_PROFILE=tiny is not a profile"),
    (("campaigns", "SEED=x"), "SEED=x is not a non-negative integer"),
    (("tables", "PROFILE=full smoke"), "one word each"),
])
def test_a_bad_variable_stops_make_before_anything_is_written(args, message):
    watched = [ROOT / "build", ROOT / "data", ROOT / "tables", ROOT / "figures"]
    before = [_snapshot(f) for f in watched]
    res = _make(*args)
    assert res.returncode != 0
    assert message in res.stderr, res.stderr
    assert [_snapshot(f) for f in watched] == before       # no stamp, no file touched


def test_help_lists_every_public_variable_with_its_default():
    res = _make("help")
    assert res.returncode == 0
    for var, default in (("PROFILE", "full"), ("DATA_PROFILE", "$(PROFILE)"), ("SEED", "0"),
                         ("SCHEDULER", "(none)"), ("PYTEST_ARGS", "(none)"),
                         ("PYTHON", "python3"), ("LAB_ARGS", "(none)"), ("JOBS", "2")):
        line = next((l for l in res.stdout.splitlines() if l.split()[:1] == [var]), None)
        assert line is not None and line.split()[1] == default, (var, line)
    for target in ("figures", "test", "bench", "lab", "dask-venv", "strip", "data",
                   "campaigns", "tables"):
        assert any(l.split()[:1] == [target] for l in res.stdout.splitlines()), target


def test_the_recursive_smoke_make_runs_after_the_venv_and_the_data():
    """Under -j the smoke tables' recursive make must find the venv and the full data built:
    they are its prerequisites (every track's), so this make builds them once, before it."""
    from racepaper.registry import DATA_TRACKS
    res = _make("-pn", "help")                 # make's database: the rules as it read them
    assert res.returncode == 0, res.stderr
    rule = next(l for l in res.stdout.splitlines() if l.startswith("smoke-tables:")).split()
    assert ".venv/.installed" in rule
    assert all(f"data/{t}/laps.csv" in rule for t in DATA_TRACKS), rule


def _planned_writes(*args):
    """The folders `make -n figures` would write into (its mkdir -p lines)."""
    res = _make("-n", "-B", *args)
    assert res.returncode == 0, res.stderr
    dirs = set()
    for line in res.stdout.splitlines():
        if line.startswith("mkdir -p"):
            dirs.update(line.split()[2:])
    return dirs


def test_a_smoke_run_writes_only_under_build():
    dirs = _planned_writes("figures", "PROFILE=smoke")
    assert dirs and all(d == "build" or d.startswith("build/") for d in dirs), dirs
    full = _planned_writes("figures")
    assert {"data/l_shape", "figures"} <= full and "build/full/timings" in full


def test_make_lab_starts_jupyterlab_on_the_project_kernel():
    res = _make("-n", "lab", "LAB_ARGS=--no-browser --port=8890")
    assert res.returncode == 0, res.stderr
    assert ".venv/bin/jupyter lab --notebook-dir=. --no-browser --port=8890" in res.stdout
    kernel = ROOT / ".venv" / "share" / "jupyter" / "kernels" / "racepaper" / "kernel.json"
    if kernel.is_file():                      # made by make venv / make test
        import json
        argv = json.loads(kernel.read_text())["argv"]
        assert argv[0].endswith(".venv/bin/python") and "--IPKernelApp.log_level=ERROR" in argv


@pytest.mark.skipif(os.uname().machine != "x86_64", reason="the pin is for x86-64 machines")
def test_make_pins_openblas_to_the_same_kernels_on_every_x86_64_machine():
    """Every recipe runs with OPENBLAS_CORETYPE=Haswell unless the user sets it: OpenBLAS's
    AVX-512 kernels, which it picks by itself on such a CPU, gave other LMPC laps than its
    AVX2 ones.  The numpy of the venv then really runs the Haswell kernels."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith("MAKE") and k != "OPENBLAS_CORETYPE"}
    probe = ["make", "--no-print-directory", "-s", "--eval",
             "print-coretype: ; @echo $$OPENBLAS_CORETYPE", "print-coretype"]
    out = subprocess.run(probe, cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "Haswell"
    mine = subprocess.run(probe, cwd=ROOT, env={**env, "OPENBLAS_CORETYPE": "Zen"},
                          capture_output=True, text=True, timeout=60)
    assert mine.stdout.strip() == "Zen"                   # the user's choice wins
    code = ("import ctypes, glob, numpy; lib = ctypes.CDLL(glob.glob(numpy.__path__[0] + "
            "'.libs/libscipy_openblas*.so')[0]); f = lib.scipy_openblas_get_corename64_; "
            "f.restype = ctypes.c_char_p; print(f().decode())")
    py = ROOT / ".venv" / "bin" / "python"
    bundled = glob.glob(str(ROOT / ".venv/lib/python*/site-packages/numpy.libs/"
                            "libscipy_openblas*.so"))
    if not py.is_file() or not bundled:
        pytest.skip("no venv numpy with its bundled OpenBLAS")
    core = subprocess.run([str(py), "-c", code], env={**env, "OPENBLAS_CORETYPE": "Haswell"},
                          capture_output=True, text=True, timeout=60)
    assert core.stdout.strip() == "Haswell", core.stderr


def _database(*args):
    """make's database (`make -pn`): the variables and rules as it read them for ``args``."""
    res = _make("-pn", *args)
    assert res.returncode == 0, res.stderr
    return res.stdout.splitlines()


def _jobs(db):
    """The -j the database's MAKEFLAGS carries (None: serial)."""
    flags = next(l for l in db if l.startswith("MAKEFLAGS = ")).split()
    return next((f for f in flags if f.startswith("-j")), None)


def _order_only(db, target):
    """``target``'s order-only prerequisites as the database states them."""
    rule = next(l for l in db if l.startswith(f"{target}:") and not l.startswith(f"{target}::"))
    return rule.split("|", 1)[1].split() if "|" in rule else []


def test_the_pipeline_runs_two_stages_at_once_unless_told_otherwise():
    """data, campaigns, tables and figures run JOBS (2) stages at once; JOBS=1 or make's own
    -j decide otherwise; the suite and the bench stay serial."""
    assert _jobs(_database("campaigns", "PROFILE=smoke")) == "-j2"
    assert _jobs(_database("figures", "JOBS=3")) == "-j3"
    assert _jobs(_database("figures", "JOBS=1")) == "-j1"
    assert _jobs(_database("-j1", "figures")) == "-j1"            # the user's -j wins
    assert _jobs(_database("test")) is None
    assert _jobs(_database("bench")) is None
    assert _jobs(_database("figures", "bench")) is None           # bench shares no machine
    res = _make("figures", "JOBS=0")
    assert res.returncode != 0 and "JOBS=0 is not a positive integer" in res.stderr


def test_only_the_figure_notebooks_that_read_the_lmpc_data_wait_for_it():
    """01 draws the tracks and races its own tracking lap, so under -j it runs beside the data
    notebooks; 02 and 03 read the stored laps and wait for every track's."""
    from racepaper.registry import DATA_TRACKS
    db = _database("figures")
    data = {f"data/{t}/laps.csv" for t in DATA_TRACKS}

    def prerequisites(nb):
        rule = next(l for l in db if l.startswith(f"build/full/notebooks/{nb}.ipynb:"))
        return set(rule.split(":", 1)[1].split("|")[0].split())

    assert not prerequisites("01_tracks_and_tracking") & data
    assert data <= prerequisites("02_lmpc") and data <= prerequisites("03_overtaking")


def test_the_campaign_runs_go_one_at_a_time_in_the_registrys_order():
    """Under -j each campaign run (a campaign, or a group in one run) waits for the one before
    it (an order-only prerequisite), so no two runs share the cores; a single campaign's CSV
    asked for alone waits for none."""
    db = _database("campaigns", "PROFILE=smoke")
    units = next(l for l in db if l.startswith("CAMPAIGN_UNITS :=")).split()[2:]
    runs = next(l for l in db if l.startswith("CAMPAIGN_RUNS :=")).split()[2:]
    groups = next(l for l in db if l.startswith("CAMPAIGN_GROUPS :=")).split()[2:]
    assert len(units) >= 3 and set(groups) <= set(units)
    assert set(units) - set(groups) <= set(runs)
    out = "build/smoke/data-smoke/campaigns"

    def files(unit):
        if unit in groups:
            track, name = unit.split("/")
            members = next(l for l in db if l.startswith(f"GROUP_{name} :=")).split()[2:]
            return [f"{out}/{track}/{m}.csv" for m in members]
        return [f"{out}/{unit}.csv"]

    chained = set()
    for before, after in zip(units, units[1:]):
        for f in files(after):
            assert files(before)[0] in _order_only(db, f), (after, before)
        chained.update(files(before) + files(after))
    every = next(l for l in db if l.startswith("CAMPAIGN_FILES :=")).split()[2:]
    assert chained == set(every)                  # no campaign run outside the chain
    alone = f"{out}/{units[-1]}.csv" if units[-1] not in groups else files(units[-1])[0]
    assert not any(p.endswith(".csv") for p in _order_only(
        _database(alone, "PROFILE=smoke"), alone))
