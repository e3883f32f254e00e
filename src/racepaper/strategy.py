"""The racing strategy of the paper (Sec. III-A, Fig. 2): LMPC alone, planner + MPC-CBF near others.

At every control step the opponents in the overtaking range (eq. (5)) are found, together
with any opponent ahead that is nearer than the ego's stopping distance to it
(:attr:`RacingStrategy.engage_at_stopping_distance`; at 5 m/s the range of eq. (5) is shorter
than the 12.5 m the car needs to brake).  With none, the Learning MPC drives on the offline
data (mode ``"lmpc"``).  With at least one, the overtaking planner (n+1 region QPs and the
selection, :class:`racepaper.planning.trajectory.TrajectoryPlanner`) plans around them, keeping
the ego on its side of the other cars near it (within :attr:`RacingStrategy.barrier_radius`,
e.g. just passed), and the MPC-DCBF (:class:`racepaper.controllers.mpc_cbf.MPCCBF`) tracks the
selected trajectory with a barrier for each of those cars (mode ``"overtake"``); after the last
one has left the range the LMPC takes over again from the stored lap nearest the car.

When no candidate is both feasible and in an open corridor (the opponents leave no gap the
car fits through), the ego *follows* (mode ``"follow"``): the controller tracks the lane it is
in behind the nearest opponent ahead in that lane, at its speed along ``s``, closing the gap
gently and never faster than it can still brake within it, under its barriers, until the
planner finds an open corridor.  Unless following does not help: when no car ahead is in the
ego's lane (following would brake it beside the cars it is passing), or when its braking
distance to the one ahead in its lane exceeds the gap, it commits to the selected candidate if
that corridor is open and nearly feasible (:attr:`RacingStrategy.commit_slack`).  After the
last opponent has left the range the planner keeps driving (mode ``"overtake"``, no opponent:
one reference back to the time-optimal lap) until the car is near the racing line again
(:attr:`RacingStrategy.rejoin_ey`), then the LMPC takes over; the paper has no such case
because it never met it, but without it the ego weaves between closed corridors (measured:
collisions on 2 of 30 safety scenarios).

Failures are handled, never hidden: if every region's solve fails, the controller tracks the
last selected plan shifted by one step (or, with none, a constant-speed straight-ahead
reference) under its barriers (counted in :attr:`RacingStrategy.n_planner_failures`); if the
MPC-CBF fails, its own fallback (previous solution shifted, then braking) is applied and
counted.  Every step's planner and controller times go to the log (``planner_ms``,
``controller_ms``) with the mode and the chosen region.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from .controllers.lmpc import LMPC
from .controllers.mpc_cbf import MPCCBF
from .params import NU, StrategyParams
from .planning.trajectory import PlannerResult, TrajectoryPlanner
from .results import SolveResult
from .sim import ControlAction, RaceState

__all__ = ["RacingStrategy", "StepRecord", "make_racer", "VARIANTS", "WITNESSES"]


@dataclass(eq=False)
class StepRecord:
    """One planned control step of :class:`RacingStrategy` (kept when ``record`` is True):
    what the planner was given and what it and the controller returned."""

    t: float
    """Simulation time [s]."""
    x: np.ndarray
    """The ego's measured state (cumulative ``s``)."""
    opponents: np.ndarray
    """Every opponent's ``(s, e_y, v_x)`` at ``t``."""
    in_range: np.ndarray
    """Row indices into :attr:`opponents` of those in range (the planner's ``ids``)."""
    planner: PlannerResult
    """The planner's step, every candidate included."""
    controller: SolveResult | None = None
    """The MPC-CBF's solve (None in a record built by hand)."""
    others: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    """Cars near but out of range the planner kept its side of (``plan(others=)``)."""
    beyond: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    """Cars ahead beyond the range that judged the corridors (``plan(beyond=)``)."""
    solve_closed: bool = False
    """The closed corridors were solved too (``plan(solve_closed=)``)."""
    u_prev: np.ndarray | None = None
    """The input applied at the step before."""
    mode: str = "overtake"
    """The strategy's mode: ``"overtake"`` or ``"follow"``."""

    def replan(self, planner) -> PlannerResult:
        """Plan this step again with ``planner`` (same inputs as the strategy gave its own)."""
        return planner.plan(self.x, self.opponents[self.in_range], ids=self.in_range,
                            u_prev=self.u_prev, others=self.others, beyond=self.beyond,
                            solve_closed=self.solve_closed)


