"""Scenarios and closed-loop races on them (the paper's Sec. IV), seeded and reproducible.

A :class:`Scenario` is a set of constant-speed opponents placed ahead of the ego.  The ego
starts at the track's origin (``s = 0``) on the time-optimal lap of the offline data, with
that lap's state there (a flying start: the LMPC's safe set is the racing laps), and races
one lap with :class:`racepaper.strategy.RacingStrategy`.

Every result uses the definitions of :mod:`racepaper.passing`, written there once: every gap
between two cars is taken on the circle of the lap (an opponent drawn more than one lap ahead
is where it physically is); an overtake *starts* at the first step the opponent is in the
overtaking range (eq. (5)) and *ends* at the first later step the ego's rear is ahead of the
opponent's front; a race *succeeds* after one lap when the lap is complete, with no collision
(oriented rectangles) and no departure (the footprint beyond the track edge), and every
opponent overtaken, and still behind, at the ego's finish line.

Drawn scenarios are physically possible (:func:`sample_scenario`), hand-built ones are checked
before racing (:func:`racepaper.sim.check_opponents`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from .params import DEADLOCK_S, Config, VehicleParams
from .passing import OvertakeMonitor, overtakes
from .sim import Opponent, Simulator, first_overlap, run_closed_loop

__all__ = ["Scenario", "RaceMetrics", "sample_scenario", "safety_scenarios", "run_scenario",
           "race_metrics", "first_overlap"]


@dataclass(frozen=True)
class Scenario:
    """Opponents placed ahead of an ego that starts at ``s = 0``.

    Raises
    ------
    ValueError
        When ``opponents`` holds anything but :class:`racepaper.sim.Opponent` (naming it).
    """

    seed: int
    """Seed of the case (the scenario draw and the race's noise come from it)."""
    opponents: tuple[Opponent, ...]
    """The opponents (``s0`` relative to the ego's start)."""
    label: str = ""
    """Free text (e.g. the campaign cell)."""
    redraws: int = 0
    """How many draws :func:`sample_scenario` rejected before this one (0 for a hand-built
    scenario)."""

    def __post_init__(self):
        for i, o in enumerate(self.opponents):
            if not isinstance(o, Opponent):
                raise ValueError(f"Scenario: opponent {i} must be an Opponent(s0, ey, vx), "
                                 f"got {o!r}")

    @property
    def n_opponents(self) -> int:
        """Number of opponents."""
        return len(self.opponents)


def sample_scenario(rng: np.random.Generator, n_opponents: int, track, horizon: float,
                    speed=(0.2, 1.4), start=(5.0, 15.0), ey=(-0.7, 0.7),
                    length: float | None = None, width: float | None = None, seed: int = 0,
                    label: str = "",
                    max_tries: int = 1000, clear_ahead: float = 5.0, clear_behind: float = 1.0,
                    ego_pose=None, dt: float = 0.1) -> Scenario:
    """Draw a physically possible scenario: start ``U(start)`` ahead, ``e_y ~ U(ey)``, speed
    ``U(speed)``.

    A draw is rejected and drawn again (the count goes to :attr:`Scenario.redraws`) when

    * two cars' real rectangles (global frame, :func:`racepaper.sim.first_overlap`) overlap
      at the start or at any ``dt`` step up to ``horizon``, driving as drawn (constant speed
      and offset).  The horizon is the time in which the ego races them, 1.5 x the track's
      minimum lap time for
      the campaigns (:func:`racepaper.cases.table3_cases`); later the opponents may drive
      into each other (they do not react);
    * an opponent starts, after wrapping around the lap, less than ``clear_ahead`` ahead of the
      ego's start or less than ``clear_behind`` behind it: Table II's 10-30 m on the 19.23 m
      ``l_shape`` would otherwise put a car right in front of an ego that starts at racing
      speed (measured: 8 of 400 cases collided within the first second);
    * with ``ego_pose``, an opponent overlaps the ego at the start.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the draws.
    n_opponents : int
        Number of opponents (>= 0).
    track : racepaper.track.Track
        The track: its lap length and its geometry (the rectangles' overlap).
    horizon : float
        [s] See above.
    speed, start, ey : (float, float)
        Uniform ranges of speed [m/s], start [m] and lateral offset [m].
    length, width : float, optional
        Car size [m]; default :class:`racepaper.params.VehicleParams`'s.
    seed, label
        Stored in the scenario.
    max_tries : int
        Draws before giving up.
    clear_ahead, clear_behind : float
        [m] See above.
    ego_pose : array_like, shape (3,), optional
        The ego's start pose.
    dt : float
        Step of the overlap check [s].

    Raises
    ------
    ValueError
        For an empty or inverted range, a negative count or horizon, or when ``max_tries``
        draws fail.
    """
    if int(n_opponents) < 0:
        raise ValueError(f"n_opponents must be >= 0, got {n_opponents}")
    for name, (lo, hi) in (("speed", speed), ("start", start), ("ey", ey)):
        if not lo <= hi:
            raise ValueError(f"{name} range {lo}..{hi} is inverted")
    if speed[0] < 0:
        raise ValueError(f"speed range {speed} must be non-negative")
    if not (math.isfinite(float(horizon)) and float(horizon) >= 0.0):
        raise ValueError(f"horizon = {horizon!r} s must be finite and >= 0")
    veh = VehicleParams()
    length = veh.length if length is None else float(length)
    width = veh.width if width is None else float(width)
    lap = float(track.lap_length)
    for tries in range(max_tries):
        s0 = rng.uniform(*start, size=n_opponents)
        e = rng.uniform(*ey, size=n_opponents)
        v = rng.uniform(*speed, size=n_opponents)
        w = np.mod(s0, lap)
        if not np.all((w >= clear_ahead) & (w <= lap - clear_behind)):
            continue
        opp = tuple(Opponent(float(a), float(b), float(c)) for a, b, c in zip(s0, e, v))
        if first_overlap(opp, track, horizon, length, width, dt, ego_pose) is None:
            return Scenario(seed=int(seed), opponents=opp, label=label, redraws=tries)
    raise ValueError(f"could not place {n_opponents} opponents without overlap within "
                     f"{horizon:g} s in {max_tries} draws")


def safety_scenarios(track, horizon: float, n_per_count: int = 10, counts=(1, 2, 3),
                     seed: int = 2022, speed=(0.2, 1.4), start=(5.0, 15.0)) -> list[Scenario]:
    """The fixed safety set: ``n_per_count`` scenarios for each number of opponents.

    Scenario ``i`` with ``n`` opponents is drawn (:func:`sample_scenario` on ``track`` with
    ``horizon``) from ``numpy.random.default_rng([seed, n, i])`` and gets the seed
    ``1000 n + i``, so a case depends on nothing else and the set with ``n_per_count = 2``
    (``make test``) is the first two of each count of the full set (``n_per_count = 10``,
    ``make bench``).
    """
    if int(n_per_count) < 0:
        raise ValueError(f"n_per_count must be >= 0, got {n_per_count}")
    out = []
    for n in counts:
        for i in range(int(n_per_count)):
            rng = np.random.default_rng([seed, int(n), i])
            out.append(sample_scenario(rng, int(n), track, horizon, speed, start,
                                       seed=1000 * int(n) + i, label=f"n={n}"))
    return out


@dataclass(eq=False)
class RaceMetrics:
    """Outcome of one race (definitions: :mod:`racepaper.passing`); :meth:`as_row` flattens it
    into a campaign's case row."""

    seed: int
    """The scenario's seed."""
    label: str
    """The scenario's label."""
    n_opponents: int
    """Opponents in the race."""
    redraws: int
    """Draws the scenario's sampler rejected before it."""
    status: str
    """The closed loop's status (``"ok"``: the lap, or the stop rule, was reached)."""
    message: str
    """Why the race ended otherwise."""
    complete: bool
    """``status == "ok"``."""
    collisions: int
    """Steps in contact with an opponent."""
    collision_cause: str
    """:func:`racepaper.sim.collision_cause` at the first contact (``""``: none)."""
    departures: int
    """Steps with the footprint beyond the track edge."""
    failures: int
    """Ego steps whose solver failed (a fallback applied)."""
    lap_time: float
    """The first lap's time [s] (NaN: none)."""
    overtake_steps: int
    """Steps in mode ``"overtake"``."""
    follow_steps: int
    """Steps in mode ``"follow"``."""
    planner_ms_mean: float
    """Mean planner time over the overtaking and following steps [ms] (the next five
    fields: over the same steps)."""
    controller_ms_mean: float
    """Mean MPC-CBF time [ms]."""
    planner_ms_median: float
    """Median planner time [ms]."""
    controller_ms_median: float
    """Median MPC-CBF time [ms]."""
    planner_ms_max: float
    """Longest planner time [ms]."""
    controller_ms_max: float
    """Longest MPC-CBF time [ms]."""
    lmpc_ms_median: float
    """Median LMPC time over its steps [ms]."""
    overtakes: list
    """One :class:`racepaper.passing.OvertakeOutcome` per opponent."""
    steps: list
    """Per overtaking step: ``[opponents in range, planner_ms, controller_ms]``."""
    overtaken: int
    """Opponents overtaken (at the finish line with ``stop="lap"``)."""
    all_overtaken: bool
    """Every opponent overtaken."""
    overtake_time_max: float
    """Longest overtaking time [s] (NaN unless every overtake ended)."""
    min_distance: float
    """Smallest centre distance to any opponent [m] (NaN: no opponent)."""
    deadlock: bool
    """More than :data:`racepaper.params.DEADLOCK_S` in a row in range of an opponent and not
    ahead of it."""
    success: bool
    """Complete, no collision, no departure, every opponent overtaken."""
    solver: dict = field(default_factory=dict)
    """Every solver's counters (:meth:`racepaper.strategy.RacingStrategy.stats`; empty
    without a racer)."""

    @property
    def pass_times(self) -> list[float]:
        """The end of each opponent's overtake [s] (NaN: it did not end)."""
        return [o.end for o in self.overtakes]

    def as_row(self) -> dict:
        """One flat dict: the fields in order, with per opponent ``i``
        ``overtake_start_i``, ``overtake_end_i``, ``overtake_time_i`` where ``overtakes`` is,
        ``pass_times`` after ``all_overtaken``, and the solver counters last."""
        out: dict = {}
        for f in fields(self):
            if f.name == "solver":
                continue
            if f.name == "overtakes":
                for i, o in enumerate(self.overtakes):
                    out.update({f"overtake_start_{i}": o.start, f"overtake_end_{i}": o.end,
                                f"overtake_time_{i}": o.time})
                continue
            out[f.name] = getattr(self, f.name)
            if f.name == "all_overtaken":
                out["pass_times"] = self.pass_times
        out.update(self.solver)
        return out


def race_metrics(res, scenario: Scenario, track, length: float | None = None, racer=None,
                 planner_params=None, dt: float = 0.1, stop: str = "lap",
                 opponents_from_log: bool = False) -> RaceMetrics:
    """Outcome of one race (definitions: :mod:`racepaper.passing`).

    ``stop="lap"`` (Table III): an opponent is overtaken when it is at the finish line (the
    first step with the lap complete); ``stop="overtake"`` (Table II): when its overtake ended.
    With ``racer`` its solvers' counters go to :attr:`RaceMetrics.solver`.
    ``opponents_from_log``: the opponents' ``s`` and ``v_x`` at each step are read from the
    log (opponents that react, :mod:`racepaper.traffic`) instead of their constant speeds.
    """
    from .planning.geometry import in_overtaking_range

    length = VehicleParams().length if length is None else float(length)
    # the ego's columns as arrays (the driven steps: without the final "done"/"timeout" row)
    log = res.log
    ego_rows = res._ego_rows()
    mode_all = log["mode"].to_numpy()[ego_rows]
    keep = ~np.isin(mode_all, ["done", "timeout"]) if len(ego_rows) > 1 \
        else np.ones(len(ego_rows), dtype=bool)
    t_all = log["t"].to_numpy()[ego_rows]
    s_all = log["s"].to_numpy()[ego_rows]
    vx_all = log["vx"].to_numpy()[ego_rows]
    t, s, vx, mode = t_all[keep], s_all[keep], vx_all[keep], mode_all[keep]
    ego = {c: log[c].to_numpy(float)[ego_rows][keep] for c in ("planner_ms", "controller_ms")}

    def stat(col, mask, fn):
        v = ego[col][mask]
        v = v[np.isfinite(v)]
        return float(fn(v)) if v.size else np.nan

    ot = np.isin(mode, ["overtake", "follow"])
    times = {}
    for name, fn in (("mean", np.mean), ("median", np.median), ("max", np.max)):
        times[f"planner_ms_{name}"] = stat("planner_ms", ot, fn)
        times[f"controller_ms_{name}"] = stat("controller_ms", ot, fn)
    # the definitions of racepaper.passing over every logged step, the final one included
    # a complete race's last row is the step at which the lap was done: the finish line
    finish = len(s_all) - 1 if stop == "lap" else None
    opp = scenario.opponents
    if opponents_from_log:
        rows = [res.log[res.log["vehicle"] == f"opp{i}"] for i in range(len(opp))]
        s_opp = np.stack([r["s"].to_numpy(float) for r in rows], axis=1) if opp \
            else np.zeros((len(t_all), 0))
        v_opp = np.stack([r["vx"].to_numpy(float) for r in rows], axis=1) if opp \
            else np.zeros((len(t_all), 0))
    else:
        s_opp = np.stack([o.s_at(t_all) for o in opp], axis=1) if opp \
            else np.zeros((len(t_all), 0))
        v_opp = [o.vx for o in opp]
    res_o = overtakes(t_all, s_all, vx_all, s_opp, v_opp,
                      track, length, planner_params, finish=finish)
    if stop == "lap" and res.status != "ok":
        res_o = [r.__class__(r.start, r.end, False, r.behind_s) for r in res_o]
    n_in_range = np.zeros(len(t), dtype=int)
    for i in range(len(opp)):
        v_i = v_opp[:len(t), i] if opponents_from_log else v_opp[i]
        n_in_range += np.asarray(in_overtaking_range(s, vx, s_opp[:len(t), i], v_i, track,
                                                     planner_params), dtype=int)
    durations = [r.time for r in res_o]
    # centre distance to every opponent over the race
    log_xy = np.column_stack([log["X"].to_numpy(float), log["Y"].to_numpy(float)])
    exy = log_xy[ego_rows]
    vehicle = log["vehicle"].to_numpy()
    dmin = np.inf
    for i in range(len(opp)):
        oxy = log_xy[vehicle == f"opp{i}"][:len(exy)]
        if len(oxy):
            dmin = min(dmin, float(np.min(np.hypot(*(exy[:len(oxy)] - oxy).T))))
    # per-step solve times of the overtaking steps, with the opponents in range at each
    pm = ego["planner_ms"]
    cm = ego["controller_ms"]
    complete = res.status == "ok"
    collisions = res.n_collisions
    all_overtaken = bool(all(r.passed for r in res_o))
    return RaceMetrics(
        seed=scenario.seed, label=scenario.label, n_opponents=scenario.n_opponents,
        redraws=int(scenario.redraws), status=res.status, message=res.message,
        complete=complete, collisions=collisions,
        collision_cause=str(res.collisions["cause"].iloc[0]) if len(res.collisions) else "",
        departures=res.n_departures, failures=res.n_failures,
        lap_time=float(res.laps["lap_time"].iloc[0]) if len(res.laps) else np.nan,
        overtake_steps=int((mode == "overtake").sum()),
        follow_steps=int((mode == "follow").sum()), **times,
        lmpc_ms_median=stat("controller_ms", mode == "lmpc", np.median),
        overtakes=list(res_o),
        steps=[[int(n_in_range[k]), float(pm[k]), float(cm[k])] for k in np.flatnonzero(ot)],
        overtaken=int(sum(r.passed for r in res_o)), all_overtaken=all_overtaken,
        overtake_time_max=(float(np.max(durations)) if durations
                           and np.all(np.isfinite(durations)) else np.nan),
        min_distance=dmin if np.isfinite(dmin) else np.nan,
        deadlock=bool(any(r.behind_s > DEADLOCK_S for r in res_o)),
        success=bool(complete and collisions == 0 and res.n_departures == 0 and all_overtaken),
        # every solver's counters (controllers.base.SolverStats)
        solver=racer.stats() if racer is not None else {})


def flying_start(data) -> np.ndarray:
    """The ego's initial state: the stored time-optimal lap's state at the origin, ``s = 0``."""
    from .params import STATE_NAMES
    to = data.time_optimal.sort_values("s")
    x0 = to.iloc[0][list(STATE_NAMES)].to_numpy(float)
    x0[4] = 0.0
    return x0


def run_scenario(racer, scenario: Scenario, data, config=None, t_max: float = 60.0,
                 case: int = 0, model=None, stop: str = "lap"):
    """Race ``scenario`` with ``racer`` (a :class:`RacingStrategy`) from the origin.

    ``stop="lap"``: one lap (Table III); ``stop="overtake"``: until every opponent has been
    overtaken plus one second, or ``t_max`` (Table II).  The noise comes from
    ``numpy.random.default_rng([scenario.seed, 1])``.  Returns ``(ClosedLoopResult,
    RaceMetrics)``.
    """
    if stop not in ("lap", "overtake"):
        raise ValueError(f"stop must be 'lap' or 'overtake', got {stop!r}")
    track = racer.track
    if model is None:
        # the racer's own model when it is the plant's: its compiled step is built once per
        # process, not per race (0.2 s a race); the same function, so the same numbers
        mine = getattr(getattr(racer, "lmpc", None), "model", None)
        cfg = config or Config()
        if mine is not None and mine.vehicle == cfg.vehicle and mine.sim == cfg.sim:
            model = mine
    sim = Simulator(track, config, rng=np.random.default_rng([scenario.seed, 1]), model=model)
    length = sim.config.vehicle.length
    stop_fn, n_laps = None, 1
    if stop == "overtake":
        n_laps = 10 ** 6
        passed_at = [None]
        monitor = OvertakeMonitor(scenario.opponents, track, length, racer.planner.params)

        def stop_fn(t, x):
            if passed_at[0] is None and monitor.update(t, x):
                passed_at[0] = t
            return passed_at[0] is not None and t >= passed_at[0] + 1.0

    res = run_closed_loop(sim, racer, flying_start(data), scenario.opponents, n_laps=n_laps,
                          t_max=t_max, case=case, stop=stop_fn)
    return res, race_metrics(res, scenario, track, length, racer=racer,
                             planner_params=racer.planner.params, dt=sim.dt, stop=stop)
