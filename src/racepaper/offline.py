"""Offline data collection for the Learning MPC (the paper's Sec. II-B, Fig. 2 "offline").

One continuous closed-loop run on an empty track: a PID lap, an LTI-MPC lap (both tracking the
centre line at a target speed), then ``n_lmpc_laps`` Learning-MPC laps, each lap's data joining
the safe set when it is finished.  The result is stored under ``data/<track>/``:

* ``laps.csv`` -- one row per control step: ``lap, controller, step, t`` (time since the run's
  start), the state (``s`` relative to the lap's start line), the input and ``cost_to_go`` (steps
  until the lap's finish);
* ``lap_times.csv`` -- one row per lap: ``lap, controller, lap_time`` (finish-line crossings,
  interpolated inside the step);
* ``time_optimal.csv`` -- the fastest LMPC lap, the time-optimal trajectory that the overtaking
  planner follows.

Every later notebook reads these files (:func:`load_offline`); none recomputes them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .controllers.lmpc import LMPC, LapSchedule
from .controllers.tracking import PIDController, TrackingMPC
from .dynamics import VehicleModel
from .params import INPUT_NAMES, STATE_NAMES, Config, LMPCParams, PIDParams, TrackingMPCParams
from .sim import Simulator, run_closed_loop

__all__ = ["OfflineData", "collect_laps", "load_offline", "lmpc_from_data", "LAP_COLUMNS"]

LAP_COLUMNS = ["lap", "controller", "step", "t", *STATE_NAMES, *INPUT_NAMES, "cost_to_go"]


@dataclass
class OfflineData:
    """The stored laps of one track."""

    track_name: str
    """Layout name."""
    laps: pd.DataFrame
    """One row per step, columns :data:`LAP_COLUMNS`."""
    lap_times: pd.DataFrame
    """One row per lap: ``lap, controller, lap_time``."""
    time_optimal: pd.DataFrame
    """The fastest LMPC lap (the rows of ``laps`` for that lap)."""

    def save(self, data_dir) -> Path:
        """Write the three CSV files under ``data_dir/<track>/``; returns that folder."""
        out = Path(data_dir) / self.track_name
        out.mkdir(parents=True, exist_ok=True)
        self.laps.to_csv(out / "laps.csv", index=False)
        self.lap_times.to_csv(out / "lap_times.csv", index=False)
        self.time_optimal.to_csv(out / "time_optimal.csv", index=False)
        return out

    @property
    def lmpc_lap_times(self) -> np.ndarray:
        """Lap times of the LMPC laps, in order."""
        lt = self.lap_times
        return lt.loc[lt["controller"] == "lmpc", "lap_time"].to_numpy()


def collect_laps(track, n_lmpc_laps: int, rng: np.random.Generator, tracking_speed: float = 0.8,
                 lmpc_params: LMPCParams | None = None, config: Config | None = None,
                 model: VehicleModel | None = None, progress: bool = True) -> OfflineData:
    """Run the tracking laps then ``n_lmpc_laps`` LMPC laps and return every lap's data.

    The tracking laps are one PID lap and as many LTI-MPC laps as make ``k = lmpc_params.n_laps``
    laps in all (at least one), so the LMPC's safe set is full from its first step.

    Parameters
    ----------
    track : racepaper.track.Track
        The track (its ``name`` names the data folder).
    n_lmpc_laps : int
        Number of Learning-MPC laps after the two tracking laps (>= 1).
    rng : numpy.random.Generator
        Source of the process noise.
    tracking_speed : float
        Target speed of the PID and LTI-MPC laps [m/s].
    lmpc_params : LMPCParams, optional
        LMPC tuning.
    config : Config, optional
        Vehicle, limits, noise.
    model : VehicleModel, optional
        Model to reuse.
    progress : bool
        Show a progress bar over the laps.

    Returns
    -------
    OfflineData
    """
    if int(n_lmpc_laps) < 1:
        raise ValueError(f"n_lmpc_laps must be >= 1, got {n_lmpc_laps}")
    if not tracking_speed > 0:
        raise ValueError(f"tracking_speed must be positive, got {tracking_speed}")
    config = config or Config()
    model = model or VehicleModel(config.vehicle, config.sim)
    lmpc = LMPC(track, lmpc_params, config.limits, model)
    pid = PIDController(PIDParams(v_target=tracking_speed), config.limits)
    mpc = TrackingMPC(track, TrackingMPCParams(v_target=tracking_speed), config.limits, model)
    # one PID lap, then LTI-MPC laps until the LMPC has its k laps of data (2 by default)
    n_tracking = max(2, int(lmpc.params.n_laps))
    sched = LapSchedule(track, [pid] + [mpc] * (n_tracking - 1) + [lmpc], learner=lmpc)
    sim = Simulator(track, config, rng=rng, model=model)
    n_laps = n_tracking + int(n_lmpc_laps)
    res = run_closed_loop(sim, sched, np.zeros(6), n_laps=n_laps, t_max=120.0 * n_laps,
                          progress=progress)
    if res.status != "ok":
        raise RuntimeError(f"offline data collection on {track.name} stopped: {res.status} "
                           f"{res.message}")
    return _tidy(track, res)


def _tidy(track, res) -> OfflineData:
    ego = res.ego
    L = track.lap_length
    ego = ego[ego["mode"] != "done"].copy()
    ego["lap"] = np.floor(ego["s"] / L + 1e-12).astype(int)
    ego["s"] = ego["s"] - ego["lap"] * L
    ego["controller"] = ego["mode"]
    ego["step"] = ego.groupby("lap").cumcount()
    n_in_lap = ego.groupby("lap")["step"].transform("size")
    ego["cost_to_go"] = (n_in_lap - ego["step"]).astype(int)
    laps = ego[LAP_COLUMNS].reset_index(drop=True)
    ctrl = laps.groupby("lap")["controller"].first()
    lap_times = res.laps[["lap", "lap_time"]].copy()
    lap_times.insert(1, "controller", ctrl.reindex(lap_times["lap"]).to_numpy())
    lm = lap_times[lap_times["controller"] == "lmpc"]
    best = int(lm.loc[lm["lap_time"].idxmin(), "lap"])
    return OfflineData(track.name, laps, lap_times.reset_index(drop=True),
                       laps[laps["lap"] == best].reset_index(drop=True))


def load_offline(data_dir, track_name: str) -> OfflineData:
    """Read the files written by :meth:`OfflineData.save`.

    Raises
    ------
    FileNotFoundError
        When the data are missing, naming the command that makes them.
    """
    folder = Path(data_dir) / track_name
    files = {k: folder / f"{k}.csv" for k in ("laps", "lap_times", "time_optimal")}
    missing = [str(p) for p in files.values() if not p.is_file()]
    if missing:
        raise FileNotFoundError(f"LMPC data for track {track_name!r} are missing "
                                f"({', '.join(missing)}): run `make data` first")
    return OfflineData(track_name, *(pd.read_csv(files[k]) for k in ("laps", "lap_times",
                                                                    "time_optimal")))


def lmpc_from_data(track, data: OfflineData, params: LMPCParams | None = None,
                   model: VehicleModel | None = None, limits=None, learning: bool = True) -> LMPC:
    """An LMPC whose safe set holds the stored laps (``s`` made cumulative again).

    With ``learning=False`` the safe set stays these laps (racing on the offline data, as in
    the paper); the steps driven are not stored.
    """
    lmpc = LMPC(track, params, limits, model)
    laps = data.laps.sort_values(["lap", "step"])
    X = laps[list(STATE_NAMES)].to_numpy(float).copy()
    X[:, 4] += laps["lap"].to_numpy() * track.lap_length
    U = laps[list(INPUT_NAMES)].to_numpy(float)
    for x, u in zip(X, U):
        lmpc.observe(x, u)
    lmpc._refresh_laps(s_now=(laps["lap"].max() + 1) * track.lap_length)
    lmpc.learning = bool(learning)
    return lmpc
