"""The model's functions compiled to C give the numbers of CasADi's VM, bit for bit, and are
compiled once (disk cache)."""

import numpy as np
import pytest

from racepaper import codegen
from racepaper.dynamics import VehicleModel
from racepaper.track import Track

pytestmark = pytest.mark.skipif(not codegen.enabled(), reason="no C compiler (or switched off)")


def _points(rng, n):
    x = np.column_stack([rng.uniform(0.5, 5, n), rng.uniform(-.3, .3, n), rng.uniform(-2, 2, n),
                         rng.uniform(-.5, .5, n), rng.uniform(0, 19, n), rng.uniform(-.6, .6, n)])
    u = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-.45, .45, n)])
    return x, u


@pytest.fixture(scope="module")
def models():
    track = Track.from_name("l_shape")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(codegen.CODEGEN_ENV, "0")
        vm = VehicleModel(threads=1)
        vm_step = vm.sim_step_function(track)
        vm_lin = vm._track_lin_function(track, 12, 0.005)
    cm = VehicleModel(threads=1)
    return track, (vm, vm_step, vm_lin), (cm, cm.sim_step_function(track),
                                          cm._track_lin_function(track, 12, 0.005))


def test_compiled_functions_are_bit_identical(models):
    _, (_, vm_step, vm_lin), (_, c_step, c_lin) = models
    assert c_step.class_name() == "External" and vm_step.class_name() == "SXFunction"
    rng = np.random.default_rng(5)
    x, u = _points(rng, 12)
    xg = np.hstack([x, rng.uniform(-3, 3, (12, 3))])
    for k in range(12):
        np.testing.assert_array_equal(np.asarray(c_step(xg[k], u[k])),
                                      np.asarray(vm_step(xg[k], u[k])))
    for a, b in zip(c_lin(x.T, u.T), vm_lin(x.T, u.T)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_libraries_are_compiled_once(models, monkeypatch):
    track = models[0]
    libs = sorted(codegen.cache_dir().glob("sim_step_*.so"))
    assert libs
    mtimes = [p.stat().st_mtime_ns for p in libs]

    def no_compiler(*a, **k):
        raise AssertionError("compiled again")
    monkeypatch.setattr(codegen, "_compile", no_compiler)
    VehicleModel(threads=1).sim_step_function(track)        # a new model: loaded from disk
    assert [p.stat().st_mtime_ns for p in libs] == mtimes


def test_a_failing_compiler_names_the_function(tmp_path, monkeypatch):
    import casadi as ca
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(codegen, "CFLAGS", ("-fno-such-flag-racepaper", "-shared"))
    x = ca.SX.sym("x")
    with pytest.raises(RuntimeError, match="compiling tiny_"):
        codegen.compiled(ca.Function("tiny", [x], [2 * x]))
    assert not list(tmp_path.glob("*.so"))
