"""What the overtaking planner plans against: the time-optimal lap ``x_T`` (the stored fastest
LMPC lap as a periodic function of ``s``) and the planner's LTI model at racing speed."""

from __future__ import annotations

import numpy as np

from ..params import NU, NX, STATE_NAMES
from ..sysid import CurvatureLTI, identify_curvature_lti

__all__ = ["TimeOptimalTrajectory", "planner_model_at", "planner_model_from_laps"]


#: Column of each state in the lap's table.
_COLUMN = {name: j for j, name in enumerate(STATE_NAMES)}


class TimeOptimalTrajectory:
    """The stored fastest LMPC lap as a periodic function of ``s`` (the paper's ``x_T``).

    Parameters
    ----------
    s : array_like, shape (n,)
        Arc length of each sample within the lap, ``[0, L)``.
    states : array_like, shape (n, 6)
        The lap's states at those samples.
    lap_length : float
        L [m].
    """

    def __init__(self, s, states, lap_length: float):
        s = np.asarray(s, dtype=float)
        X = np.asarray(states, dtype=float)
        if s.ndim != 1 or X.shape != (s.size, NX) or s.size < 2:
            raise ValueError("time-optimal trajectory needs n >= 2 samples of s and (n, 6) states")
        order = np.argsort(s)
        s, X = s[order], X[order]
        self.L = float(lap_length)
        # periodic extension so interpolation is right across the finish line
        self._s = np.concatenate([s - self.L, s, s + self.L])
        self._X = np.vstack([X, X, X])
        # one contiguous array per state (np.interp copies a strided column at every call)
        self._cols = [np.ascontiguousarray(self._X[:, j]) for j in range(NX)]

    @classmethod
    def from_frame(cls, df, lap_length: float) -> "TimeOptimalTrajectory":
        """From the ``time_optimal`` table of :class:`racepaper.offline.OfflineData`."""
        return cls(df["s"].to_numpy(float), df[list(STATE_NAMES)].to_numpy(float), lap_length)

    def state_at(self, s) -> np.ndarray:
        """Interpolated states at arc lengths ``s`` (any lap), shape ``s.shape + (6,)``."""
        out = np.stack(self.columns_at(s, STATE_NAMES), axis=-1)
        out[..., 4] = s
        return out

    def columns_at(self, s, names) -> list[np.ndarray]:
        """The states named in ``names`` (of :data:`racepaper.params.STATE_NAMES`) at ``s``
        (any lap), one array each, the lap wrapped once for all of them."""
        sw = np.mod(np.asarray(s, dtype=float), self.L)
        return [np.interp(sw, self._s, self._cols[_COLUMN[name]]) for name in names]

    def ey_at(self, s):
        """Lateral offset of the trajectory at ``s``."""
        return self.columns_at(s, ("ey",))[0]

    def vx_at(self, s):
        """Speed of the trajectory at ``s``."""
        return self.columns_at(s, ("vx",))[0]

    def epsi_at(self, s):
        """Heading error of the trajectory at ``s``."""
        return self.columns_at(s, ("epsi",))[0]


def planner_model_from_laps(track, laps, time_optimal: "TimeOptimalTrajectory | None" = None,
                            model=None, method: str = "linearized") -> CurvatureLTI:
    """The planner's LTI model ``x+ = A x + B u + C + E kappa`` at racing speed.

    Parameters
    ----------
    track : racepaper.track.Track
        The track (its curvature is the feed-forward).
    laps : pandas.DataFrame
        The ``laps`` table of :class:`racepaper.offline.OfflineData`; the rows with
        ``controller == "lmpc"`` are the racing-speed data.
    time_optimal : TimeOptimalTrajectory, optional
        Unused by ``"identified"``; for ``"linearized"`` the operating speed is the median
        speed of the LMPC laps either way.
    model : racepaper.dynamics.VehicleModel, optional
        The one vehicle model (``"linearized"``).
    method : {"linearized", "identified"}
        ``"linearized"`` (default): the exact linearization of one control period of the one
        model at straight driving at the LMPC laps' median speed, with the curvature
        feed-forward ``E`` the model's sensitivity to ``kappa`` there.  ``"identified"``:
        least squares on the LMPC laps (:func:`racepaper.sysid.identify_curvature_lti`).
        Measured on ``l_shape``: the identified fit cannot separate the acceleration input
        from the constant term -- the LMPC laps run at ``a = +1`` almost throughout -- and
        its plans brake while predicting a faster car; the linearization does not, hence
        the default.
    """
    from ..dynamics import VehicleModel
    from ..params import INPUT_NAMES, STATE_NAMES
    d = laps[laps["controller"] == "lmpc"].sort_values(["lap", "step"])
    X = d[list(STATE_NAMES)].to_numpy(float)
    U = d[list(INPUT_NAMES)].to_numpy(float)
    if method == "identified":
        lap = d["lap"].to_numpy()
        same = lap[1:] == lap[:-1]
        Xa, Ua, Xn = X[:-1][same], U[:-1][same], X[1:][same]
        if len(Xa) < 50:
            raise ValueError(f"need LMPC laps to identify the planner model, got {len(Xa)} "
                             "transitions")
        return identify_curvature_lti(Xa, Ua, track.curvature(Xa[:, 4]), Xn)
    if method != "linearized":
        raise ValueError(f"method must be 'linearized' or 'identified', got {method!r}")
    if len(X) == 0:
        raise ValueError("the laps table has no LMPC rows: run `make data`")
    return planner_model_at(model or VehicleModel(), float(np.median(X[:, 0])))


def planner_model_at(model, speed: float) -> CurvatureLTI:
    """The exact linearization of one control period of ``model`` (the one
    :class:`racepaper.dynamics.VehicleModel`) at straight driving at ``speed`` [m/s], with
    the curvature feed-forward ``E`` the model's sensitivity to ``kappa`` there.

    The tyres' slip angles go as ``1 / v_x``, so the model is only good near its ``speed``:
    linearized at the racing laps' 3.8 m/s (m_shape_icra2022) it plans a car at 0.5 m/s with
    ``v_y`` of 1.5-3 m/s and ``omega`` of 3-6.6 rad/s (measured on development ``race``
    opponents), which is why a capped racer plans with its own
    (:meth:`racepaper.strategy.RacingStrategy.set_cruise`)."""
    v = float(speed)
    if not (np.isfinite(v) and v > 0.0):
        raise ValueError(f"planner_model_at: speed {speed!r} must be a positive number")
    xbar = np.array([v, 0.0, 0.0, 0.0, 0.0, 0.0])
    ubar = np.zeros(NU)
    lin0 = model.linearize(xbar, ubar, 0.0)
    h = 1e-3
    c_p = model.discrete(xbar, ubar, h)
    c_m = model.discrete(xbar, ubar, -h)
    E = (c_p - c_m) / (2 * h)
    A = lin0.A.copy()
    A[:, 4] = 0.0
    A[4, 4] = 1.0
    return CurvatureLTI(A, lin0.B.copy(), lin0.C.copy(), E, speed=v)
