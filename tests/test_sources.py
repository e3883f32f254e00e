"""The cache key covers the racing code only: the import closure of a campaign case."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from racepaper.campaign import code_fingerprint
from racepaper.sources import DATA, NOT_RACING, PACKAGE_DIR, RACING, closure

ROOT = Path(__file__).resolve().parent.parent


def _names(files, pkg=PACKAGE_DIR):
    return {f.relative_to(pkg).as_posix() for f in files}


def test_racing_closure_holds_the_race_and_nothing_of_figures_tables_or_bench():
    names = _names(closure(RACING))
    for must in ("campaign.py", "strategy.py", "sim.py", "dynamics.py", "passing.py",
                 "controllers/mpc_cbf.py", "controllers/mpc_cbf_condensed.py",
                 "controllers/lmpc.py", "planning/trajectory.py", "planning/geometry.py",
                 "params.py", "track.py", "__init__.py", "controllers/__init__.py"):
        assert must in names, must
    for never in ("tables.py", "table_writers.py", "paper.py"):
        assert never not in names, never
    assert not any(n.startswith(("figures/", "bench/")) for n in names)
    data = _names(closure(DATA))
    assert {"offline.py", "ocp.py", "controllers/lmpc.py"} <= data
    assert "strategy.py" not in data and not any(n.startswith("figures/") for n in data)


def test_closure_rejects_an_unknown_entry():
    with pytest.raises(ValueError, match="no module racepaper.nonexistent"):
        closure(["nonexistent"])


def test_closure_follows_function_level_and_absolute_imports(tmp_path):
    pkg = tmp_path / "racepaper"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from .sub import b\n    return b\n")
    (pkg / "sub" / "b.py").write_text("from .. import c\nimport racepaper.d\n")
    (pkg / "c.py").write_text("x = 1\n")
    (pkg / "d.py").write_text("from .c import x\n")
    (pkg / "e.py").write_text("from .a import f\n")            # imports a, not imported by it
    assert _names(closure(["a"], pkg), pkg) == {
        "__init__.py", "a.py", "sub/__init__.py", "sub/b.py", "c.py", "d.py"}


def test_the_cli_prints_the_closure_without_the_venv():
    out = subprocess.run([sys.executable, "-I", "src/racepaper/sources.py", "racing"], cwd=ROOT,
                         check=True, capture_output=True, text=True).stdout.split()
    assert out == [str(f.relative_to(ROOT)) for f in closure(RACING, exclude=NOT_RACING)]
    assert "src/racepaper/registry.py" not in out      # which cases exist decides no race
    bad = subprocess.run([sys.executable, "-I", "src/racepaper/sources.py", "figures"], cwd=ROOT,
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "usage" in bad.stderr


def test_editing_a_figure_keeps_the_cache_and_editing_the_controller_invalidates_it(tmp_path):
    pkg = tmp_path / "racepaper"
    shutil.copytree(PACKAGE_DIR, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    data = tmp_path / "data"
    before = code_fingerprint(data, "l_shape", package_dir=pkg)
    assert before == code_fingerprint(data, "l_shape", package_dir=pkg)   # deterministic
    for f in ("figures/base.py", "tables.py", "bench/report.py", "table_writers.py"):
        with open(pkg / f, "a") as fh:
            fh.write("\n# an edit that changes no race\n")
        assert code_fingerprint(data, "l_shape", package_dir=pkg) == before, f
    with open(pkg / "controllers" / "mpc_cbf.py", "a") as fh:
        fh.write("\n# an edit of the controller\n")
    changed = code_fingerprint(data, "l_shape", package_dir=pkg)
    assert changed != before
    # the LMPC data are in the key too
    (data / "l_shape").mkdir(parents=True)
    (data / "l_shape" / "laps.csv").write_text("s\n0\n")
    assert code_fingerprint(data, "l_shape", package_dir=pkg) not in (before, changed)
