"""The Makefile's contract with its user: bad variables stop it before anything is written,
`make help` documents every public variable, and each profile has its own folders."""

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
                         ("PYTHON", "python3"), ("LAB_ARGS", "(none)")):
        line = next((l for l in res.stdout.splitlines() if l.split()[:1] == [var]), None)
        assert line is not None and line.split()[1] == default, (var, line)
    for target in ("figures", "test", "bench", "lab", "dask-venv", "strip", "data",
                   "campaigns", "tables"):
        assert any(l.split()[:1] == [target] for l in res.stdout.splitlines()), target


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
