"""Multi-vehicle closed loop: one ego vehicle driven by a controller, opponents at constant speed.

The ego is integrated by :meth:`racepaper.dynamics.VehicleModel.sim_step_function` (100 Euler
sub-steps at 1 ms per 0.1 s control period, compiled), then the process noise of
:class:`racepaper.params.NoiseParams` is drawn from the caller's ``numpy.random.Generator``.
Opponents move along a constant lateral offset at constant speed (the paper's setup); their
future is known exactly, so controllers may query :meth:`RaceState.opponents_at`.

Every step checks the ego for collisions with each opponent (oriented ``l x d`` rectangles in
the global frame, separating-axis test) and for track departures (any corner of the footprint
beyond the track edge), and records lap times.  A non-finite state or an input outside its
bounds stops the run with ``status="error"`` and a message naming the step; nothing is
propagated silently.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import ClassVar, Protocol, Sequence

import numpy as np
import pandas as pd

from .codegen import BufferedFunction
from .dynamics import NXG, VehicleModel
from .params import NX, STATE_NAMES, Config, VehicleParams

__all__ = [
    "Opponent", "RaceState", "ControlAction", "Controller", "Simulator", "SimulationError",
    "ClosedLoopResult", "run_closed_loop", "rectangles_overlap", "LOG_COLUMNS",
    "check_opponents", "first_overlap", "opponent_poses", "collision_cause", "COLLISION_CAUSES",
]

#: Columns of the closed-loop log, one row per vehicle per control step.
LOG_COLUMNS = ["case", "t", "vehicle", *STATE_NAMES, "X", "Y", "psi", "a", "delta", "lap",
               "mode", "region", "solve_ms", "planner_ms", "controller_ms", "success"]


class SimulationError(RuntimeError):
    """A run cannot continue: non-finite state, or an input outside its bounds."""


@dataclass(frozen=True)
class Opponent:
    """A vehicle driving at constant speed ``vx`` along the constant lateral offset ``ey``.

    Raises
    ------
    ValueError
        When a field is not a finite number or ``vx < 0`` (the message names the field).
        What depends on the track (``e_y`` on it, no overlap at the start) is checked by
        :func:`check_opponents` before every race.
    """

    s0: float
    """Start position along the centre line [m] (cumulative, may exceed one lap: the car is
    where ``s0`` is on the lap circle)."""
    ey: float
    """Constant lateral offset [m]."""
    vx: float
    """Constant speed [m/s], >= 0."""
    predicted: ClassVar[bool] = False
    """Whether the controller knows this car's future only by a prediction from its
    measurement (:class:`racepaper.traffic.PredictedOpponent`): False for the paper's
    opponent, whose future is exactly this constant-speed motion."""

    def __post_init__(self):
        for name in ("s0", "ey", "vx"):
            v = getattr(self, name)
            try:
                ok = not isinstance(v, bool) and math.isfinite(float(v))
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise ValueError(f"Opponent: field {name} = {v!r} must be a finite number")
        if float(self.vx) < 0.0:
            raise ValueError(f"Opponent: field vx = {self.vx!r} m/s must be >= 0")

    def s_at(self, t):
        """Cumulative ``s`` at time(s) ``t``."""
        return self.s0 + self.vx * np.asarray(t, dtype=float)


def opponent_poses(opponents: Sequence[Opponent], track, t) -> np.ndarray:
    """Global poses ``(X, Y, psi)`` of the opponents at time(s) ``t``, shape ``t.shape + (n, 3)``.

    An opponent drives along its constant offset with the centre line's heading.
    """
    t = np.asarray(t, dtype=float)
    s = np.stack([o.s_at(t) for o in opponents], axis=-1) if opponents else \
        np.zeros(t.shape + (0,))
    ey = np.broadcast_to(np.array([o.ey for o in opponents], dtype=float), s.shape)
    X, Y, psi = track.to_global(s, ey)
    return np.stack([np.asarray(X), np.asarray(Y), np.asarray(psi)], axis=-1)


def first_overlap(opponents, track, horizon: float, length: float | None = None,
                  width: float | None = None, dt: float = 0.1, ego_pose=None):
    """The first step at which two cars' rectangles overlap, driving as drawn, or None.

    Parameters
    ----------
    opponents : sequence of Opponent
        Constant-speed opponents.
    track : racepaper.track.Track
        The track (rectangles in the global frame, headings of the centre line).
    horizon : float
        Checked at ``t = 0, dt, ...`` up to ``horizon`` [s].
    length, width : float, optional
        Car size [m]; default :class:`racepaper.params.VehicleParams`'s.
    dt : float
        Step [s].
    ego_pose : array_like, shape (3,), optional
        The ego's start pose ``(X, Y, psi)``: checked against every opponent at ``t = 0``.

    Returns
    -------
    tuple or None
        ``(t, i, j)`` (``j = -1`` for the ego), None when no two cars ever overlap.
    """
    veh = VehicleParams()
    length = veh.length if length is None else float(length)
    width = veh.width if width is None else float(width)
    opp = list(opponents)
    if ego_pose is not None and opp:
        hit = rectangles_overlap(np.asarray(ego_pose, dtype=float),
                                 opponent_poses(opp, track, 0.0), length, width)
        if hit.any():
            return 0.0, int(np.argmax(hit)), -1
    if len(opp) < 2:
        return None
    t = np.arange(int(math.floor(horizon / dt + 1e-9)) + 1) * dt
    poses = opponent_poses(opp, track, t)                        # (K, n, 3)
    for i in range(len(opp)):
        for j in range(i):
            hit = rectangles_overlap(poses[:, i], poses[:, j], length, width)
            if hit.any():
                return float(t[int(np.argmax(hit))]), i, j
    return None



def check_opponents(opponents: Sequence[Opponent], track, vehicle=None, ego_pose=None) -> None:
    """Check hand-built or drawn opponents before a race.

    Parameters
    ----------
    opponents : sequence of Opponent
        The opponents.
    track : racepaper.track.Track
        The track.
    vehicle : racepaper.params.VehicleParams, optional
        The cars' size (every car has it).
    ego_pose : array_like, shape (3,), optional
        The ego's global start pose ``(X, Y, psi)``; with it, no opponent may overlap the ego.

    Raises
    ------
    ValueError
        Naming the opponent and the field: not an :class:`Opponent`, its footprint off the
        track (``|e_y| > half_width - width / 2``), or its rectangle overlapping the ego's or
        another opponent's at the start (:func:`first_overlap` at ``t = 0``).
    """
    veh = vehicle or VehicleParams()
    opp = list(opponents)
    for i, o in enumerate(opp):
        if not isinstance(o, Opponent):
            raise ValueError(f"opponent {i}: expected an Opponent(s0, ey, vx), got {o!r}")
        lim = track.half_width - 0.5 * veh.width
        if abs(o.ey) > lim + 1e-9:
            raise ValueError(f"opponent {i}: field ey = {o.ey!r} m puts its footprint off the "
                             f"track (|e_y| must be <= half_width - width/2 = {lim:g} m)")
    hit = first_overlap(opp, track, 0.0, veh.length, veh.width, ego_pose=ego_pose)
    if hit is not None:
        _, i, j = hit
        what = "puts it on top of the ego" if j < 0 else f"overlaps opponent {j}"
        raise ValueError(f"opponent {i}: field s0 = {opp[i].s0!r} m (ey = {opp[i].ey!r} m) "
                         f"{what} at the start")


#: Values of ``collision_cause`` (:func:`collision_cause`).
COLLISION_CAUSES = ("ego_into_opponent", "opponent_from_behind", "side_contact")


def collision_cause(ego_pose, opp_pose, length: float, width: float) -> str:
    """How two overlapping cars touch: the ego's front into the opponent's rear, the opponent's
    front into the ego's rear, or side to side.

    The ego's centre is expressed in the opponent's body frame, ``(dx, dy)``; the two
    rectangles' penetration depths along its axes are ``l - |dx|`` and ``d - |dy|``.  The
    contact is end-on when the longitudinal depth is the smaller one (the cars meet front to
    rear): ``"ego_into_opponent"`` when the ego is behind (``dx < 0``),
    ``"opponent_from_behind"`` when it is ahead; otherwise ``"side_contact"``.
    """
    ex, ey_, _ = np.asarray(ego_pose, dtype=float)
    ox, oy, opsi = np.asarray(opp_pose, dtype=float)
    c, s = math.cos(opsi), math.sin(opsi)
    dx = c * (ex - ox) + s * (ey_ - oy)
    dy = -s * (ex - ox) + c * (ey_ - oy)
    if length - abs(dx) <= width - abs(dy):
        return "ego_into_opponent" if dx < 0 else "opponent_from_behind"
    return "side_contact"


@dataclass
class RaceState:
    """What a controller may see at one control step."""

    t: float
    """Time [s]."""
    x: np.ndarray
    """Ego Frenet state ``[vx, vy, wz, epsi, s, ey]`` (``s`` cumulative)."""
    track: object
    """The :class:`racepaper.track.Track`."""
    opponents: Sequence[Opponent] = ()
    """All opponents."""
    dt: float = 0.1
    """Control period [s]."""

    def opponents_at(self, k: int = 0) -> np.ndarray:
        """Opponents' ``(s, ey, vx)`` at ``t + k dt``, shape (n, 3) (``s`` cumulative)."""
        tk = self.t + k * self.dt
        return np.array([[o.s_at(tk), o.ey, o.vx] for o in self.opponents]).reshape(-1, 3)

    def predicted(self) -> np.ndarray:
        """Per opponent, whether its future is only predicted (:attr:`Opponent.predicted`),
        shape (n,) bool, in the order of :meth:`opponents_at`."""
        return np.array([bool(o.predicted) for o in self.opponents], dtype=bool)

    def lateral_rates(self) -> np.ndarray:
        """Per opponent, its measured lateral rate ``d e_y / dt`` [m/s] where the controller
        has one (:attr:`racepaper.traffic.PredictedOpponent.ey_rate`), else 0 (the paper's
        opponent keeps its offset), shape (n,), in the order of :meth:`opponents_at`."""
        return np.array([float(getattr(o, "ey_rate", 0.0)) for o in self.opponents])


