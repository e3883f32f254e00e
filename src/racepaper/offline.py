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
  planner follows;
* ``ocp.csv`` -- written by ``notebooks/00_offline_lmpc.ipynb`` beside them: the
  minimum-lap-time OCP's lap (:func:`racepaper.ocp.min_lap_time`), the physical limit
  (:attr:`OfflineData.min_lap_time`, the bound of :mod:`racepaper.passing`).

Every later notebook reads these files (:func:`load_offline`, which checks every one of them);
none recomputes them.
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

__all__ = ["OfflineData", "collect_laps", "load_offline", "validate_offline", "lmpc_from_data",
           "LAP_COLUMNS", "OCP_COLUMNS"]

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
    ocp: pd.DataFrame | None = None
    """The minimum-lap-time OCP's lap (``ocp.csv``: ``s, t, vx, vy, wz, epsi, ey, a, delta``,
    one row per grid point from ``s = 0`` to the lap length), None when not given."""

    @property
    def min_lap_time(self) -> float:
        """The OCP's lap time [s], the physical limit of the car on this track.

        Raises
        ------
        ValueError
            Without the OCP's lap (``ocp`` is None).
        """
        if self.ocp is None:
            raise ValueError(f"no minimum-lap-time lap (ocp.csv) for track {self.track_name!r}: "
                             "run `make data`")
        return float(self.ocp["t"].iloc[-1] - self.ocp["t"].iloc[0])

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


#: Columns of ``ocp.csv`` (:attr:`racepaper.ocp.OCPResult.trajectory`).
OCP_COLUMNS = ["s", "t", "vx", "vy", "wz", "epsi", "ey", "a", "delta"]


def _bad(path: Path, row: int, what: str) -> ValueError:
    """A ValueError naming the file and the line (the header is line 1)."""
    return ValueError(f"{path}: line {row + 2}: {what} (rebuild the data with `make data`)")


def _read_checked(path: Path, columns, numeric) -> pd.DataFrame:
    """Read a CSV, require ``columns`` and finite values in ``numeric``."""
    try:
        df = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a readable CSV table ({exc}); rebuild the data with "
                         "`make data`") from None
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ValueError(f"{path}: missing column(s) {', '.join(missing)}; rebuild the data "
                         "with `make data`")
    if len(df) == 0:
        raise ValueError(f"{path}: no rows; rebuild the data with `make data`")
    for c in numeric:
        v = pd.to_numeric(df[c], errors="coerce").to_numpy(float)
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raw = df[c].iloc[bad[0]]
            shown = "empty" if pd.isna(raw) else f"{str(raw)!r}"
            raise _bad(path, int(bad[0]), f"column {c} must be a finite number, got {shown}")
        df[c] = v
    return df


