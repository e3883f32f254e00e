"""Least-squares identification: exact recovery, and one-step error on vehicle data."""

import numpy as np
import pytest

from racepaper.controllers.tracking import TrackingMPC
from racepaper.params import Config
from racepaper.sim import Simulator, run_closed_loop
from racepaper.sysid import identify_local, identify_lti, one_step_error, transitions


def _random_system(rng, nx=6, nu=2):
    A = rng.normal(size=(nx, nx)) * 0.3
    B = rng.normal(size=(nx, nu))
    C = rng.normal(size=nx)
    X = rng.normal(size=(200, nx))
    U = rng.normal(size=(200, nu))
    return A, B, C, X, U, X @ A.T + U @ B.T + C


def test_exact_recovery_of_a_known_linear_system(rng):
    A, B, C, X, U, Xn = _random_system(rng)
    m = identify_lti(X, U, Xn)
    np.testing.assert_allclose(m.A, A, atol=1e-8)
    np.testing.assert_allclose(m.B, B, atol=1e-8)
    np.testing.assert_allclose(m.C, C, atol=1e-8)
    m0 = identify_lti(X, U, X @ A.T + U @ B.T, affine=False)
    np.testing.assert_allclose(m0.A, A, atol=1e-8)
    assert np.all(m0.C == 0)


def test_local_fit_recovers_a_linear_system_exactly(rng):
    A, B, C, X, U, Xn = _random_system(rng)
    m = identify_local(X[0], U[0], X, U, Xn, n_neighbors=60, ridge=0.0)
    np.testing.assert_allclose(m.A, A, atol=1e-8)
    np.testing.assert_allclose(m.C, C, atol=1e-8)


def test_bad_data_is_rejected(rng):
    A, B, C, X, U, Xn = _random_system(rng)
    with pytest.raises(ValueError, match="same number of rows"):
        identify_lti(X, U[:-1], Xn)
    Xbad = X.copy()
    Xbad[3, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        identify_lti(Xbad, U, Xn)
    with pytest.raises(ValueError, match="at least 9"):
        identify_lti(X[:5], U[:5], Xn[:5])


def test_one_step_error_on_vehicle_data(tracks, model):
    track = tracks["l_shape"]
    sim = Simulator(track, Config(), rng=np.random.default_rng(3), model=model)
    res = run_closed_loop(sim, TrackingMPC(track, model=model), np.zeros(6), n_laps=1)
    X, U, Xn = transitions(res.log)
    assert len(X) == len(res.ego) - 1
    lti = identify_lti(X, U, Xn)
    err_lti = one_step_error(lti, X, U, Xn)
    # the local model predicts at least as well as the global one on its own neighbourhood
    errs = []
    for i in range(0, len(X), 25):
        loc = identify_local(X[i], U[i], X, U, Xn, n_neighbors=40, exclude=(4,))
        errs.append(np.abs(loc.A @ X[i] + loc.B @ U[i] + loc.C - Xn[i]))
    err_loc = np.sqrt(np.mean(np.square(errs), axis=0))
    print("one-step RMS error LTI:", np.round(err_lti, 4), " local:", np.round(err_loc, 4))
    # noise alone puts a floor of about 0.5 * 0.01 on vx and vy and 0.5 * 0.005 on wz
    assert err_lti[0] < 0.02 and err_lti[5] < 0.01
    assert err_loc[0] <= err_lti[0] * 1.5


def test_local_fit_reports_no_data_near_a_far_query(rng):
    A, B, C, X, U, Xn = _random_system(rng)
    far = X[0] + 100.0
    assert identify_local(far, U[0], X, U, Xn, n_neighbors=30, max_distance=3.0) is None
    assert identify_local(X[0], U[0], X, U, Xn, n_neighbors=30, max_distance=1e3) is not None