@dataclass
class ControlAction:
    """A controller's answer for one step."""

    u: np.ndarray
    """Input ``[a, delta]`` to apply."""
    mode: str = "tracking"
    """Which strategy produced it (e.g. ``pid``, ``mpc``, ``lmpc``, ``overtake``)."""
    solve_ms: float = float("nan")
    """Solver time of this step [ms], all solves together (NaN for controllers without a
    solver)."""
    planner_ms: float = float("nan")
    """The overtaking planner's time this step [ms] (NaN when it did not run)."""
    controller_ms: float = float("nan")
    """The tracking controller's (LMPC, MPC-CBF, ...) solve time this step [ms]."""
    success: bool = True
    """False when the solver failed and a fallback input was applied."""
    region: int = -1
    """The overtaking planner's chosen homotopy region (-1 when not overtaking, or when
    following with every corridor closed)."""
    info: dict = field(default_factory=dict)
    """Anything else worth logging (not stored in the tidy log)."""


class Controller(Protocol):
    """Anything with ``reset()`` and ``control(state) -> ControlAction``."""

    def reset(self) -> None: ...

    def control(self, state: RaceState) -> ControlAction: ...


def _corners(X, Y, psi, length, width):
    """Corners of oriented rectangles, shape (n, 4, 2)."""
    X, Y, psi = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (X, Y, psi))
    c, s = np.cos(psi), np.sin(psi)
    hl, hw = 0.5 * length, 0.5 * width
    local = np.array([[hl, hw], [hl, -hw], [-hl, -hw], [-hl, hw]])
    cx = X[:, None] + local[None, :, 0] * c[:, None] - local[None, :, 1] * s[:, None]
    cy = Y[:, None] + local[None, :, 0] * s[:, None] + local[None, :, 1] * c[:, None]
    return np.stack([cx, cy], axis=-1)