def validate_offline(data: OfflineData, folder, lap_length: float, dt: float = 0.1) -> None:
    """Check the stored laps of one track; every violation names the file and the line.

    Checked: each lap's steps are ``0, 1, ...`` with ``t`` advancing by ``dt`` (across laps
    too); each lap is complete, from ``s = 0`` (within its first step) to the lap length
    (within one step of the line), ``s`` never decreasing; the cost-to-go decreases by one per
    step to 1 at the last step before the line; ``lap_times.csv`` lists exactly these laps
    with their controllers and times within one step of their step counts;
    ``time_optimal.csv`` is the fastest LMPC lap's rows; ``ocp.csv`` (when present) runs from
    ``s = 0`` to the lap length with increasing ``t`` from 0.

    Raises
    ------
    ValueError
        On the first violation.
    """
    folder = Path(folder)
    f_laps, f_times = folder / "laps.csv", folder / "lap_times.csv"
    laps = data.laps
    lap = laps["lap"].to_numpy()
    if np.any(lap != np.round(lap)) or np.any(lap < 0):
        j = int(np.flatnonzero((lap != np.round(lap)) | (lap < 0))[0])
        raise _bad(f_laps, j, f"lap number {lap[j]!r} is not a non-negative integer")
    lap = lap.astype(int)
    new_lap = np.r_[True, lap[1:] != lap[:-1]]
    order = lap[new_lap]
    if not np.array_equal(order, np.arange(len(order))):
        j = int(np.flatnonzero(new_lap)[np.flatnonzero(order != np.arange(len(order)))[0]])
        raise _bad(f_laps, j, f"laps must be numbered 0, 1, ... in order, found lap {lap[j]}")
    t = laps["t"].to_numpy(float)
    bad_t = np.flatnonzero(np.abs(np.diff(t) - dt) > 1e-6)
    if bad_t.size:
        j = int(bad_t[0]) + 1
        raise _bad(f_laps, j, f"t = {t[j]:.6g} s does not follow the previous row's "
                              f"{t[j - 1]:.6g} s by one step ({dt} s): rows are missing")
    step = laps["step"].to_numpy(float)
    s = laps["s"].to_numpy(float)
    ctg = laps["cost_to_go"].to_numpy(float)
    starts = np.flatnonzero(new_lap)
    ends = np.r_[starts[1:], len(laps)]
    for k, (a, b) in enumerate(zip(starts, ends)):
        n = b - a
        if not np.array_equal(step[a:b], np.arange(n)):
            j = a + int(np.flatnonzero(step[a:b] != np.arange(n))[0])
            raise _bad(f_laps, j, f"lap {k}: step {step[j]:g} where {j - a} was expected")
        if n < 2:
            raise _bad(f_laps, a, f"lap {k} has {n} row(s): not a lap")
        ds = np.diff(s[a:b])
        if np.any(ds < 0):
            j = a + 1 + int(np.flatnonzero(ds < 0)[0])
            raise _bad(f_laps, j, f"lap {k}: s decreases to {s[j]:.6g} m")
        first_step = max(float(ds[0]), 1e-3)
        if not 0.0 <= s[a] <= 1.5 * first_step + 1e-3:
            raise _bad(f_laps, a, f"lap {k} starts at s = {s[a]:.6g} m, not at the start line "
                                  f"(s = 0 within one step)")
        last_step = max(float(ds[-1]), 1e-3)
        if not 0.0 <= lap_length - s[b - 1] <= 1.5 * last_step + 1e-3:
            raise _bad(f_laps, b - 1, f"lap {k} ends at s = {s[b - 1]:.6g} m, not at the "
                                      f"finish line (lap length {lap_length:.6g} m): the lap is "
                                      "incomplete")
        want = n - np.arange(n)
        if not np.array_equal(ctg[a:b], want):
            j = a + int(np.flatnonzero(ctg[a:b] != want)[0])
            raise _bad(f_laps, j, f"lap {k}: cost_to_go {ctg[j]:g}, expected {want[j - a]} "
                                  "(steps to the finish line, decreasing to 1)")
    lt = data.lap_times
    lt_lap = lt["lap"].to_numpy(float)
    n_laps = len(starts)
    if len(lt) != n_laps or not np.array_equal(lt_lap, np.arange(n_laps)):
        m = min(len(lt), n_laps)
        differ = np.flatnonzero(lt_lap[:m] != np.arange(m))
        j = int(differ[0]) if differ.size else max(m - 1, 0)
        raise _bad(f_times, j, f"{len(lt)} laps listed, laps.csv holds {n_laps} (laps 0, 1, "
                               "...): the two files do not match")
    for k, (a, b) in enumerate(zip(starts, ends)):
        ctrl = str(laps["controller"].iloc[a])
        if str(lt["controller"].iloc[k]) != ctrl:
            raise _bad(f_times, k, f"lap {k}: controller {lt['controller'].iloc[k]!r}, "
                                   f"laps.csv says {ctrl!r}")
        lt_k = float(lt["lap_time"].iloc[k])
        if not (lt_k > 0 and abs((b - a) * dt - lt_k) <= dt + 1e-6):
            raise _bad(f_times, k, f"lap {k}: lap_time {lt_k:.6g} s does not match its "
                                   f"{b - a} steps in laps.csv")
    lm = lt[lt["controller"] == "lmpc"]
    to = data.time_optimal
    f_to = folder / "time_optimal.csv"
    if len(lm):
        best = int(lm.loc[lm["lap_time"].idxmin(), "lap"])
        ref = laps[laps["lap"] == best].reset_index(drop=True)
        num = [c for c in LAP_COLUMNS if c != "controller"]
        if len(to) != len(ref):
            raise _bad(f_to, min(len(to), len(ref)) - 1,
                       f"{len(to)} rows, but the fastest LMPC lap (lap {best}) has {len(ref)}")
        diff = np.abs(to[num].to_numpy(float) - ref[num].to_numpy(float)).max(axis=1)
        if np.any(diff > 1e-9):
            j = int(np.flatnonzero(diff > 1e-9)[0])
            raise _bad(f_to, j, f"differs from the fastest LMPC lap (lap {best}) of laps.csv")
    if data.ocp is not None:
        oc = data.ocp
        f_ocp = folder / "ocp.csv"
        so, tt = oc["s"].to_numpy(float), oc["t"].to_numpy(float)
        if abs(so[0]) > 1e-6 or abs(tt[0]) > 1e-9:
            raise _bad(f_ocp, 0, f"starts at s = {so[0]:.6g} m, t = {tt[0]:.6g} s, not at 0")
        if np.any(np.diff(so) <= 0) or np.any(np.diff(tt) <= 0):
            j = 1 + int(np.flatnonzero((np.diff(so) <= 0) | (np.diff(tt) <= 0))[0])
            raise _bad(f_ocp, j, "s and t must increase")
        if abs(so[-1] - lap_length) > 1e-6:
            raise _bad(f_ocp, len(oc) - 1, f"ends at s = {so[-1]:.6g} m, not at the lap length "
                                           f"{lap_length:.6g} m: the lap is incomplete")


