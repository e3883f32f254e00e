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
    assert c_step.class_name() == "External" and vm_step.class_name() == "MXFunction"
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


def test_buffered_functions_give_the_same_numbers_as_a_call(models):
    from racepaper.codegen import BufferedFunction
    track, _, (cm, c_step, c_lin) = models
    rng = np.random.default_rng(11)
    step, lin = BufferedFunction(c_step), BufferedFunction(c_lin)
    for _ in range(3):                                 # the buffers are reused call after call
        x, u = _points(rng, 12)
        xg = np.hstack([x, rng.uniform(-3, 3, (12, 3))])
        for k in (0, 5):
            (out,) = step(xg[k], u[k])
            np.testing.assert_array_equal(out, np.asarray(c_step(xg[k], u[k])))
        outs = lin(x.T, u.T)
        for a, b in zip(outs, c_lin(x.T, u.T)):
            assert a.shape == b.shape
            np.testing.assert_array_equal(a, np.asarray(b))
    first = lin(x.T, u.T)[1]
    lin(x.T + 0.1, u.T)
    np.testing.assert_array_equal(first, np.asarray(c_lin(x.T, u.T)[1]))   # fresh arrays
    with pytest.raises(ValueError, match="takes 2 inputs"):
        lin(x.T)
    import casadi as ca                              # an output with structural zeros
    y = ca.SX.sym("y", 3)
    off = ca.DM(ca.Sparsity.triplet(3, 3, [0], [1]), 1.0)
    sparse = ca.Function("sparse", [y], [ca.diag(y) + off])
    assert not sparse.sparsity_out(0).is_dense()
    (dense,) = BufferedFunction(sparse)(np.array([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(dense, [[1, 1, 0], [0, 2, 0], [0, 0, 3]])
    with pytest.raises(ValueError, match=r"input of shape \(12, 6\)"):
        lin(x, u.T)


def test_the_sub_step_loop_is_the_unrolled_step_and_its_exact_derivatives(models):
    """The loop forms (sim step, sensitivities carried along) against the period written out
    as one expression (expanded) and CasADi's own differentiation of it."""
    import casadi as ca
    from racepaper.dynamics import NXG, _curvature_expr, _smooth_curvature_expr
    from racepaper.params import NX
    track, (vm, vm_step, _), (cm, c_step, _) = models
    rng = np.random.default_rng(8)
    x, u = _points(rng, 6)
    xg = np.hstack([x, rng.uniform(-3, 3, (6, 3))])
    unrolled = vm._euler_step(lambda s: _curvature_expr(s, track)).expand()
    for k in range(6):
        np.testing.assert_array_equal(np.asarray(c_step(xg[k], u[k])),
                                      np.asarray(unrolled(xg[k], u[k])))
    xs, us = ca.SX.sym("x", NX), ca.SX.sym("u", 2)
    pad = ca.vertcat(xs, ca.SX.zeros(NXG - NX))
    for width in (None, 0.005):
        kap = ((lambda s: _curvature_expr(s, track)) if width is None
               else (lambda s, w=width: _smooth_curvature_expr(s, track, w)))
        xj = vm._euler_step(kap).expand()(pad, us)[:NX]
        ref = ca.Function("ref", [xs, us], [ca.jacobian(xj, xs), ca.jacobian(xj, us)])
        lin = cm._track_lin_function(track, 6, width)
        _, A, B = (np.asarray(a) for a in lin(x.T, u.T))
        for k in range(6):
            Ar, Br = (np.asarray(a) for a in ref(x[k], u[k]))
            np.testing.assert_allclose(A[:, 6 * k:6 * k + 6], Ar, rtol=0, atol=1e-12)
            np.testing.assert_allclose(B[:, 2 * k:2 * k + 2], Br, rtol=0, atol=1e-12)