def rectangles_overlap(pose_a, pose_b, length: float, width: float) -> np.ndarray:
    """Separating-axis test between oriented ``length x width`` rectangles.

    Parameters
    ----------
    pose_a, pose_b : array_like, shape (3,) or (n, 3)
        ``(X, Y, psi)`` of the rectangles' centres; broadcast against each other.
    length, width : float
        Rectangle size [m].

    Returns
    -------
    numpy.ndarray of bool, shape (n,)
        True where the rectangles intersect (touching counts as intersecting).
    """
    pa, pb = np.broadcast_arrays(np.atleast_2d(np.asarray(pose_a, dtype=float)),
                                 np.atleast_2d(np.asarray(pose_b, dtype=float)))
    # rectangles farther apart than twice their circumradius cannot touch: test only the rest
    d2 = (pa[:, 0] - pb[:, 0]) ** 2 + (pa[:, 1] - pb[:, 1]) ** 2
    near = d2 <= (length ** 2 + width ** 2) * (1.0 + 1e-9)
    if not near.all():
        out = np.zeros(pa.shape[0], dtype=bool)
        if near.any():
            out[near] = _sat_overlap(pa[near], pb[near], length, width)
        return out
    return _sat_overlap(pa, pb, length, width)


def _sat_overlap(pa, pb, length: float, width: float) -> np.ndarray:
    """The separating-axis test of :func:`rectangles_overlap` on (n, 3) poses."""
    ca_ = _corners(pa[:, 0], pa[:, 1], pa[:, 2], length, width)
    cb_ = _corners(pb[:, 0], pb[:, 1], pb[:, 2], length, width)
    overlap = np.ones(pa.shape[0], dtype=bool)
    for psi in (pa[:, 2], pb[:, 2]):
        for ang in (psi, psi + 0.5 * np.pi):
            axis = np.stack([np.cos(ang), np.sin(ang)], axis=-1)[:, None, :]
            pa_ = np.sum(ca_ * axis, axis=-1)
            pb_ = np.sum(cb_ * axis, axis=-1)
            sep = (pa_.max(1) < pb_.min(1)) | (pb_.max(1) < pa_.min(1))
            overlap &= ~sep
    return overlap