#: Grid [m/s] of the operating speeds a capped racer's planner model is linearized at
#: (:meth:`RacingStrategy.set_cruise`): a car capped at 0.63 m/s plans on the model at
#: 0.65 m/s, so a campaign worker builds few planners.
CRUISE_MODEL_STEP = 0.05


class RacingStrategy:
    """LMPC when alone, overtaking planner + MPC-DCBF when opponents are in range.

    Parameters
    ----------
    track : racepaper.track.Track
        The track.
    lmpc : LMPC
        The Learning MPC with the offline laps (``learning=False`` for racing).
    planner : TrajectoryPlanner
        The overtaking planner.
    controller : MPCCBF
        The overtaking controller.
    use_planner : bool, optional
        False: the ablation "MPC-CBF alone" (see :attr:`use_planner`).
    params : StrategyParams, optional
        The strategy's tuning (:class:`racepaper.params.StrategyParams`, documented there);
        each field becomes an attribute of the strategy (``barrier_radius``,
        ``follow_margin``, ...), which a caller may change between races.
    """

    def __init__(self, track, lmpc: LMPC, planner: TrajectoryPlanner, controller: MPCCBF,
                 use_planner: bool = True, params: StrategyParams | None = None):
        self.track = track
        self.use_planner = bool(use_planner)
        """False: the ablation "MPC-CBF alone" (the paper's [zeng2021safety] baseline): with
        opponents in range the controller tracks the time-optimal lap under its barriers,
        no homotopy planning."""
        self.lmpc = lmpc
        self.planner = planner
        self.controller = controller
        self.max_opponents = min(int(planner.M_max), int(controller.max_opponents))
        """Most opponents a race may have: every one may be in range at once, and each one
        is planned around and guarded (:func:`racepaper.sim.run_closed_loop` refuses more)."""
        params = params or StrategyParams()
        for f in fields(StrategyParams):
            setattr(self, f.name, getattr(params, f.name))
        self.record = False
        """When True, every planned step (overtaking or following) appends a
        :class:`StepRecord` to :attr:`records`, for figures and the planner's benchmark."""
        self.records: list[StepRecord] = []
        self._cruise = None          # (speed, lane) of a capped racer, see set_cruise
        self._limits = (planner.limits, controller.limits)
        self._planner = planner      # the planner as built (the ego's)
        self._cruise_planners: dict[float, TrajectoryPlanner] = {}   # by operating speed
        self.reset()

    def set_cruise(self, speed: float | None, lane: float = 0.0) -> None:
        """Race as a car capped at ``speed`` [m/s] (the ``race`` behaviour of
        :mod:`racepaper.traffic`): its planner and MPC-DCBF never plan or track faster (their
        ``Limits.vx_max``), and with no car in range, instead of the LMPC (whose safe set holds
        only the fast laps), the MPC-DCBF keeps the lane ``lane`` at ``speed`` under its
        barriers (mode ``"cruise"``).  It guards the cars alongside and ahead only and leaves
        a car behind it to keep clear (racing's rule: the car behind is responsible; guarding
        it too, a capped car swerved away from a faster car's constant-offset prediction into
        the side that car was passing on, measured on development races).

        Below the speed the planner's model is linearized at (the racing laps' median), it
        plans with the same planner built on the model linearized at ``speed`` rounded to
        :data:`CRUISE_MODEL_STEP` (:func:`racepaper.planning.reference.planner_model_at`;
        built once per rounded speed and kept): with the racing-speed model, every one of
        148 MPC-DCBF fallbacks of development ``race`` opponents (seed 7) was a plan of
        ``v_y`` 1.5-3 m/s and ``omega`` 3-6.6 rad/s at ``v_x`` below 1 m/s, along which the
        MPC-DCBF's linearized free response reached 6-9 m/s, which no braking within the
        hard speed bound could hold.  ``None``: the racer as built (the ego's)."""
        lp, lc = self._limits
        if speed is None:
            self._cruise = None
            self.planner = self._planner
            self.planner.limits, self.controller.limits = lp, lc
            return
        v = float(speed)
        if not (math.isfinite(v) and v > 0.0) or not math.isfinite(float(lane)):
            raise ValueError(f"set_cruise: speed {speed!r} must be > 0 and lane {lane!r} finite")
        self._cruise = (v, float(lane))
        self.planner = self._cruise_planner(v)
        self.planner.limits = replace(lp, vx_max=min(v, lp.vx_max))
        self.controller.limits = replace(lc, vx_max=min(v, lc.vx_max))

    def _cruise_planner(self, v: float) -> TrajectoryPlanner:
        """The planner for a car capped at ``v``: the one as built at or above its model's
        speed, else one on the model linearized at ``v`` (:meth:`set_cruise`)."""
        base = self._planner
        v_model = base.model.speed
        if v_model is None or v >= v_model:
            return base
        key = max(round(v / CRUISE_MODEL_STEP), 1) * CRUISE_MODEL_STEP
        if key not in self._cruise_planners:
            from .planning.reference import planner_model_at
            p = TrajectoryPlanner(self.track, planner_model_at(self.controller.model, key),
                                  base.time_optimal, base.params, base.limits, base.vehicle)
            p.barrier = base.barrier
            self._cruise_planners[key] = p
        return self._cruise_planners[key]

    def _guard(self, x, opps, in_range):
        """Which cars the barriers guard: those in range and any other within
        :attr:`barrier_radius` (a car just behind, out of the planner's range, can still touch
        a yawing ego); a capped racer (:meth:`set_cruise`) not the cars behind it.  Also
        returns every car's signed ``ds`` ahead of the ego."""
        ds_all = np.asarray(self.track.signed_ds(opps[:, 0], x[4]), dtype=float)
        guard = in_range | (np.abs(ds_all) <= self.barrier_radius)
        if self._cruise is not None:
            guard &= ds_all > -self.controller.vehicle.length
        return guard, ds_all

    def _cruise_engages(self, x, opps) -> np.ndarray:
        """The cars a capped racer (:meth:`set_cruise`) plans around: ahead of it, in its
        lane (:meth:`_in_lane`) and slower than its cap.  A car in another lane needs no
        pass and is only guarded; a faster one ahead is not to be passed; a car behind is
        the one to keep clear.  Planning around every car in range, a
        capped car at 0.907 m/s drifted 0.4 m across the track to pass a car 0.64 m beside
        its lane at 0.903 m/s and closed the corridor the ego was passing it in (development
        seed 8, race case 275: the ego's only contact in 600 development races)."""
        ds = np.asarray(self.track.signed_ds(opps[:, 0], x[4]), dtype=float)
        return (ds > 0.0) & self._in_lane(x, opps) & (opps[:, 2] < self._cruise[0])

    def _lane_reference(self, x, v: float, lane: float):
        """Along the lane ``e_y = lane`` at ``v`` along ``s`` from ``x``, the body speed that
        gives it there (``v (1 - kappa lane)``); zero inputs."""
        N, dt = self.controller.N, self.controller.dt
        k = np.arange(N + 1)
        xr = np.zeros((N + 1, x.size))
        xr[:, 4] = x[4] + v * dt * k
        xr[:, 0] = v * (1.0 - np.asarray(self.track.curvature(xr[:, 4]), dtype=float) * lane)
        xr[:, 5] = lane
        xr[0] = x
        return xr, np.zeros((N, NU))

    def _cruise_step(self, state, x, opps) -> ControlAction:
        """A capped racer with no car in range: the MPC-DCBF along its lane at its speed,
        the cars of :meth:`_guard` guarded (:meth:`set_cruise`)."""
        if self.mode != "cruise":
            self.n_mode_switches += 1
            if self.mode == "overtake":
                # past the car it planned around: it keeps the lane it is in (going back to
                # its first lane would cut across the car it has just moved out of the lane of)
                self._cruise = (self._cruise[0], float(x[5]))
            self.mode = "cruise"
            self.controller.reset_warm_start()
            self._plan = None
        v, lane = self._cruise
        near = self._guard(x, opps, np.zeros(len(opps), dtype=bool))[0]
        xr, ur = self._lane_reference(x, v, lane)
        u_prev = self._u_last.copy()
        res = self.controller.solve(x, xr, ur, opps[near], u_prev=u_prev,
                                    predicted=state.predicted()[near])
        u, kind = self.controller.action(res, float(x[0]))
        self._u_last = u
        return ControlAction(u=u, mode="cruise", solve_ms=1e3 * res.solve_time,
                             controller_ms=1e3 * res.solve_time, success=bool(res.success),
                             region=-1, info={"controller": res, "fallback": kind})

    def reset(self) -> None:
        """Reset every part (the LMPC keeps its data) and the counters."""
        self.lmpc.reset()
        self.lmpc.forget_plan()
        self.planner.reset()
        self.controller.reset()
        self.mode = "lmpc"
        self._u_last = np.zeros(NU)
        self._plan = None            # last selected (x, u), cumulative s
        self._pass_key = None        # key of the candidate tracked at the last step
        self.n_planner_failures = 0
        self.n_mode_switches = 0
        self.n_follow = 0
        self._rejoin_steps = 0
        self._engaged = None         # opponents engaged by the stopping distance
        self.records = []
        # the strategy's witnesses (divergences): steps another value of the field would
        # have changed
        self._divergences = {"follow_margin=0": 0, "keep_pass=False": 0,
                             "margin_slow=None": 0}

    def stats(self) -> dict[str, int]:
        """Every counter of the stack since the last :meth:`reset`, one flat dict: the
        strategy's (``mode_switches``, ``planner_fallback_steps``) and each solver's
        :meth:`stats`, prefixed ``lmpc_``, ``planner_``, ``cbf_`` (the steps spent following
        are counted from the log, :func:`racepaper.experiments.race_metrics`)."""
        out = {"mode_switches": int(self.n_mode_switches)}
        out.update({f"lmpc_{k}": v for k, v in self.lmpc.stats().items()})
        out.update({f"planner_{k}": v for k, v in self.planner.stats().items()})
        out["planner_fallback_steps"] = int(self.n_planner_failures)
        out.update({f"cbf_{k}": v for k, v in self.controller.stats().items()})
        return out

    def divergences(self) -> dict[str, int]:
        """For each variant of :data:`WITNESSES`, how often since the last :meth:`reset` it
        would have acted otherwise than this racer: the steps at which its decision would
        have differed (``sqp_max_iter_5``: the MPC-DCBF solves that took more than its cap).

        Each variant is this racer with one field changed (:data:`VARIANTS`), and each
        field's effect is judged where it is used, at every step: the width rule and fixed
        sides on every corridor's open flag, the selection without the switch penalty, the
        follow speed without the margin, whether a kept pass would also have been committed
        to, the iterations of every SQP.  A 0 means the variant's race would have been this
        race, step for step and bit for bit (the same inputs from the same states): a
        campaign then takes the full strategy's row for the variant's
        (:func:`racepaper.campaign.run_campaign`, ``reference``) instead of racing it."""
        planners = [self.planner, *self._cruise_planners.values()]
        out = {}
        for variant, (part, change) in WITNESSES.items():
            if part == "planner":
                out[variant] = int(sum(pl.divergences[change] for pl in planners))
            elif part in ("strategy", "margins"):
                out[variant] = int(self._divergences[change])
            else:                                   # the MPC-DCBF's SQP iteration cap
                cap = int(VARIANTS[variant][3]["max_iter"])
                p = self.controller.params
                out[variant] = int(sum(n for it, n in self.controller.sqp_iterations.items()
                                       if it > cap)) \
                    if p.solver == "sqp" and p.max_iter >= cap else 1   # not judged: differs
        return out

    def identical_variants(self) -> tuple[str, ...]:
        """The variants of :data:`WITNESSES` whose race since the last :meth:`reset` would
        have been this one bit for bit (:meth:`divergences` 0), in :data:`WITNESSES`' order."""
        return tuple(v for v, n in self.divergences().items() if n == 0)

    def _fallback_reference(self, x):
        """Reference when the planner has nothing: the last plan shifted, else straight on."""
        N = self.controller.N
        if self._plan is not None and len(self._plan[0]) > 2:
            xp, up = self._plan
            xp = np.vstack([x, xp[2:], xp[-1:]])
            up = np.vstack([up[1:], up[-1:]])
            self._plan = (xp, up)
            return xp, up
        k = np.arange(N + 1)
        xr = np.repeat(x[None, :], N + 1, axis=0)
        xr[:, 4] = x[4] + x[0] * self.controller.dt * k
        xr[:, [1, 2, 3]] = 0.0
        return xr, np.zeros((N, NU))

    def _cannot_stop(self, x, near) -> bool:
        """The ego's braking distance to the nearest opponent ahead in its lane
        (:meth:`_lane_ahead`) exceeds the gap to it: following can no longer stop behind it."""
        if not len(near):
            return False
        ds = np.asarray(self.track.signed_ds(near[:, 0], x[4]), dtype=float)
        lane = self._lane_ahead(x, near, ds)
        if not lane.any():
            return False
        j = np.flatnonzero(lane)[int(np.argmin(ds[lane]))]
        gap = self._metric_gap(x, near[j], ds[j]) - self.controller.vehicle.length
        v_rel = max(float(x[0]) - float(near[j, 2]), 0.0)
        return v_rel ** 2 / (2.0 * abs(self.planner.limits.a_min)) > gap

    def _must_commit(self, x, near, pr) -> bool:
        """Track the selected candidate although it is not usable, because following would
        not help; it must need at most :attr:`commit_slack` of slack.

        * No car ahead is in the ego's lane (following would only brake it beside the cars
          it is passing: measured on m_shape_icra2022, Table III case 507, a pass on the
          outside of a curve needed 0.05-0.16 m of slack at some steps, each of which braked
          the ego alongside the car it then yawed into): an open corridor's candidate.
        * The ego cannot stop behind the car ahead in its lane any more
          (:meth:`_cannot_stop`): any corridor's candidate, a closed one too (the planner
          then solves every corridor's QP, :meth:`control`).  A corridor is closed by the
          cars' lateral positions alone, also by a car several metres beyond the one the ego
          must pass now (measured on m_shape_icra2022, Table III case 1130: the pass to the
          left of a car 1 m ahead, closed by a car 3.7 m beyond it, ended in a side contact
          after the ego braked too late)."""
        if self.commit_slack is None or pr.selected < 0:
            return False
        if pr.chosen.max_slack > self.commit_slack:
            return False
        ds = np.asarray(self.track.signed_ds(near[:, 0], x[4]), dtype=float)
        if not self._lane_ahead(x, near, ds).any():
            return bool(pr.open)
        return self._cannot_stop(x, near)

    def _keeps_pass(self, pr) -> bool:
        """Keep tracking the candidate tracked at the last step (:attr:`keep_pass`): the same
        corridor around the same cars (its key), still open, with at most
        :attr:`commit_slack` of separation slack."""
        if not self.keep_pass or self.commit_slack is None or self._pass_key is None \
                or pr.selected < 0:
            return False
        c = pr.chosen
        return bool(c.key == self._pass_key and c.open and c.max_slack <= self.commit_slack)

    def _in_lane(self, x, opps) -> np.ndarray:
        """Opponents in the ego's lane: closer laterally than an open corridor beside them
        allows, ``|de_y| < d + separation_margin + corridor_min_width`` (the ego cannot pass
        them without the planner finding such a corridor), both at the ego's speed."""
        p = self.planner.params
        vx = float(x[0])
        lane = self.controller.vehicle.width + p.separation_margin_at(vx) \
            + p.corridor_min_width_at(vx)
        return np.abs(opps[:, 1] - x[5]) < lane

    def _lane_ahead(self, x, opps, ds) -> np.ndarray:
        """Opponents ahead in the ego's lane: in the lane (:meth:`_in_lane`) with their rear
        ahead of the ego's front (``ds`` along ``s``, compared in metric distance).  A car
        alongside, overlapping longitudinally, is not one to follow: falling in behind it
        means braking, and the car behind the ego does not (measured on l_shape, Table III
        case 899: sandwiched in a deadlock, the ego braked to fall behind a car alongside
        and was hit from behind)."""
        metric = np.array([self._metric_gap(x, o, d) for o, d in zip(opps, ds)])
        return (np.asarray(ds) > 0) & self._in_lane(x, opps) \
            & (metric > self.controller.vehicle.length)

    def _within_stopping_distance(self, x, opps) -> np.ndarray:
        """Opponents ahead closer than the ego's stopping distance to their speed plus one
        step and the follow gap: ``ds <= v_rel^2 / (2 |a_min|) + v_rel dt + l + margin``.

        With hysteresis: an opponent engaged so stays engaged while it is ahead by at most
        that distance plus :attr:`stopping_hysteresis` (the distance shrinks as soon as the
        ego brakes: without it the set flickered step by step between following and passing,
        measured on m_shape_icra2022 with the development seed 7, Table III case 935)."""
        n = len(opps)
        was = self._engaged if self._engaged is not None and len(self._engaged) == n \
            else np.zeros(n, dtype=bool)
        s_e, v_e = float(x[4]), float(x[0])
        brake = 2.0 * abs(self.planner.limits.a_min)
        length = self.controller.vehicle.length
        margin = self.planner.params.separation_margin_at(v_e)
        dt, hyst, tr = self.controller.dt, self.stopping_hysteresis, self.track
        engaged = np.zeros(n, dtype=bool)
        ds_all = np.asarray(tr.signed_ds(opps[:, 0], s_e), dtype=float).tolist()
        # one car at a time (a few per step): the arithmetic of the array form
        for i, (ds, v_o) in enumerate(zip(ds_all, opps[:, 2].tolist())):
            v_rel = max(v_e - v_o, 0.0)
            need = v_rel * v_rel / brake + v_rel * dt + length + margin
            engaged[i] = ds > 0.0 and (ds <= need or (bool(was[i]) and ds <= need + hyst))
        self._engaged = engaged
        return engaged

    def _metric_gap(self, x, opp, ds: float) -> float:
        """Centre distance [m] to an opponent ``ds`` ahead along ``s``: the arc length at the
        cars' mean offset, ``ds (1 - kappa e_y)`` (on the inside of l_shape's hairpin 0.64 m
        of ``s`` are 0.38 m: a follow gap in ``s`` drove into the car ahead there)."""
        s_mid = float(x[4]) + 0.5 * float(ds)
        ey_mid = 0.5 * (float(x[5]) + float(opp[1]))
        return float(ds) * (1.0 - float(self.track.curvature(s_mid)) * ey_mid)

    def _follow_reference(self, x, near):
        """Stay in the lane behind the opponent ahead in it: its speed along ``s``, the gap
        closing gently to ``l + separation_margin + follow_margin``.

        The opponent followed is the nearest ahead *in the ego's lane* (:meth:`_in_lane`);
        with none there the ego keeps its lane at the time-optimal
        speed (the barriers guard the cars in the other lanes).  Following the nearest ahead
        whatever its lane braked the ego hard beside cars it was passing (measured on
        m_shape_icra2022, Table III cases 1089 and 507: from 4.8 to 1.2 m/s alongside a car,
        yawing into it)."""
        veh = self.controller.vehicle
        ds = np.asarray(self.track.signed_ds(near[:, 0], x[4]), dtype=float)
        ahead = self._lane_ahead(x, near, ds)
        # speeds along s (an opponent's v_x is its ds/dt) and the body speed that gives them
        # in the ego's lane: ds/dt = v_x / (1 - kappa e_y) (on the inside of a curve the same
        # body speed covers more s: matching body speeds crept up on the car ahead there)
        def body_speed(s):
            return 1.0 - np.asarray(self.track.curvature(s), dtype=float) * x[5]

        v_ff = float(self.planner.time_optimal.vx_at(x[4])) / float(body_speed(x[4]))
        eps = self.planner.params.separation_margin_at(float(x[0]))
        if ahead.any():
            j = int(np.argmin(np.where(ahead, ds, np.inf)))
            metric = self._metric_gap(x, near[j], ds[j])

            def speed(margin):
                gap = metric - veh.length - eps - margin
                # close the gap gently (0.8 1/s), never faster than the ego can still brake
                # to the opponent's speed within it (a far gap at 5 m/s asks for 4 m/s^2
                # otherwise)
                closing = 0.8 * gap if gap <= 0 else min(
                    0.8 * gap, float(np.sqrt(2.0 * abs(self.planner.limits.a_min) * gap)))
                return float(np.clip(near[j, 2] + closing, 0.0, v_ff))

            v = speed(self.follow_margin)
            if self.follow_margin != 0.0 and speed(0.0) != v:     # the witness (divergences)
                self._divergences["follow_margin=0"] += 1
        else:
            v = v_ff
        return self._lane_reference(x, v, x[5])

    def _control_without_planner(self, state, x, guarded, ids, u_prev,
                                 predicted=None) -> ControlAction:
        """Ablation: the MPC-CBF tracks the time-optimal lap (no planner)."""
        N = self.controller.N
        to = self.planner.time_optimal
        s_k = x[4] + np.cumsum(np.r_[0.0, [to.vx_at(x[4])] * N]) * self.controller.dt
        xr = to.state_at(s_k)
        xr[0] = x
        res = self.controller.solve(x, xr, None, guarded, u_prev=u_prev, predicted=predicted)
        u, kind = self.controller.action(res, float(x[0]))
        self._u_last = u
        return ControlAction(u=u, mode="overtake", solve_ms=1e3 * res.solve_time,
                             controller_ms=1e3 * res.solve_time, success=bool(res.success),
                             region=-1, info={"controller": res, "fallback": kind,
                                              "in_range": ids})

    def control(self, state: RaceState) -> ControlAction:
        """One step of the strategy."""
        x = np.asarray(state.x, dtype=float)
        # the witness of the constant margins (divergences): every margin of this step is
        # taken at the ego's speed; the step is the same without the slow-speed margins when
        # both are at their full value there (checked at every step, whatever runs)
        v = float(x[0])
        pp, cp = self.planner.params, self.controller.params
        if pp.separation_margin_at(v) != pp.separation_margin or cp.margin_at(v) != cp.margin:
            self._divergences["margin_slow=None"] += 1
        opps = state.opponents_at(0)
        in_range = self.planner.in_range(x, opps) if len(opps) else np.zeros(0, dtype=bool)
        if len(opps) and self.engage_at_stopping_distance:
            in_range = in_range | self._within_stopping_distance(x, opps)
        else:
            self._engaged = None
        if self._cruise is not None and len(opps):
            in_range = in_range & self._cruise_engages(x, opps)
        if self._cruise is not None and not in_range.any():
            return self._cruise_step(state, x, opps)
        rejoining = False
        if not in_range.any() and self.mode != "lmpc":
            # back to the LMPC only once the car is near the time-optimal lap again: handing it
            # over far off the racing line (e.g. on the outside edge at a hairpin's entry) is
            # outside what its safe set knows (measured: track departures right after passes)
            xt = self.planner.time_optimal.state_at(x[4])
            rejoining = (abs(x[5] - xt[5]) > self.rejoin_ey or abs(x[3] - xt[3]) > self.rejoin_epsi)
            if rejoining and self._rejoin_steps >= self.rejoin_max_steps:
                rejoining = False
        if not in_range.any() and not rejoining:
            if self.mode != "lmpc":
                self.lmpc.forget_plan()
                self.n_mode_switches += 1
                self.mode = "lmpc"
            act = self.lmpc.control(state)
            self._u_last = np.asarray(act.u, dtype=float)
            act.controller_ms = act.solve_ms
            return act
        if self.mode != "overtake":
            self.n_mode_switches += 1
            self.mode = "overtake"
            self.controller.reset_warm_start()
            self._plan = None
            self._pass_key = None
        self._rejoin_steps = self._rejoin_steps + 1 if rejoining else 0
        ids = np.flatnonzero(in_range)
        near = opps[in_range]
        guard, ds_all = self._guard(x, opps, in_range)
        close = np.abs(ds_all)
        guarded = opps[guard]
        predicted = state.predicted()[guard]      # reacting cars: only predicted
        u_prev = self._u_last.copy()
        if not self.use_planner:
            return self._control_without_planner(state, x, guarded, ids, u_prev, predicted)
        # the planner keeps the ego on its side of the guarded cars out of range too, and
        # judges its corridors by the cars ahead beyond the range too
        is_other = ~in_range & (close <= self.barrier_radius) & bool(self.plan_around_others)
        is_beyond = ~in_range & (close > self.barrier_radius) & (ds_all > 0.0) \
            & bool(self.plan_around_others)
        others, beyond = opps[is_other], opps[is_beyond]
        # a car the ego can no longer stop behind: every corridor is a candidate (see
        # _must_commit), closed ones too
        emergency = self.commit_slack is not None and self._cannot_stop(x, near)
        rates = state.lateral_rates()
        ey_rate = (rates[in_range], rates[is_other], rates[is_beyond]) if np.any(rates) \
            else None
        pr = self.planner.plan(x, near, ids=ids, u_prev=u_prev, others=others, beyond=beyond,
                               solve_closed=emergency, ey_rate=ey_rate)
        mode = "overtake"
        kept = pr.success and not pr.usable and self._keeps_pass(pr)
        tracked = pr.success and (pr.usable or kept or self._must_commit(x, near, pr))
        if kept and not self._must_commit(x, near, pr):    # the witness (divergences)
            self._divergences["keep_pass=False"] += 1
        self._pass_key = pr.chosen.key if tracked and pr.selected >= 0 else None
        if tracked:
            self._plan = (pr.x, pr.u)
            xr, ur = pr.x, pr.u
        elif pr.success:
            # no open, feasible corridor: follow the opponents ahead until one opens
            mode = "follow"
            self.n_follow += 1
            xr, ur = self._follow_reference(x, near)
            self._plan = (xr, ur)
        else:
            self.n_planner_failures += 1
            xr, ur = self._fallback_reference(x)
        res = self.controller.solve(x, xr, ur, guarded, u_prev=u_prev, predicted=predicted)
        u, kind = self.controller.action(res, float(x[0]))
        self._u_last = u
        if self.record:
            self.records.append(StepRecord(
                t=state.t, x=x.copy(), opponents=opps.copy(), in_range=ids, planner=pr,
                controller=res, others=others, beyond=beyond, solve_closed=emergency,
                u_prev=u_prev, mode=mode))
        ok = bool(res.success and pr.success)
        return ControlAction(
            u=u, mode=mode, solve_ms=pr.wall_ms + 1e3 * res.solve_time,
            planner_ms=pr.wall_ms, controller_ms=1e3 * res.solve_time, success=ok,
            region=int(pr.region),
            info={"planner": pr, "controller": res, "fallback": kind, "in_range": ids})


# the variants and the factory live in racepaper.variants; re-exported here, where the racer is
from .variants import VARIANTS, WITNESSES, make_racer  # noqa: E402