def load_offline(data_dir, track_name: str, require_ocp: bool = False) -> OfflineData:
    """Read and check the files written by :meth:`OfflineData.save` (and ``ocp.csv``).

    Parameters
    ----------
    data_dir : str or os.PathLike
        The data folder (``data/``).
    track_name : str
        A name of :data:`racepaper.track.TRACK_NAMES`.
    require_ocp : bool
        Raise when ``ocp.csv`` is missing (the physical bound needs it); otherwise it is
        read when present.

    Raises
    ------
    FileNotFoundError
        When the data are missing, naming the command that makes them.
    ValueError
        When a file is damaged (a missing column, a non-finite value, an incomplete lap, files
        that do not match each other, see :func:`validate_offline`): the message names the
        file and the line.
    """
    from .params import SimParams
    from .track import Track
    folder = Path(data_dir) / track_name
    files = {k: folder / f"{k}.csv" for k in ("laps", "lap_times", "time_optimal")}
    if require_ocp:
        files["ocp"] = folder / "ocp.csv"
    missing = [str(p) for p in files.values() if not p.is_file()]
    if missing:
        raise FileNotFoundError(f"LMPC data for track {track_name!r} are missing "
                                f"({', '.join(missing)}): run `make data` first")
    num = [c for c in LAP_COLUMNS if c != "controller"]
    laps = _read_checked(files["laps"], LAP_COLUMNS, num)
    lap_times = _read_checked(files["lap_times"], ["lap", "controller", "lap_time"],
                              ["lap", "lap_time"])
    to = _read_checked(files["time_optimal"], LAP_COLUMNS, num)
    f_ocp = folder / "ocp.csv"
    ocp = _read_checked(f_ocp, OCP_COLUMNS, OCP_COLUMNS) if f_ocp.is_file() else None
    data = OfflineData(track_name, laps, lap_times, to, ocp)
    validate_offline(data, folder, Track.from_name(track_name).lap_length, SimParams().dt)
    return data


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
    lmpc.observe_many(X, U)
    lmpc._refresh_laps(s_now=(laps["lap"].max() + 1) * track.lap_length)
    lmpc.learning = bool(learning)
    return lmpc