class Simulator:
    """The ego vehicle's plant on a track: compiled 1 kHz integration plus seeded noise.

    Parameters
    ----------
    track : racepaper.track.Track
        The track.
    config : Config, optional
        Vehicle, limits, noise and time discretisation.
    rng : numpy.random.Generator, optional
        Source of every random draw.  Required when the noise is enabled.
    model : VehicleModel, optional
        A model to reuse (its compiled step is cached per track).
    """

    def __init__(self, track, config: Config | None = None, rng: np.random.Generator | None = None,
                 model: VehicleModel | None = None):
        self.track = track
        self.config = config or Config()
        if self.config.noise.enabled and not isinstance(rng, np.random.Generator):
            raise ValueError("noise is enabled: pass rng=numpy.random.default_rng(seed) "
                             "(or switch it off with NoiseParams(enabled=False))")
        self.rng = rng
        self.model = model or VehicleModel(self.config.vehicle, self.config.sim)
        self.dt = self.model.dt
        # the compiled step on preallocated buffers (one per simulator: not reentrant)
        self._step = BufferedFunction(self.model.sim_step_function(track))
        nz = self.config.noise
        self._noise_std = np.asarray(nz.std, dtype=float)
        self._noise_clip = np.asarray(nz.clip, dtype=float)

    def initial_state(self, s: float = 0.0, ey: float = 0.0, vx: float = 0.0, epsi: float = 0.0,
                      vy: float = 0.0, wz: float = 0.0) -> np.ndarray:
        """Simulator state ``[vx, vy, wz, epsi, s, ey, X, Y, psi]`` with a consistent global pose."""
        X, Y, psi_c = self.track.to_global(s, ey)
        return np.array([vx, vy, wz, epsi, s, ey, float(X), float(Y), float(psi_c) + epsi])

    def check_input(self, u) -> np.ndarray:
        """Return ``u`` as an array, or raise :class:`SimulationError` if it is not admissible."""
        u = np.asarray(u, dtype=float).reshape(-1)
        lim = self.config.limits
        if u.shape != (2,) or not np.isfinite(u).all():
            raise SimulationError(f"input must be two finite numbers [a, delta], got {u!r}")
        tol = 1e-6
        if not (lim.a_min - tol <= u[0] <= lim.a_max + tol):
            raise SimulationError(f"acceleration a={u[0]:.4g} outside [{lim.a_min}, {lim.a_max}]")
        if abs(u[1]) > lim.delta_max + tol:
            raise SimulationError(f"steering delta={u[1]:.4g} outside +-{lim.delta_max}")
        return u

    def step(self, xg, u, noise: bool | None = None) -> np.ndarray:
        """Advance one control period from simulator state ``xg`` under input ``u``.

        Parameters
        ----------
        xg : array_like, shape (9,)
            ``[vx, vy, wz, epsi, s, ey, X, Y, psi]``.
        u : array_like, shape (2,)
            ``[a, delta]``, held over the period; must be inside the input bounds.
        noise : bool, optional
            Override ``config.noise.enabled`` for this step.

        Returns
        -------
        numpy.ndarray, shape (9,)
        """
        return self._advance(xg, self.check_input(u), noise)

    def _advance(self, xg, u: np.ndarray, noise: bool | None = None) -> np.ndarray:
        """:meth:`step` for an input already checked by :meth:`check_input`."""
        xg = np.asarray(xg, dtype=float)
        if xg.shape != (NXG,) or not np.isfinite(xg).all():
            raise SimulationError(f"state must be 9 finite numbers, got {xg!r}")
        out = self._step(xg, u)[0].ravel()
        use_noise = self.config.noise.enabled if noise is None else noise
        if use_noise:
            if self.rng is None:
                raise ValueError("noise requested but the simulator has no rng")
            draw = self.rng.normal(0.0, self._noise_std)
            out[:3] += self.config.noise.gain * np.clip(draw, -self._noise_clip, self._noise_clip)
        if not np.isfinite(out).all():
            raise SimulationError(f"non-finite state after the step: {out!r}")
        return out

    def departed(self, s, ey, epsi) -> np.ndarray:
        """True where any corner of the footprint is beyond the track edge (|e_y| test)."""
        v = self.config.vehicle
        reach = 0.5 * (v.length * np.abs(np.sin(epsi)) + v.width * np.abs(np.cos(epsi)))
        return np.abs(np.asarray(ey)) + reach > self.track.half_width


