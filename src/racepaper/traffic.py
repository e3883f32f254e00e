"""Opponents that react (beyond the paper): policies that drive the vehicle model.

The paper's opponents (:class:`racepaper.sim.Opponent`, behaviour ``constant``) move along a
fixed offset at a fixed speed and never react; every table of the paper uses them, and
:func:`racepaper.sim.run_closed_loop` races them exactly as before.  Here an opponent may be
a :class:`ReactiveOpponent` instead: a car of the same model, integrated by the same
:class:`racepaper.sim.Simulator` (100 sub-steps per 0.1 s, the same process noise), driven by
a policy:

* ``follow`` (:class:`FollowPolicy`): keeps its lane and its cruising speed, and slows behind
  a slower car ahead in its lane by the intelligent driver model's gap rule, so it never
  drives through another car;
* ``block`` (:class:`BlockPolicy`): as ``follow``, and when a car behind comes within the
  overtaking range it moves its lane towards that car's lateral position, at a bounded
  lateral speed (0.5 m/s) and after a reaction delay (0.3 s);
* ``race`` (:class:`RacePolicy`): the racing strategy itself, a racer of the car's own capped at
  its speed (:meth:`racepaper.strategy.RacingStrategy.set_cruise`): every car plans around
  every other, a multi-agent race.

:func:`run_traffic` races an ego controller against such a field.  The ego no longer knows
the opponents' future: at every step it sees each reacting opponent as a constant-speed car
fitted to its current measurement (:func:`predict`: its ``s``, ``e_y`` and ``v_x`` now), which
is what its planner and barriers then extrapolate; marked as only predicted
(:class:`PredictedOpponent`), it gets a barrier that grows with the time ahead by the error of
that prediction (:attr:`racepaper.params.MPCCBFParams.prediction_growth`).  Contacts are
detected between every pair of cars, not only with the ego, and each is given a fault
(:func:`contact_fault`).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import ClassVar, Protocol

import numpy as np
import pandas as pd

from .dynamics import lateral_rate
from .params import NX, BlockParams, FollowParams, Limits, VehicleParams
from .sim import (LOG_COLUMNS, ClosedLoopResult, Opponent, RaceState, SimulationError,
                  Simulator, check_opponents, collision_cause, rectangles_overlap)

__all__ = ["BEHAVIOURS", "ReactiveOpponent", "PredictedOpponent", "OpponentPolicy",
           "FollowPolicy", "BlockPolicy", "RacePolicy", "make_policy", "predict",
           "contact_fault", "TrafficResult", "run_traffic", "fault_counts", "reacting",
           "race_traffic"]

#: The opponents' behaviours: ``constant`` is the paper's :class:`racepaper.sim.Opponent`.
BEHAVIOURS: tuple[str, ...] = ("constant", "follow", "block", "race")


@dataclass(frozen=True)
class ReactiveOpponent:
    """A reacting opponent's start and its behaviour (``follow`` or ``block``).

    Raises
    ------
    ValueError
        A field that is not a finite number, ``vx < 0``, or an unknown behaviour (named).
    """

    s0: float
    """Start position along the centre line [m] (cumulative)."""
    ey: float
    """Its lane: the lateral offset it keeps [m] (a blocker's lane moves, see
    :class:`BlockPolicy`)."""
    vx: float
    """Start and cruising speed [m/s], >= 0."""
    behaviour: str = "follow"
    """``"follow"``, ``"block"`` or ``"race"``."""

    def __post_init__(self):
        Opponent(self.s0, self.ey, self.vx)           # the same checks of s0, ey, vx
        if self.behaviour not in ("follow", "block", "race"):
            raise ValueError(f"ReactiveOpponent: behaviour {self.behaviour!r}, expected "
                             "'follow', 'block' or 'race' ('constant' is "
                             "racepaper.sim.Opponent)")


class OpponentPolicy(Protocol):
    """What drives a reacting opponent: ``reset()`` and ``control(...) -> [a, delta]``."""

    behaviour: str

    def reset(self) -> None: ...

    def control(self, t: float, me: int, cars: np.ndarray, track) -> np.ndarray: ...


class FollowPolicy:
    """Keep the lane ``ey`` at the cruising speed ``vx``; behind a car in the lane, the
    intelligent driver model's acceleration (Treiber, Hennecke & Helbing 2000),
    ``a = a_max [1 - (v / v0)^delta - (s* / gap)^2]`` with
    ``s* = s0 + v T + v dv / (2 sqrt(a_max b))``; steering as :class:`racepaper.params.PIDParams`'
    law with the centre line's curvature fed forward.

    Parameters
    ----------
    lane, v_cruise : float
        The lateral offset it keeps [m] and its cruising speed [m/s].
    params : FollowParams, optional
        Gap rule and gains.
    vehicle : VehicleParams, optional
        Its size (the gap is bumper to bumper) and wheelbase.
    limits : Limits, optional
        Input bounds.
    """

    behaviour = "follow"

    def __init__(self, lane: float, v_cruise: float, params: FollowParams | None = None,
                 vehicle: VehicleParams | None = None, limits: Limits | None = None):
        self.lane0 = float(lane)
        self.v_cruise = float(v_cruise)
        self.params = params or FollowParams()
        self.vehicle = vehicle or VehicleParams()
        self.limits = limits or Limits()
        self.reset()

    def reset(self) -> None:
        """Back to the lane it started in."""
        self.lane = self.lane0

    def leader(self, me: int, cars: np.ndarray, track) -> tuple[int, float] | None:
        """The nearest car ahead in this car's lane and the bumper-to-bumper gap [m]
        (``cars``: every car's Frenet row, ``s`` cumulative; gaps on the lap circle)."""
        ds = np.asarray(track.signed_ds(cars[:, 4], cars[me, 4]), dtype=float)
        in_lane = np.abs(cars[:, 5] - cars[me, 5]) < self.vehicle.width + self.params.lane_margin
        ahead = (ds > 0.0) & in_lane
        ahead[me] = False
        if not ahead.any():
            return None
        j = int(np.flatnonzero(ahead)[np.argmin(ds[ahead])])
        return j, float(ds[j] - self.vehicle.length)

    def acceleration(self, me: int, cars: np.ndarray, track) -> float:
        """The longitudinal input: the speed law, bounded by the gap rule behind a leader."""
        p, v = self.params, float(cars[me, 0])
        a = p.k_v * (self.v_cruise - v)
        lead = self.leader(me, cars, track)
        if lead is not None:
            j, gap = lead
            dv = v - float(cars[j, 0])
            s_star = p.min_gap + max(v * p.time_headway + v * dv / (2.0 * math.sqrt(
                p.accel * p.comfort_decel)), 0.0)
            v0 = max(self.v_cruise, 1e-3)
            a_idm = p.accel * (1.0 - (v / v0) ** p.exponent - (s_star / max(gap, 1e-3)) ** 2)
            a = min(a, a_idm)
        return float(np.clip(a, self.limits.a_min, self.limits.a_max))

    def steering(self, me: int, cars: np.ndarray, track) -> float:
        """Steer onto the lane: ``L kappa - k_ey (e_y - lane) - k_epsi e_psi``."""
        p, x = self.params, cars[me]
        ff = (self.vehicle.lf + self.vehicle.lr) * float(track.curvature(x[4]))
        delta = ff - p.k_ey * (x[5] - self.lane) - p.k_epsi * x[3]
        return float(np.clip(delta, -self.limits.delta_max, self.limits.delta_max))

    def control(self, t: float, me: int, cars: np.ndarray, track) -> np.ndarray:
        """Input ``[a, delta]`` of car ``me`` given every car's Frenet row ``cars``."""
        return np.array([self.acceleration(me, cars, track), self.steering(me, cars, track)])


class BlockPolicy(FollowPolicy):
    """As :class:`FollowPolicy`; in addition, when a car behind comes within the overtaking
    range seen from this car (:attr:`BlockParams.range_base`, eq. (5)), the lane target moves towards that car's ``e_y`` as it
    was :attr:`BlockParams.reaction_delay` ago, at most :attr:`BlockParams.lateral_speed`,
    within ``|e_y| <= ey_limit``, and never nearer to a car alongside than a car width plus
    :attr:`FollowParams.lane_margin`; with nobody behind it drifts back to its own lane at
    the same rate.

    Parameters
    ----------
    lane, v_cruise, params, vehicle, limits
        As :class:`FollowPolicy`.
    block : BlockParams, optional
        Range, delay, lateral speed and bound.
    dt : float
        The control period [s] (for the delay and the rate).
    """

    behaviour = "block"

    def __init__(self, lane: float, v_cruise: float, params: FollowParams | None = None,
                 vehicle: VehicleParams | None = None, limits: Limits | None = None,
                 block: BlockParams | None = None, dt: float = 0.1):
        self.block = block or BlockParams()
        self.dt = float(dt)
        super().__init__(lane, v_cruise, params, vehicle, limits)

    def reset(self) -> None:
        super().reset()
        n = max(int(round(self.block.reaction_delay / self.dt)), 0)
        self._seen: deque = deque(maxlen=n + 1)     # the cars as they were, oldest first

    def target(self, me: int, cars: np.ndarray, track) -> float | None:
        """The ``e_y`` of the nearest car behind within range, as seen a reaction delay ago
        (None: nobody behind, or not seen long enough)."""
        self._seen.append(cars.copy())
        if len(self._seen) < self._seen.maxlen:
            return None
        old = self._seen[0]
        ds = np.asarray(track.signed_ds(old[:, 4], old[me, 4]), dtype=float)
        reach = self.block.range_base + self.block.range_gamma * np.maximum(
            old[:, 0] - old[me, 0], 0.0)
        behind = (ds < 0.0) & (ds >= -reach)
        behind[me] = False
        if not behind.any():
            return None
        j = int(np.flatnonzero(behind)[np.argmax(ds[behind])])
        return float(old[j, 5])

    def control(self, t: float, me: int, cars: np.ndarray, track) -> np.ndarray:
        goal = self.target(me, cars, track)
        goal = self.lane0 if goal is None else goal
        b = self.block
        goal = float(np.clip(goal, -b.ey_limit, b.ey_limit))
        step = b.lateral_speed * self.dt
        self.lane += float(np.clip(goal - self.lane, -step, step))
        # never into a car alongside: the lane stays a car width plus the lane margin from
        # each car beside this one, on this one's side of it
        ds = np.asarray(track.signed_ds(cars[:, 4], cars[me, 4]), dtype=float)
        beside = np.abs(ds) < self.vehicle.length + self.params.lane_margin
        beside[me] = False
        room = self.vehicle.width + self.params.lane_margin
        for j in np.flatnonzero(beside):
            ey_j = float(cars[j, 5])
            if ey_j > cars[me, 5]:
                self.lane = min(self.lane, ey_j - room)
            else:
                self.lane = max(self.lane, ey_j + room)
        return super().control(t, me, cars, track)


class RacePolicy:
    """The racing strategy itself (:class:`racepaper.strategy.RacingStrategy`) capped at the
    car's speed: it keeps its lane at that speed under its barriers, plans around a slower
    car ahead in its lane within its overtaking range with the same planner (on a model
    linearized at its cap) and MPC-DCBF as the ego (never faster than its cap), and guards
    the cars alongside and ahead of it, the ego included, each seen as :func:`predict` sees
    it (:meth:`RacingStrategy.set_cruise`).

    Parameters
    ----------
    racer : racepaper.strategy.RacingStrategy
        A racer of its own (one per car: its solvers keep state), capped while it drives.
    lane, v_cruise : float
        The lateral offset it keeps [m] and its speed cap [m/s].
    dt : float
        The control period [s].
    """

    behaviour = "race"

    def __init__(self, racer, lane: float, v_cruise: float, dt: float = 0.1):
        self.racer = racer
        self.lane = float(lane)
        self.v_cruise = float(v_cruise)
        self.dt = float(dt)

    def reset(self) -> None:
        """Cap the racer and forget its last race."""
        self.racer.set_cruise(max(self.v_cruise, 0.05), self.lane)
        self.racer.record = False
        self.racer.reset()

    def control(self, t: float, me: int, cars: np.ndarray, track) -> np.ndarray:
        others = [predict(cars[j], t, track) for j in range(len(cars)) if j != me]
        state = RaceState(t=t, x=cars[me].copy(), track=track, opponents=others, dt=self.dt)
        return np.asarray(self.racer.control(state).u, dtype=float)


def make_policy(opp: ReactiveOpponent, vehicle: VehicleParams, limits: Limits, dt: float,
                follow: FollowParams | None = None, block: BlockParams | None = None,
                racer=None):
    """The policy of a :class:`ReactiveOpponent` (``race``: ``racer`` is its own
    :class:`racepaper.strategy.RacingStrategy`, required)."""
    if opp.behaviour == "follow":
        return FollowPolicy(opp.ey, opp.vx, follow, vehicle, limits)
    if opp.behaviour == "race":
        if racer is None:
            raise ValueError("a 'race' opponent needs a racer of its own (run_traffic(racers=))")
        return RacePolicy(racer, opp.ey, opp.vx, dt)
    return BlockPolicy(opp.ey, opp.vx, follow, vehicle, limits, block, dt)


@dataclass(frozen=True)
class PredictedOpponent(Opponent):
    """The ego's model of a reacting car (:func:`predict`): a constant-speed car along a
    constant offset, like the paper's :class:`racepaper.sim.Opponent`, but only a prediction,
    so the ego's barriers keep a margin for its error
    (:attr:`racepaper.params.MPCCBFParams.prediction_growth`) and its planner's corridor
    check moves it across at its measured lateral rate
    (:attr:`racepaper.params.PlannerParams.corridor_lateral_rate_horizon`)."""

    ey_rate: float = 0.0
    """Its measured lateral rate ``d e_y / dt = v_x sin e_psi + v_y cos e_psi`` [m/s]."""
    predicted: ClassVar[bool] = True


def predict(row, t: float, track=None) -> PredictedOpponent:
    """The ego's model of a reacting opponent: a constant-speed car along its current offset,
    fitted to its measured Frenet ``row`` at time ``t`` (``s0 = s - v_s t``), so that
    :meth:`racepaper.sim.RaceState.opponents_at` extrapolates it from now on.

    Its speed along ``s`` is the Frenet rate ``v_s = (v_x cos e_psi - v_y sin e_psi) /
    (1 - kappa(s) e_y)`` on ``track`` (the paper's opponents' ``v_x`` is that rate); without a
    track, ``v_x`` itself.  Taking ``v_x`` on a curve was 25 % off on the outside of
    m_shape_icra2022's first corner (development seed 7, race case 254: a car at 1.12 m/s
    body speed 0.32 m outside the centre line covered 0.92 m/s of ``s``)."""
    row = np.asarray(row, dtype=float)
    vx = float(row[0])
    if track is not None:
        k = float(track.curvature(float(row[4])))
        vx = (vx * math.cos(row[3]) - float(row[1]) * math.sin(row[3])) \
            / max(1.0 - k * float(row[5]), 1e-3)
    vx = max(vx, 0.0)
    return PredictedOpponent(float(row[4]) - vx * float(t), float(row[5]), vx,
                             lateral_rate(row))


def contact_fault(row_a, pose_a, row_b, pose_b, length: float, width: float) -> tuple[str, str]:
    """Who drove into whom, for two cars in contact: ``(cause, at_fault)`` with ``at_fault``
    ``"a"`` or ``"b"``.

    End-on contacts (:func:`racepaper.sim.collision_cause`): the car behind drove into the
    one ahead.  Side contacts: the car moving towards the other faster across the track
    (``d e_y / dt`` towards the other's side); a tie goes to the car behind.
    """
    cause = collision_cause(pose_a, pose_b, length, width)
    if cause == "ego_into_opponent":
        return "rear_end", "a"
    if cause == "opponent_from_behind":
        return "rear_end", "b"
    side = math.copysign(1.0, float(row_b[5]) - float(row_a[5]))    # +1: b is to a's left
    toward_a = side * lateral_rate(row_a)
    toward_b = -side * lateral_rate(row_b)
    if abs(toward_a - toward_b) < 1e-9:
        ds = float(row_b[4]) - float(row_a[4])
        return "side_contact", "a" if ds > 0 else "b"
    return "side_contact", "a" if toward_a > toward_b else "b"


@dataclass
class TrafficResult:
    """A race against reacting opponents: the ego's closed loop and every contact."""

    closed_loop: ClosedLoopResult
    """As :func:`racepaper.sim.run_closed_loop` returns (the log has every car's simulated
    state; ``collisions`` are the ego's contacts, ``opponent`` the opponent's index)."""
    contacts: pd.DataFrame = field(default_factory=pd.DataFrame)
    """Every pair of cars in contact, one row per step: ``t, a, b`` (``"ego"`` or
    ``"opp<i>"``), ``cause`` (``rear_end`` or ``side_contact``) and ``at_fault``
    (:func:`fault_counts` counts them by fault)."""


def _frenet(xg) -> np.ndarray:
    return np.asarray(xg, dtype=float)[:NX]


def _row(case, t, name, frenet, pose, u, L, mode, region=-1, solve_ms=math.nan,
         planner_ms=math.nan, controller_ms=math.nan, success=True) -> tuple:
    """One log row in the order of :data:`racepaper.sim.LOG_COLUMNS`."""
    return (case, t, name, *map(float, frenet), *map(float, pose), float(u[0]), float(u[1]),
            int(math.floor(float(frenet[4]) / L + 1e-12)), mode, int(region), float(solve_ms),
            float(planner_ms), float(controller_ms), bool(success))


def run_traffic(sim: Simulator, controller, x0, opponents, t_max: float = 60.0, case: int = 0,
                follow: FollowParams | None = None, block: BlockParams | None = None,
                stop=None, racers=None) -> TrafficResult:
    """Race the ego (``controller``, as :func:`racepaper.sim.run_closed_loop`) one lap
    against ``opponents``: :class:`racepaper.sim.Opponent` (constant, the paper's) and
    :class:`ReactiveOpponent` in any mix.

    Every step: each pair of cars is checked for contact (oriented rectangles) and given its
    fault; the ego gets a :class:`racepaper.sim.RaceState` whose opponents are the constant
    ones as they are and each reacting one as :func:`predict` sees it; each reacting opponent
    applies its policy's input through ``sim`` (the same model and noise as the ego, the
    ego first, then the opponents in order, so one seed gives one race).

    Returns
    -------
    TrafficResult

    Raises
    ------
    ValueError
        An opponent that is neither kind, one off the track or on top of another car at the
        start, more opponents than the controller handles (no car is ignored), or a ``race``
        opponent without a racer.

    ``racers``: one :class:`racepaper.strategy.RacingStrategy` per opponent index (entries
    for the other kinds are ignored) for the ``race`` opponents; the ego's is never one.
    """
    track, dt, veh = sim.track, sim.dt, sim.config.vehicle
    L = track.lap_length
    opps = list(opponents)
    for i, o in enumerate(opps):
        if not isinstance(o, (Opponent, ReactiveOpponent)):
            raise ValueError(f"opponent {i} must be an Opponent or a ReactiveOpponent, got {o!r}")
    x0 = np.asarray(x0, dtype=float)
    xg = sim.initial_state(*x0[[4, 5, 0, 3, 1, 2]]) if x0.shape == (NX,) else x0.copy()
    check_opponents([Opponent(o.s0, o.ey, o.vx) for o in opps], track, veh,
                    ego_pose=xg[[6, 7, 8]])
    cap = getattr(controller, "max_opponents", None)
    if cap is not None and len(opps) > int(cap):
        raise ValueError(f"{len(opps)} opponents, but the controller handles at most {int(cap)}")
    lim = sim.config.limits
    if racers is not None and any(r is controller for r in racers):
        raise ValueError("an opponent would race with the ego's own racer")
    react = {i: make_policy(o, veh, lim, dt, follow, block,
                            racers[i] if o.behaviour == "race" and racers is not None else None)
             for i, o in enumerate(opps) if isinstance(o, ReactiveOpponent)}
    states = {i: sim.initial_state(o.s0, o.ey, o.vx) for i, o in enumerate(opps) if i in react}
    for p in react.values():
        p.reset()
    controller.reset()
    names = ["ego"] + [f"opp{i}" for i in range(len(opps))]
    rows, contacts, collisions, departures, laps = [], [], [], [], []
    status, message = "timeout", f"t_max = {t_max} s reached"
    lap0 = int(np.floor(xg[4] / L + 1e-12))
    prev_s = float(xg[4])
    wall0 = time.perf_counter()
    n_steps = int(math.ceil(t_max / dt - 1e-9))
    for k in range(n_steps + 1):
        t = k * dt
        # every car's Frenet row and global pose now
        cars = np.zeros((len(opps) + 1, NX))
        poses = np.zeros((len(opps) + 1, 3))
        cars[0], poses[0] = _frenet(xg), xg[[6, 7, 8]]
        for i, o in enumerate(opps):
            if i in react:
                cars[i + 1], poses[i + 1] = _frenet(states[i]), states[i][[6, 7, 8]]
            else:
                s = float(o.s_at(t))
                X, Y, psi = track.to_global(s, o.ey)
                cars[i + 1] = [o.vx, 0.0, o.vx * float(track.curvature(s)), 0.0, s, o.ey]
                poses[i + 1] = [float(X), float(Y), float(psi)]
        for a in range(len(cars)):
            hit = rectangles_overlap(poses[a], poses[a + 1:], veh.length, veh.width)
            for b in a + 1 + np.flatnonzero(np.atleast_1d(hit)):
                cause, who = contact_fault(cars[a], poses[a], cars[b], poses[b],
                                           veh.length, veh.width)
                contacts.append((t, names[a], names[b], cause, names[a] if who == "a"
                                 else names[b]))
                if a == 0:
                    collisions.append((t, int(b - 1), collision_cause(
                        poses[0], poses[b], veh.length, veh.width)))
        if sim.departed(xg[4], xg[5], xg[3]):
            departures.append((t, xg[4], xg[5]))
        if int(np.floor(xg[4] / L + 1e-12)) - lap0 >= 1 and not laps and k > 0:
            frac = ((lap0 + 1) * L - prev_s) / max(xg[4] - prev_s, 1e-12)
            laps.append((0, 0.0, t - dt + frac * dt, t - dt + frac * dt))
        done = bool(laps) or (stop is not None and stop(t, cars[0]))
        if done or k == n_steps:
            for j, row in enumerate(cars):
                mode = ("done" if done else "timeout") if j == 0 else (
                    react[j - 1].behaviour if j - 1 in react else "opponent")
                rows.append(_row(case, t, names[j], row, poses[j], (0.0, 0.0), L, mode))
            if done:
                status, message = "ok", ""
            break
        seen = [o if i not in react else predict(cars[i + 1], t, track)
                for i, o in enumerate(opps)]
        state = RaceState(t=t, x=cars[0].copy(), track=track, opponents=seen, dt=dt)
        who = "ego"
        try:
            act = controller.control(state)
            u = sim.check_input(act.u)
            u_opp = {}
            for i, p in react.items():
                who = names[i + 1]
                u_opp[i] = sim.check_input(p.control(t, i + 1, cars, track))
        except SimulationError as err:
            status, message = "error", f"step {k} (t = {t:.1f} s), {who}: {err}"
            break
        ctrl_ms = act.solve_ms if np.isnan(act.controller_ms) else act.controller_ms
        rows.append(_row(case, t, "ego", cars[0], poses[0], u, L, act.mode, act.region,
                         act.solve_ms, act.planner_ms, ctrl_ms, act.success))
        for i in range(len(opps)):
            rows.append(_row(case, t, names[i + 1], cars[i + 1], poses[i + 1],
                             u_opp.get(i, (0.0, 0.0)), L,
                             react[i].behaviour if i in react else "opponent"))
        prev_s = float(xg[4])
        try:
            who = "ego"
            xg = sim._advance(xg, u)                 # inputs checked above
            for i in react:
                who = names[i + 1]
                states[i] = sim._advance(states[i], u_opp[i])
        except SimulationError as err:
            status, message = "error", f"step {k} (t = {t:.1f} s), {who}: {err}"
            break
    log = pd.DataFrame(rows, columns=LOG_COLUMNS)
    cl = ClosedLoopResult(
        log=log, laps=pd.DataFrame(laps, columns=["lap", "t_start", "t_end", "lap_time"]),
        collisions=pd.DataFrame(collisions, columns=["t", "opponent", "cause"]),
        departures=pd.DataFrame(departures, columns=["t", "s", "ey"]),
        status=status, message=message, wall_time=time.perf_counter() - wall0)
    return TrafficResult(cl, pd.DataFrame(contacts, columns=["t", "a", "b", "cause",
                                                             "at_fault"]))


def fault_counts(contacts: pd.DataFrame) -> dict[str, int]:
    """Steps with a contact, by who is at fault: ``contact_steps`` (any pair),
    ``ego_fault_steps``, ``opponent_fault_steps`` (an opponent into the ego) and
    ``between_opponents_steps`` (two opponents, either at fault)."""
    if not len(contacts):
        return {"contact_steps": 0, "ego_fault_steps": 0, "opponent_fault_steps": 0,
                "between_opponents_steps": 0}
    ego = (contacts["a"] == "ego") | (contacts["b"] == "ego")
    return {"contact_steps": int(contacts["t"].nunique()),
            "ego_fault_steps": int(contacts.loc[contacts["at_fault"] == "ego", "t"].nunique()),
            "opponent_fault_steps": int(contacts.loc[ego & (contacts["at_fault"] != "ego"),
                                                     "t"].nunique()),
            "between_opponents_steps": int(contacts.loc[~ego, "t"].nunique())}


def reacting(opponents, behaviour: str) -> list:
    """The opponents ``(s0, e_y, v_x)`` (or :class:`racepaper.sim.Opponent`) as cars of
    ``behaviour`` (:data:`BEHAVIOURS`; ``constant`` keeps the paper's :class:`Opponent`)."""
    if behaviour not in BEHAVIOURS:
        raise ValueError(f"behaviour {behaviour!r}: expected one of {', '.join(BEHAVIOURS)}")
    rows = [(o.s0, o.ey, o.vx) if isinstance(o, (Opponent, ReactiveOpponent)) else tuple(o)
            for o in opponents]
    if behaviour == "constant":
        return [Opponent(*r) for r in rows]
    return [ReactiveOpponent(*r, behaviour=behaviour) for r in rows]


def race_traffic(racer, scenario, data, behaviour: str, t_max: float = 60.0, case: int = 0,
                 follow: FollowParams | None = None, block: BlockParams | None = None,
                 opponent_racers=None):
    """One lap of ``racer`` (a :class:`racepaper.strategy.RacingStrategy`) from the flying
    start against the opponents of ``scenario`` (a :class:`racepaper.experiments.Scenario`)
    driving as ``behaviour``, the noise from ``numpy.random.default_rng([seed, 1])`` as
    :func:`racepaper.experiments.run_scenario`.  ``race`` opponents drive racers of their own:
    ``opponent_racers`` (one per opponent, reused between races, as a campaign worker does),
    else each is built here (:func:`racepaper.strategy.make_racer`, slow).

    Returns ``(TrafficResult, RaceMetrics, counts)``: the race, its outcome under the
    definitions of :mod:`racepaper.passing` on the opponents' simulated paths, and the
    contact steps by fault (:func:`fault_counts`) with, for ``race`` opponents, their own
    solvers' fallbacks summed over them (``opponent_cbf_failures``: MPC-DCBF fallbacks
    applied; ``opponent_planner_fallback_steps``: steps with no usable plan; 0 for the other
    behaviours, which solve nothing).
    """
    from .experiments import flying_start, race_metrics
    track = racer.track
    sim = Simulator(track, rng=np.random.default_rng([int(scenario.seed), 1]),
                    model=racer.lmpc.model)
    racers = None
    if behaviour == "race":
        from .strategy import make_racer
        racers = list(opponent_racers) if opponent_racers is not None else [
            make_racer(track, data, model=racer.lmpc.model) for _ in scenario.opponents]
    res = run_traffic(sim, racer, flying_start(data), reacting(scenario.opponents, behaviour),
                      t_max=t_max, case=case, follow=follow, block=block, racers=racers)
    m = race_metrics(res.closed_loop, scenario, track, sim.config.vehicle.length, racer=racer,
                     planner_params=racer.planner.params, dt=sim.dt, opponents_from_log=True)
    counts = fault_counts(res.contacts)
    counts["opponent_cbf_failures"] = counts["opponent_planner_fallback_steps"] = 0
    for r in racers or ():
        st = r.stats()
        counts["opponent_cbf_failures"] += int(st["cbf_failures"])
        counts["opponent_planner_fallback_steps"] += int(st["planner_fallback_steps"])
    return res, m, counts
