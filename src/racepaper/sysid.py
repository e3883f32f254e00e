"""System identification by least squares from logged closed-loop data.

* :func:`identify_lti` -- one affine time-invariant model ``x+ = A x + B u + C`` from all data
  (the planner's model, the paper's eq. (3));
* :func:`identify_local` -- a local affine model from the data points nearest a query
  ``(x, u)``, weighted by an Epanechnikov kernel (the local LTV model of the paper's eq. (4), as
  in Rosolia & Borrelli's LMPC);
* :func:`identify_curvature_lti` -- the overtaking planner's model: time-invariant ``A, B``
  with a curvature feed-forward ``x+ = A x + B u + C + E kappa`` (kappa at the step's ``s``),
  fitted on data at racing speed;
* :func:`transitions` -- ``(X, U, X+)`` triples from a closed-loop log.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from dataclasses import dataclass

from .dynamics import LinearModel
from .params import INPUT_NAMES, STATE_NAMES

__all__ = ["identify_lti", "identify_local", "identify_curvature_lti", "CurvatureLTI", "transitions", "one_step_error"]


def _check(X, U, Xn):
    X, U, Xn = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (X, U, Xn))
    if not (X.shape[0] == U.shape[0] == Xn.shape[0]):
        raise ValueError(f"X, U, X+ must have the same number of rows, got "
                         f"{X.shape[0]}, {U.shape[0]}, {Xn.shape[0]}")
    if X.shape != Xn.shape:
        raise ValueError(f"X and X+ must have the same shape, got {X.shape} and {Xn.shape}")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U)) and np.all(np.isfinite(Xn))):
        raise ValueError("identification data contain NaN or infinite values")
    return X, U, Xn


def _solve(X, U, Xn, w, affine, ridge):
    nx, nu = X.shape[1], U.shape[1]
    Phi = np.hstack([X, U, np.ones((X.shape[0], 1))] if affine else [X, U])
    npar = Phi.shape[1]
    sw = np.sqrt(w)[:, None]
    Phi_w, Y_w = Phi * sw, Xn * sw
    if ridge > 0:
        Phi_w = np.vstack([Phi_w, np.sqrt(ridge) * np.eye(npar)])
        Y_w = np.vstack([Y_w, np.zeros((npar, nx))])
    theta, *_ = np.linalg.lstsq(Phi_w, Y_w, rcond=None)
    A = theta[:nx].T
    B = theta[nx:nx + nu].T
    C = theta[nx + nu].copy() if affine else np.zeros(nx)
    return LinearModel(A, B, C)


def identify_lti(X, U, Xnext, affine: bool = True, ridge: float = 0.0) -> LinearModel:
    """Least-squares fit of ``x+ = A x + B u (+ C)``.

    Parameters
    ----------
    X, U, Xnext : array_like, shapes (n, nx), (n, nu), (n, nx)
        States, inputs and successor states.
    affine : bool
        Fit the constant term ``C`` too.
    ridge : float
        Tikhonov regularisation of the parameters (0: plain least squares).

    Returns
    -------
    LinearModel
    """
    X, U, Xn = _check(X, U, Xnext)
    npar = X.shape[1] + U.shape[1] + int(affine)
    if X.shape[0] < npar and ridge == 0:
        raise ValueError(f"need at least {npar} transitions to identify the model, got {X.shape[0]}")
    return _solve(X, U, Xn, np.ones(X.shape[0]), affine, ridge)


@dataclass(frozen=True)
class CurvatureLTI:
    """Affine LTI model with a curvature feed-forward: ``x+ = A x + B u + C + E kappa``."""

    A: np.ndarray
    """State matrix (6, 6); its ``s`` column is ``e_s`` (progress does not depend on ``s``)."""
    B: np.ndarray
    """Input matrix (6, 2)."""
    C: np.ndarray
    """Constant term (6,)."""
    E: np.ndarray
    """Curvature column (6,): the effect of the track's curvature at the step's ``s``."""
    speed: float | None = None
    """The speed [m/s] a linearized model is exact at (straight driving there,
    :func:`racepaper.planning.reference.planner_model_at`); None for an identified one."""

    def predict(self, X, U, kappa) -> np.ndarray:
        """One-step predictions for rows of ``X`` (n, 6), ``U`` (n, 2), ``kappa`` (n,)."""
        X, U = np.atleast_2d(X), np.atleast_2d(U)
        return X @ self.A.T + U @ self.B.T + self.C + np.outer(np.ravel(kappa), self.E)


def identify_curvature_lti(X, U, kappa, Xnext, s_index: int = 4,
                           ridge: float = 1e-8) -> CurvatureLTI:
    """Least-squares fit of the planner's model ``x+ = A x + B u + C + E kappa``.

    ``kappa`` is the track curvature at each sample's ``s``; it enters as a third input, so
    ``A`` and ``B`` stay time-invariant and the curvature is a known feed-forward along the
    horizon.  The ``s`` coordinate is not a regressor (the dynamics do not depend on where on
    the lap the car is): the fit uses ``s = 0`` for every sample and ``s+ - s`` as the target,
    and ``A[s, s] = 1``.

    Parameters
    ----------
    X, U, Xnext : array_like, shapes (n, 6), (n, 2), (n, 6)
        States, inputs and successor states (e.g. the LMPC laps: racing speed).
    kappa : array_like, shape (n,)
        Curvature at each sample's ``s``.
    s_index : int
        Column of ``s`` in the state.
    ridge : float
        Tikhonov regularisation (keeps the zero ``s`` column harmless).
    """
    X, U, Xn = _check(X, U, Xnext)
    kappa = np.asarray(kappa, dtype=float).reshape(-1)
    if kappa.shape[0] != X.shape[0] or not np.all(np.isfinite(kappa)):
        raise ValueError(f"kappa must hold one finite value per sample ({X.shape[0]}), "
                         f"got shape {kappa.shape}")
    Xr, Xnr = X.copy(), Xn.copy()
    Xnr[:, s_index] -= Xr[:, s_index]
    Xr[:, s_index] = 0.0
    lm = identify_lti(Xr, np.column_stack([U, kappa]), Xnr, affine=True, ridge=ridge)
    A = lm.A.copy()
    A[:, s_index] = 0.0
    A[s_index, s_index] = 1.0
    nu = U.shape[1]
    return CurvatureLTI(A, lm.B[:, :nu].copy(), lm.C.copy(), lm.B[:, nu].copy())


def identify_local(x_query, u_query, X, U, Xnext, n_neighbors: int = 40, scale=None,
                   affine: bool = True, ridge: float = 1e-6, exclude=(),
                   max_distance: float | None = None) -> LinearModel | None:
    """Local affine model from the ``n_neighbors`` data points nearest ``(x_query, u_query)``.

    Distances are measured in the space of ``[x, u]`` divided by ``scale`` (default: the data's
    standard deviation per column, so every coordinate counts alike); columns listed in
    ``exclude`` (e.g. ``s``, index 4) are ignored in the distance.  The points are weighted
    by an Epanechnikov kernel of bandwidth equal to the largest selected distance.  With fewer
    points than ``n_neighbors`` all the data are used; with fewer than the number of
    parameters the ``ridge`` term keeps the fit defined (it degrades towards ``A = 0``), so
    the caller should check ``len(X)``.  With ``max_distance``, returns None when the farthest
    selected neighbour is farther than that (in scaled units): no data near the query.

    Returns
    -------
    LinearModel or None
    """
    X, U, Xn = _check(X, U, Xnext)
    z = np.hstack([X, U])
    zq = np.concatenate([np.asarray(x_query, float).ravel(), np.asarray(u_query, float).ravel()])
    if scale is None:
        scale = z.std(axis=0)
    scale = np.where(np.asarray(scale, float) > 1e-9, scale, 1.0)
    mask = np.ones(z.shape[1], dtype=bool)
    mask[list(exclude)] = False
    d = np.linalg.norm(((z - zq) / scale)[:, mask], axis=1)
    k = min(int(n_neighbors), len(d))
    idx = np.argpartition(d, k - 1)[:k] if k < len(d) else np.arange(len(d))
    if max_distance is not None and d[idx].max() > max_distance:
        return None
    h = max(d[idx].max(), 1e-9) * 1.0001
    w = np.maximum(1.0 - (d[idx] / h) ** 2, 1e-3)
    return _solve(X[idx], U[idx], Xn[idx], w, affine, ridge)


def transitions(log: pd.DataFrame, vehicle: str = "ego"):
    """``(X, U, X+)`` from consecutive rows of one vehicle in a closed-loop log.

    Rows whose ``mode`` is ``done`` or ``timeout`` (terminal rows without an applied input)
    are dropped as sources.
    """
    df = log[log["vehicle"] == vehicle].sort_values("t")
    Xall = df[list(STATE_NAMES)].to_numpy(float)
    Uall = df[list(INPUT_NAMES)].to_numpy(float)
    applied = ~df["mode"].isin(["done", "timeout"]).to_numpy()
    src = np.flatnonzero(applied[:-1])
    return Xall[src], Uall[src], Xall[src + 1]


def one_step_error(model: LinearModel, X, U, Xnext) -> np.ndarray:
    """Root-mean-square one-step prediction error per state."""
    X, U, Xn = _check(X, U, Xnext)
    pred = X @ model.A.T + U @ model.B.T + model.C
    return np.sqrt(np.mean((pred - Xn) ** 2, axis=0))