@dataclass
class ClosedLoopResult:
    """Outcome of :func:`run_closed_loop`."""

    log: pd.DataFrame
    """Tidy log, one row per vehicle per control step, columns :data:`LOG_COLUMNS`."""
    laps: pd.DataFrame
    """One row per completed ego lap: ``lap, t_start, t_end, lap_time``."""
    collisions: pd.DataFrame
    """One row per (step, opponent) in contact: ``t, opponent, cause`` (:func:`collision_cause`
    at that step)."""
    departures: pd.DataFrame
    """One row per step with the ego's footprint beyond the track edge: ``t, s, ey``."""
    status: str
    """``"ok"`` (laps done), ``"timeout"`` (t_max reached) or ``"error"``."""
    message: str = ""
    """Why the run stopped, when it is not ``ok``."""
    wall_time: float = 0.0
    """Wall-clock time of the run [s]."""

    @property
    def n_collisions(self) -> int:
        """Number of steps with the ego in contact with some opponent."""
        return int(self.collisions["t"].nunique()) if len(self.collisions) else 0

    @property
    def n_departures(self) -> int:
        """Number of steps with the ego beyond the track edge."""
        return len(self.departures)

    def _ego_rows(self) -> np.ndarray:
        """Positions of the ego's rows in the log (computed once per log)."""
        cached = self.__dict__.get("_ego_rows_cache")
        if cached is None or cached[0] is not self.log:
            rows = np.flatnonzero(self.log["vehicle"].to_numpy() == "ego")
            cached = self.__dict__["_ego_rows_cache"] = (self.log, rows)
        return cached[1]

    @property
    def n_failures(self) -> int:
        """Number of ego steps whose solver failed (a fallback input was applied)."""
        ok = self.log["success"].to_numpy()[self._ego_rows()]
        return int((~ok.astype(bool)).sum())

    @property
    def ego(self) -> pd.DataFrame:
        """The ego's rows of the log."""
        return self.log.iloc[self._ego_rows()].reset_index(drop=True)


def run_closed_loop(sim: Simulator, controller: Controller, x0, opponents: Sequence[Opponent] = (),
                    n_laps: int = 1, t_max: float | None = None, case: int = 0,
                    progress: bool = False, stop=None) -> ClosedLoopResult:
    """Drive the ego with ``controller`` until it completes ``n_laps`` laps or ``t_max`` passes.

    Parameters
    ----------
    sim : Simulator
        The plant.
    controller : Controller
        Called once per control step with a :class:`RaceState`.
    x0 : array_like, shape (6,) or (9,)
        Initial Frenet state (global pose derived from the track) or full simulator state.
    opponents : sequence of Opponent
        Constant-speed opponents.
    n_laps : int
        Number of finish-line crossings (``s`` passing a multiple of the lap length) after
        which the run stops.  The first lap's time is measured from the start.
    t_max : float, optional
        Time limit [s]; default ``120 n_laps``.
    case : int
        Value of the ``case`` column of the log.
    progress : bool
        Show a tqdm progress bar over the laps.
    stop : callable, optional
        ``stop(t, x) -> bool`` on the ego's Frenet state (``s`` cumulative), checked every
        step: when True the run ends with ``status="ok"`` (e.g. once an overtake is done).

    Returns
    -------
    ClosedLoopResult

    Raises
    ------
    ValueError
        Before racing: an opponent that fails :func:`check_opponents` (off the track, on top
        of the ego or of another opponent at the start), or more opponents than the
        controller's ``max_opponents`` (when it has one): no car is ever ignored.
    """
    if n_laps < 1:
        raise ValueError(f"n_laps must be >= 1, got {n_laps}")
    track, dt = sim.track, sim.dt
    L = track.lap_length
    t_max = 120.0 * n_laps if t_max is None else float(t_max)
    x0 = np.asarray(x0, dtype=float)
    xg = sim.initial_state(*x0[[4, 5, 0, 3, 1, 2]]) if x0.shape == (NX,) else x0.copy()
    lap0 = int(np.floor(xg[4] / L + 1e-12))   # laps are counted at the finish line s = k L
    vehicle = sim.config.vehicle
    opp = list(opponents)
    check_opponents(opp, track, vehicle, ego_pose=xg[[6, 7, 8]])
    cap = getattr(controller, "max_opponents", None)
    if cap is not None and len(opp) > int(cap):
        raise ValueError(f"{len(opp)} opponents, but the controller handles at most {int(cap)} "
                         "(PlannerParams.max_opponents, MPCCBFParams.max_opponents)")
    controller.reset()
    rows_x, rows_u, rows_meta = [], [], []
    laps, collisions, departures = [], [], []
    status, message = "timeout", f"t_max = {t_max} s reached"
    lap_start_t, laps_done = 0.0, 0
    bar = None
    if progress:
        from .progress import bar as progress_bar
        bar = progress_bar(n_laps, f"{sim.track.name} laps", "lap")
    wall0 = time.perf_counter()
    n_steps = int(math.ceil(t_max / dt - 1e-9))
    # the opponents' poses at every step, computed at once (the same elementwise operations
    # as one step at a time, so the same numbers), and the squared distance within which two
    # rectangles may touch (rectangles_overlap's own pre-test: the SAT runs only there)
    poses = opponent_poses(opp, track, np.arange(n_steps + 1) * dt) if opp else None
    touch2 = (vehicle.length ** 2 + vehicle.width ** 2) * (1.0 + 1e-9)
    t = 0.0
    for k in range(n_steps + 1):
        t = k * dt
        # --- checks on the current state
        if opp:
            pk = poses[k]
            d2 = (xg[6] - pk[:, 0]) ** 2 + (xg[7] - pk[:, 1]) ** 2
            if (d2 <= touch2).any():
                hit = rectangles_overlap(xg[[6, 7, 8]], pk, vehicle.length, vehicle.width)
                for j in np.flatnonzero(hit):
                    collisions.append((t, int(j), collision_cause(
                        xg[[6, 7, 8]], tuple(pk[j]), vehicle.length, vehicle.width)))
        if sim.departed(xg[4], xg[5], xg[3]):
            departures.append((t, xg[4], xg[5]))
        # --- lap bookkeeping
        done_now = int(np.floor(xg[4] / L + 1e-12)) - lap0
        if done_now > laps_done and k > 0:
            prev_s = rows_x[-1][4]
            for lap in range(laps_done, min(done_now, n_laps)):
                s_cross = (lap0 + lap + 1) * L
                frac = (s_cross - prev_s) / max(xg[4] - prev_s, 1e-12)
                t_cross = t - dt + frac * dt
                laps.append((lap, lap_start_t, t_cross, t_cross - lap_start_t))
                lap_start_t = t_cross
            if bar is not None:
                bar.update(min(done_now, n_laps) - laps_done)
            laps_done = done_now
        if laps_done >= n_laps or (stop is not None and stop(t, xg[:NX])):
            rows_x.append(xg.copy())
            rows_u.append(np.zeros(2))
            rows_meta.append(("done", -1, np.nan, np.nan, np.nan, True))
            status, message = "ok", ""
            break
        if k == n_steps:
            rows_x.append(xg.copy())
            rows_u.append(np.zeros(2))
            rows_meta.append(("timeout", -1, np.nan, np.nan, np.nan, True))
            break
        # --- control and plant
        state = RaceState(t=t, x=xg[:NX].copy(), track=track, opponents=opp, dt=dt)
        try:
            act = controller.control(state)
            u = sim.check_input(act.u)
        except SimulationError as err:
            status, message = "error", f"step {k} (t = {t:.1f} s): {err}"
            break
        rows_x.append(xg.copy())
        rows_u.append(u)
        ctrl_ms = act.solve_ms if np.isnan(act.controller_ms) else act.controller_ms
        rows_meta.append((act.mode, act.region, act.solve_ms, act.planner_ms, ctrl_ms,
                          act.success))
        try:
            xg = sim._advance(xg, u)          # u checked above
        except SimulationError as err:
            status, message = "error", f"step {k} (t = {t:.1f} s): {err}"
            break
    if bar is not None:
        bar.close()
    log = _build_log(case, dt, rows_x, rows_u, rows_meta, opp, track, L)
    return ClosedLoopResult(
        log=log,
        laps=pd.DataFrame(laps, columns=["lap", "t_start", "t_end", "lap_time"]),
        collisions=pd.DataFrame(collisions, columns=["t", "opponent", "cause"]),
        departures=pd.DataFrame(departures, columns=["t", "s", "ey"]),
        status=status, message=message, wall_time=time.perf_counter() - wall0,
    )


def _build_log(case, dt, rows_x, rows_u, rows_meta, opp, track, L) -> pd.DataFrame:
    n = len(rows_x)
    X = np.array(rows_x).reshape(n, NXG)
    U = np.array(rows_u).reshape(n, 2)
    t = np.arange(n) * dt
    meta = list(zip(*rows_meta)) if n else [[], [], [], [], [], []]
    # every vehicle's columns, then one frame of the columns end to end (the frame pd.concat
    # of one frame per vehicle gives, in a tenth of the time)
    cols: dict[str, list] = {c: [] for c in LOG_COLUMNS}

    def add(**kw):
        for c, v in kw.items():
            cols[c].append(np.broadcast_to(v, (n,)) if np.ndim(v) == 0 else np.asarray(v))

    add(case=np.int64(case), t=t, vehicle=np.array(["ego"] * n, dtype=object),
        **{name: X[:, i] for i, name in enumerate(STATE_NAMES)},
        X=X[:, 6], Y=X[:, 7], psi=X[:, 8], a=U[:, 0], delta=U[:, 1],
        lap=np.floor(X[:, 4] / L + 1e-12).astype(int),
        mode=np.array(list(meta[0]), dtype=object), region=np.array(meta[1], dtype=int),
        solve_ms=np.array(meta[2], dtype=float), planner_ms=np.array(meta[3], dtype=float),
        controller_ms=np.array(meta[4], dtype=float), success=np.array(meta[5], dtype=bool))
    for j, o in enumerate(opp):
        s = o.s_at(t)
        Xo, Yo, psio = track.to_global(s, np.full(n, o.ey))
        kap = track.curvature(s)
        add(case=np.int64(case), t=t, vehicle=np.array([f"opp{j}"] * n, dtype=object),
            vx=np.float64(o.vx), vy=np.float64(0.0), wz=o.vx * kap, epsi=np.float64(0.0), s=s,
            ey=np.float64(o.ey), X=Xo, Y=Yo, psi=psio, a=np.float64(0.0),
            delta=np.float64(0.0), lap=np.floor(s / L + 1e-12).astype(int),
            mode=np.array(["opponent"] * n, dtype=object), region=np.int64(-1),
            solve_ms=np.float64(np.nan), planner_ms=np.float64(np.nan),
            controller_ms=np.float64(np.nan), success=np.bool_(True))
    return pd.DataFrame({c: np.concatenate(v) for c, v in cols.items()}, columns=LOG_COLUMNS)
