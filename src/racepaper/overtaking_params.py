"""The overtaking racer's tuning: the planner (eq. (5)-(7)), the MPC-DCBF (eq. (8)) and the
racing strategy that switches between them and the LMPC.

Re-exported by :mod:`racepaper.params` (import them from there); each field is documented
where it is declared, why a tuned value has its value is in ``docs/tuning.md``.
"""

from __future__ import annotations

import math

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .params import VehicleParams

__all__ = ["PlannerParams", "MPCCBFParams", "StrategyParams"]


def _slow_margin(vx: float, fast: float, slow: float | None, speeds, what: str) -> float:
    """``slow`` at ``vx <= speeds[0]``, ``fast`` at ``vx >= speeds[1]``, linear between;
    ``fast`` when ``slow`` is None."""
    if slow is None:
        return fast
    v0, v1 = float(speeds[0]), float(speeds[1])
    if not (math.isfinite(slow) and slow >= 0.0 and math.isfinite(v0) and v0 < v1
            and math.isfinite(v1)):
        raise ValueError(f"{what}: expected None or a finite margin >= 0 [m] and speeds "
                         f"v0 < v1 [m/s], got {slow!r} and {tuple(speeds)!r}")
    f = min(max((float(vx) - v0) / (v1 - v0), 0.0), 1.0)
    return slow + (fast - slow) * f


@dataclass(frozen=True)
class PlannerParams:
    """Tuning of the overtaking planner's geometry (the values of the authors' public code)."""

    range_ahead_base: float = 1.8
    """epsilon * l [m]: an opponent ahead by at most this (plus the speed term) is in range
    (4.5 l with l = 0.4 m)."""
    range_gamma: float = 0.5
    """gamma [s]: the forward range grows by ``range_gamma * |vx_ego - vx_opp|``."""
    range_behind: float = 0.4
    """l [m]: an opponent behind the ego by at most this is in range."""
    bezier_base: float = 4.0
    """Fixed part [m] of the Bezier curve's length in ``s``."""
    bezier_dv_gain: float = 0.5
    """Speed part [s] of the Bezier length: ``s_end = s_ego + bezier_dv_gain * max|dv| +
    bezier_base``, ``dv`` the ego's speed minus each opponent's in range."""
    boundary_fraction: float = 0.8
    """The top and bottom regions put the inner control points at ``+-boundary_fraction *
    half_width`` (clipped to ``ey_limit``)."""
    edge_clearance: float | None = 0.5
    """The top and bottom regions' inner control points [m]: at the time-optimal ``e_y``
    halfway along the curve, moved only as far as needed to lie ``edge_clearance`` beside the
    car that bounds the region (never beyond ``+-boundary_fraction * half_width``), so a pass
    with room to spare stays near the racing line instead of bulging to the edge.  0.5 is the
    planner's separation ``d + epsilon`` (0.35) plus 0.15.  None: the paper's references at
    ``+-boundary_fraction * half_width`` (variant ``boundary_reference``).
    Tuning history: ``docs/tuning.md``, PlannerParams.edge_clearance."""
    ey_limit: float = 0.8
    """Lateral bound [m] of the planner on the ego's centre, ``|e_y| <= ey_limit``.  The
    authors use 0.9, which leaves the footprint 0 to 0.06 m from the edge at the heading
    angles of a pass: measured, plans at 0.9 led to track departures, hence 0.8."""
    safety_margin: float = 0.15
    """Extra clearance [m] added to the footprint in collision checks."""
    dt: float = 0.1
    """Step [s] of the planner's horizon."""
    n_steps: int = 12
    """N_p: planner horizon, the Bezier path is sampled at steps k = 1..N_p."""

    # --- trajectory generation, eq. (7) (one QP per homotopy region)
    K_d: float = 200.0
    """Terminal progress weight: the QP minimises ``-K_d (s_N - s_0)``, so driving farther
    lowers the cost (the paper writes ``p = K_d (s_N - s_0)``; the sign is chosen so that the
    minimiser advances)."""
    Q_ref: float = 5.0
    """Q1: weight on ``(e_y,k - e_y,Bezier(s_ck))^2``, the region's reference path.  The
    authors use 20 (variant ``bezier_weight_20``; ``paper`` keeps it too): with a quarter of
    it the planned pass stays nearer the racing line (``Q_opt``), and the passes are shorter.
    Tuning history: ``docs/tuning.md``, PlannerParams.Q_ref."""
    Q_opt: float = 2.0
    """Q2: weight on ``(e_y,k - e_y,T(s_ck))^2``, the time-optimal (LMPC) trajectory."""
    R_state_rate: tuple[float, float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0, 30.0)
    """R1: weights on the state change ``x_k - x_{k-1}`` (authors: 30 on e_y)."""
    R_input_rate: tuple[float, float] = (1.0, 10.0)
    """R2: weights on the input change ``u_k - u_{k-1}`` (the first against the last input)."""
    R_input: tuple[float, float] = (0.01, 0.01)
    """Small input weight that makes the QP strictly convex in ``u``."""
    vx_max: float = 5.0
    """The planner's speed bound [m/s] (authors' code), relaxed like ``vx_cap_margin`` where
    the car cannot brake down to it in time (on ``m_shape``'s straights the racing line runs
    at 5.5 m/s: a hard bound made every region's QP infeasible there)."""
    vx_cap_margin: float = 0.3
    """Speed cap along the horizon: ``v_x,k <= v_x,T(s_ck) + vx_cap_margin`` [m/s], the
    time-optimal lap's speed at the guessed position (the LTI model's linear tyres know no
    grip limit, so without it the plan enters the hairpin at 4+ m/s).  Relaxed where the
    car cannot brake down to it in time (``v_x,0 + a_min k dt``), so it is always feasible."""
    separation_margin: float = 0.15
    """epsilon of eq. (7) [m]: lateral separation ``|e_y,i - e_y| >= d + epsilon`` whenever the
    constant-speed guess overlaps opponent i longitudinally, ``|ds| < l + epsilon`` (the
    authors' value; 0.3 with the paper's circular barrier, variant ``paper_barrier``), with
    the ego at or above the second of :attr:`slow_margin_speeds`.
    Tuning history: ``docs/tuning.md``, PlannerParams.separation_margin."""
    separation_margin_slow: float | None = 0.10
    """epsilon [m] with the ego at or below the first of :attr:`slow_margin_speeds`, linear in
    its ``v_x`` between the two (:meth:`separation_margin_at`): among slow cars three abreast
    leave no corridor of ``d + 0.15`` on either side of each car, and the ego, slowed to their
    speed, waited behind them for 10 s and more.  None: :attr:`separation_margin` at every
    speed (the rule before, variant ``constant_margins``).
    Tuning history: ``docs/tuning.md``, PlannerParams.separation_margin_slow."""
    slow_margin_speeds: tuple[float, float] = (2.0, 3.0)
    """[m/s] The ego's speeds between which epsilon goes from :attr:`separation_margin_slow`
    to :attr:`separation_margin` (the approach to a pass at racing speed keeps the margin)."""

    def separation_margin_at(self, vx: float) -> float:
        """epsilon [m] at the ego's speed ``vx`` (:attr:`separation_margin_slow`)."""
        return _slow_margin(vx, self.separation_margin, self.separation_margin_slow,
                            self.slow_margin_speeds, "PlannerParams.separation_margin_slow")

    footprint_limit: bool = False
    """Lower the soft lateral bound ``ey_limit`` at each step so that the footprint, turned by
    the time-optimal lap's heading error there, stays within ``ey_limit + d/2``
    (:meth:`TrajectoryPlanner._lateral_limit`).  False (default): ``|e_y| <= ey_limit`` for the
    centre.
    Tuning history: ``docs/tuning.md``, PlannerParams.footprint_limit."""
    separation_heading: bool = True
    """Widen the lateral separation of eq. (7) at each step by the ego's footprint turned
    by the time-optimal lap's heading error there (:meth:`TrajectoryPlanner._separation`;
    0.46 m instead of 0.35 at the 0.8 rad of m_shape_icra2022's first corner entry).  False:
    ``d + epsilon`` everywhere (the paper's)."""
    separation_slack_weight: float = 1e3
    """Quadratic (and 10x that linear) penalty on the separation constraint's slack."""
    track_slack_weight: float = 1e2
    """Quadratic (and 10x that linear) penalty on the soft lateral bound ``|e_y| <= ey_limit``.
    (With the separation slack's 1e3 these keep OSQP at ~175 iterations per region; 1e4 / 1e3
    took ~750.)"""
    infeasible_tol: float = 0.02
    """A candidate whose separation slack exceeds this [m] at some step is *infeasible*: it is
    selected only if no candidate is feasible."""
    max_opponents: int = 6
    """Most opponents in range the planner takes (n + 1 region QPs are built for every count
    1 .. max_opponents); more raise ``ValueError`` (no car is dropped), and a race with more
    opponents than this is refused before it starts (:func:`racepaper.sim.run_closed_loop`)."""
    single_region: bool = False
    """Ablation: solve only one region per step, the one whose corridor is nearest the ego's
    ``e_y`` (no parallel homotopy alternatives)."""
    corridor_min_width: float = 0.15
    """A corridor is *open* when the lateral interval its centre may use (between the
    bounding opponents' ``e_y +- (d + separation_margin)`` and ``+-ey_limit``) is at least
    this wide [m], with the ego at or above the second of :attr:`slow_margin_speeds`.  0
    admits razor-thin corridors: measured on m_shape_icra2022 (Table III case 1174), a pass
    in a corridor of width 0 at the track edge drifted 0.1-0.3 m out of it and ended in a
    side contact.  0.15, not 0.10: at 4.9 m/s a corridor of 0.13 m between a car and the
    outer edge at the first arc's entry is all the MPC-DCBF has too (its barrier and its
    footprint bound leave the same 0.13 m); it relaxed the barrier, the steering swung
    between its bounds and the ego left the track (development Table IV, seed 7, case 554).
    Tuning history: ``docs/tuning.md``, PlannerParams.corridor_min_width."""
    corridor_min_width_slow: float | None = 0.10
    """The corridor's least width [m] with the ego at or below the first of
    :attr:`slow_margin_speeds`, linear in its ``v_x`` between the two
    (:meth:`corridor_min_width_at`), as the slow margins: beside slow cars the ego passes at
    their pace.  None: :attr:`corridor_min_width` at every speed (with
    ``corridor_min_width=0.1`` the rule before, variant ``narrow_corridors``)."""

    def corridor_min_width_at(self, vx: float) -> float:
        """The corridor's least width [m] at the ego's speed ``vx``
        (:attr:`corridor_min_width_slow`)."""
        return _slow_margin(vx, self.corridor_min_width, self.corridor_min_width_slow,
                            self.slow_margin_speeds, "PlannerParams.corridor_min_width_slow")
    corridor_rule: str = "sequence"
    """How a corridor is judged open.  ``"sequence"``: the ego can drive through the cars in
    the order it reaches them, on the region's side of each car in range and on either side
    of the cars ahead beyond the range, within :attr:`corridor_lookahead`
    (:func:`racepaper.planning.geometry.corridor_traversable`).  ``"width"``: the corridor's
    width between its two bounding cars only, wherever they are along ``s`` (variant
    ``width_corridor``).
    Tuning history: ``docs/tuning.md``, PlannerParams.corridor_rule."""
    corridor_lookahead: float = 2.5
    """[s] Cars (in range or not) whose overlap with the ego's constant-speed guess begins
    within this time make the corridor's sequence (``corridor_rule="sequence"``)."""
    corridor_lateral_rate_horizon: float = 1.0
    """[s] In the corridor check (``corridor_rule="sequence"``) a car whose future the ego
    only predicts (a reacting car, :attr:`racepaper.sim.Opponent.predicted`) moves across
    the track at its measured lateral rate ``d e_y / dt`` for up to this long from now, then
    keeps its offset; the interval it covers while it overlaps the ego closes the corridor
    on both of its sides.  The paper's opponents have no lateral rate (their tables are
    unchanged).  0: every car at its current offset.
    Tuning history: ``docs/tuning.md``, PlannerParams.corridor_lateral_rate_horizon."""
    corridor_side_horizon: float | None = None
    """[s] In the corridor check (``corridor_rule="sequence"``), an opponent in range that
    does not bound the region keeps the ego on the region's side of it only if the ego's
    overlap with it begins within this time; one reached later may be passed on either
    side, as a car beyond the range (the region's QP sees no car beyond its horizon, and
    staggered cars can be passed one after the other on different sides).  None: the
    planner's horizon ``n_steps * dt``; ``inf``: every car in range on the region's side
    (the rule before, variant ``fixed_sides``).
    Tuning history: ``docs/tuning.md``, PlannerParams.corridor_side_horizon."""
    corridor_ego_rate: bool = True
    """In the corridor check (``corridor_rule="sequence"``), the ego's lane change over the
    first stretch of the time line starts at its own lateral rate ``d e_y / dt = v_x sin
    e_psi + v_y cos e_psi`` (:func:`racepaper.planning.geometry.lane_change_reach`), at rest
    at its end as every later one.  False: from rest, as before (variant ``no_ego_rate``):
    a corridor the ego is already moving into could count as closed because a lane change
    from rest would not reach it (``l_shape``'s S-bend into the long left arc: the inside
    pass closed, the outside one taken through the arc).
    Tuning history: ``docs/tuning.md``, PlannerParams.corridor_ego_rate."""
    corridor_lateral_accel: float = 9.0
    """[m/s^2] Lateral acceleration of a lane change between two cars of the sequence: in a
    free time ``T`` the ego's centre moves across by at most ``a T^2 / 4``; 0.75-1.05 of the
    car's cornering acceleration on the time-optimal laps (8.6-12 m/s^2).  6.0 before the
    selection's lookahead (variant ``lane_change_6``): the faster lane change let the ego
    take a corridor it then left for another (a departure, Table IV, development seed 8),
    which the lookahead's side choice no longer does; 4.0 lost 0.011 of success on l_shape
    against 6.0.  Tuning history: ``docs/tuning.md``, PlannerParams.lookahead_horizon."""
    skip_closed: bool = True
    """Solve the QPs of closed corridors only when no open corridor's QP succeeds (the
    selected trajectory is the one of solving all n+1).  False: always solve all n+1 (the
    figures of every candidate).
    Tuning history: ``docs/tuning.md``, PlannerParams.skip_closed."""
    condensed: bool = True
    """Solve the region QPs in the inputs and slacks only (the LTI model eliminates the
    states: every matrix stays constant, only vectors change).  False: the sparse form with
    the states as variables and the model as equality rows; same solutions, measured slower
    with OSQP (the equality rows slow ADMM down)."""
    qp_solver: str = "daqp"
    """Solver of the region QPs: ``"daqp"`` (default; a dual active-set method, exact and
    hot-started from each region's last active set; needs ``condensed``) or ``"osqp"``
    (ADMM to ``eps``).  Measured on recorded planner QPs: DAQP 0.12 / 0.30 ms per QP with 1 /
    3 opponents, OSQP 0.45 / 0.91 ms; ``make bench`` compares both
    (``planner_ms_n3`` against ``planner_ms_n3_osqp``)."""
    eps: float = 1e-3
    """OSQP tolerance of the region QPs (``qp_solver="osqp"``)."""
    max_iter: int = 4000
    """Iteration cap of the region QPs (either solver)."""
    parallel: str = "sequential"
    """How the n+1 region QPs are solved: ``"sequential"`` or ``"threads"`` (a persistent
    thread pool).  Measured in ``make bench`` (``planner_ms_n3_all_regions`` against
    ``planner_ms_n3_threads``, all 4 QPs: 1.47 against 2.54 ms): DAQP releases the GIL, but
    the pool's hand-off costs more than these ~0.1 ms QPs, hence the default."""
    # --- selection, eq. (6)
    K_s: float = 10.0
    """Selection progress weight: ``J_s = -K_s (s_N - s_0) + ...``."""
    K_h: float = 100.0
    """Selection penalty per predicted step and opponent with ``h < 0``, i.e. inside the
    ellipse ``ds^2 + de_y^2 < l^2 + d^2`` (the authors' form of the separation term)."""
    switch_penalty: float = 100.0
    """b: added when a candidate's region differs from the region selected at the last step."""
    lookahead_horizon: float | None = 3.0
    """[s] The selection's progress is taken at this time ahead, not at the end of the plan:
    each candidate is rolled on from its plan's last state to here on a coarse model of the
    ego driving the time-optimal lap on the candidate's side of every car it comes alongside
    (:mod:`racepaper.planning.lookahead`), and ``J_s = -K_s (s_L - s_0) + ...`` with ``s_L``
    the ``s`` it reaches.  Which side of a car pays is often decided beyond the plan's 1.2
    s: on ``l_shape`` a car met in the right arc is passed in the long left arc after it,
    whose inside line is half as long as its outside one.  None: the progress at the plan's
    end, eq. (6) as the paper's (variant ``no_lookahead``).  Must exceed ``n_steps * dt``.
    Tuning history: ``docs/tuning.md``, PlannerParams.lookahead_horizon."""
    lookahead_dt: float = 0.1
    """[s] Step of the lookahead's rollout."""
    lookahead_lateral_rate: float = 1.0
    """[m/s] The lookahead's largest lateral speed ``|d e_y / dt|`` (1 m/s: a heading error
    of 0.3 rad at 3.3 m/s)."""
    tie_tol: float = 0.5
    """Candidates whose ``J_s`` is within this of the minimum are ties (0.5: 5 cm of progress
    at ``K_s = 10``); the one whose corridor is nearest the ego's ``e_y`` is selected.  Before
    any overlap the regions' progress is equal to round-off, and picking by round-off sent
    the ego across the front of a near-stopped opponent it could no longer pass (measured:
    a collision in the smoke Table III, case 9, which exact QP solutions exposed)."""


@dataclass(frozen=True)
class MPCCBFParams:
    """The overtaking controller: MPC with discrete-time CBF, eq. (8) of the paper."""

    N: int = 10
    """N_c: controller horizon.
    Tuning history: ``docs/tuning.md``, MPCCBFParams.Q (the heading weight) and N."""
    Q: tuple[float, float, float, float, float, float] = (10.0, 0.0, 0.0, 5.0, 0.0, 50.0)
    """Q~1: weights on the deviation from the planned trajectory (authors' code).
    Tuning history: ``docs/tuning.md``, MPCCBFParams.Q (the heading weight) and N."""
    R: tuple[float, float] = (0.1, 0.1)
    """Q~2: input weights."""
    R_rate: tuple[float, float] = (0.1, 20.0)
    """Input-rate weights on (a, delta), the first against the last applied input (not in the
    paper's eq. (8); with 0 the steering chatters between +-0.5 during passes, the car
    yaws by up to 0.9 rad and leaves the track in 2 of 30 safety scenarios).  20 on the
    steering rate, not 5 (variant ``steering_rate_5``): at 5 the steering still swung by
    0.13 rad a step in overtaking mode (0.06 in the LMPC's), the car yawed at +-2-3 rad/s at
    5 m/s and slid out of the first arc of the paper's track.
    Tuning history: ``docs/tuning.md``, MPCCBFParams.R_rate."""
    gamma: float = 0.6
    """CBF rate, ``h(x_{k+1}) >= gamma omega_k h(x_k)``, ``0 <= gamma < 1``."""
    p_omega: float = 100.0
    """Penalty ``p_omega (1 - omega_k)^2`` on the relaxation ratio ``omega_k >= 0``."""
    metric_ds: bool = True
    """Scale the barrier's ``ds`` by ``1 - kappa e_y`` (the cars' mean offset), the arc length
    between the cars.  False: the paper's ``h`` in plain Frenet ``s``, which on the inside of
    the l_shape hairpin (radius 0.8 m at ``e_y = 0.6``) takes 0.55 m of ``s`` for 0.34 m and let
    the ego touch an opponent in 1 of 30 safety scenarios."""
    margin: float = 0.05
    """Extra clearance [m] on each half-extent of the barrier's shape (:attr:`barrier`; the
    paper's circle has none: variant ``paper_barrier``), with the ego at or above the second
    of :attr:`slow_margin_speeds`."""
    margin_slow: float | None = 0.025
    """The clearance [m] with the ego at or below the first of :attr:`slow_margin_speeds`,
    linear in its ``v_x`` between the two (:meth:`margin_at`), as the planner's
    (:attr:`PlannerParams.separation_margin_slow`): the ellipse's lateral semi-axis alongside
    a car is 0.318 m instead of 0.354.  None: :attr:`margin` at every speed (variant
    ``constant_margins``)."""
    slow_margin_speeds: tuple[float, float] = (2.0, 3.0)
    """[m/s] See :attr:`margin_slow`."""

    def margin_at(self, vx: float) -> float:
        """The barrier's clearance [m] at the ego's speed ``vx`` (:attr:`margin_slow`)."""
        return _slow_margin(vx, self.margin, self.margin_slow, self.slow_margin_speeds,
                            "MPCCBFParams.margin_slow")
    barrier: str = "ellipse"
    """Shape of the barrier's safe set around an opponent, in (ds, de_y), written
    ``h = rho^2 ds^2 + de_y^2 - r^2`` (so h keeps the paper's units and scale):

    * ``"circle"``: the paper's ``h = ds^2 + de_y^2 - (l + margin)^2 - (d + margin)^2``, a
      radius of 0.447 m with no margin;
    * ``"ellipse"``: the smallest ellipse of the rectangles' aspect around the overlap set
      ``|ds| < l + margin, |de_y| < d + margin``: semi-axes sqrt(2) (l + margin) and
      sqrt(2) (d + margin);
    * ``"footprint"``: as ``"ellipse"`` with the ego's footprint turned by its heading error
      at each step of the prediction (taken at the SQP iterate).
    Tuning history: ``docs/tuning.md``, MPCCBFParams.barrier."""

    def barrier_constants(self, vehicle: VehicleParams, epsi=0.0, margin: float | None = None):
        """``(rho^2, r^2)`` of the barrier ``h = rho^2 ds^2 + de_y^2 - r^2`` (:attr:`barrier`)
        at the ego's heading error ``epsi`` (the opponents drive along the track), with the
        clearance ``margin`` (default :attr:`margin`)."""
        l, d = vehicle.length, vehicle.width
        m = self.margin if margin is None else float(margin)
        if self.barrier == "circle":
            return 1.0, (l + m) ** 2 + (d + m) ** 2
        if self.barrier == "ellipse":
            dm, lm = d + m, l + m
            return (dm / lm) ** 2, 2.0 * dm ** 2
        if self.barrier == "footprint":
            c, s = np.cos(epsi), np.abs(np.sin(epsi))
            d_eff = 0.5 * d * (1.0 + c) + 0.5 * l * s + m   # lateral half-extents
            l_eff = 0.5 * l * (1.0 + c) + 0.5 * d * s + m   # longitudinal
            return (d_eff / l_eff) ** 2, 2.0 * d_eff ** 2
        raise ValueError(f"MPCCBFParams.barrier must be 'circle', 'ellipse' or 'footprint', "
                         f"got {self.barrier!r}")
    prediction_growth: tuple[float, float] = (0.4, 0.2)
    """Growth [m/s] of the barrier's semi-axes along ``s`` and ``e_y`` per second of the
    horizon (``t_k = k dt``, none at ``k = 0``, the measured state), for an opponent whose
    future the ego only predicts (:attr:`racepaper.sim.Opponent.predicted`: a reacting car
    seen as a constant-speed car, :func:`racepaper.traffic.predict`); the paper's opponents,
    whose future is known, get none.  The error of that prediction grows about linearly with
    the time ahead: over development ``block`` races (Table IV's draw with seed 7, 36 cases,
    the opponents within 3 m of the ego) its 99th percentile was 0.039 m in ``s`` and 0.022 m
    in ``e_y`` per 0.1 s (0.39 and 0.22 m at 1 s; maxima 0.54 and 0.28 m), with the car's
    ``v_x`` as its speed along ``s``.  With the Frenet rate of ``s`` instead (the prediction
    since, :func:`racepaper.traffic.predict`; development seed 7, 120 races per behaviour) the
    99th percentile at 0.1 / 0.2 / 0.3 s ahead is 0.010 / 0.030 / 0.054 m in ``s`` and
    0.027 / 0.053 / 0.078 m in ``e_y`` against ``block`` cars, 0.007 / 0.022 / 0.041 and
    0.022 / 0.043 / 0.061 m against ``race`` cars: these rates bound the error along ``s``
    twice over and cover three quarters of it across."""
    prediction_growth_until: float = 0.3
    """Time ahead [s] after which the barrier of :attr:`prediction_growth` grows no more
    (``t_k`` is taken as ``min(k dt, prediction_growth_until)``): the ego measures the car
    again at every step, so the first steps' error is the one that can bring it into
    contact; grown over the whole horizon (1 s) the barrier closes gaps the planner judged
    open.  Tuning history: ``docs/tuning.md``, MPCCBFParams.prediction_growth."""
    max_opponents: int = 6
    """Most opponents the controller guards with a barrier: one problem is built for every
    count 1 .. max_opponents; more raise ``ValueError`` (no car is dropped), and a race with
    more opponents than this is refused before it starts."""
    ey_margin: float = 0.2
    """Soft lateral bound ``|e_y| <= half_width - ey_margin`` [m] (the footprint reaches
    0.10-0.16 m beyond the centre at the headings of a pass)."""
    footprint_bound: bool = True
    """Bound the footprint, as the LMPC does (:func:`racepaper.controllers.base.footprint_rows`),
    linearized in ``e_psi`` at :attr:`footprint_heading`, on the condensed QP
    (``qp_solver="daqp"``; the sparse and NLP forms bound the centre).  False: the centre only
    (variant ``centre_bound``).
    Tuning history: ``docs/tuning.md``, MPCCBFParams.footprint_bound."""
    footprint_heading: str = "reference"
    """The heading the footprint bound is linearized at: ``"reference"`` (default) the
    reference's; ``"prediction"`` this controller's own prediction of the last step, shifted
    by one step, as :attr:`linearize_on` ``"previous"`` takes it (the reference's when there
    is none).  A follow or lane reference has ``e_psi = 0``, where the linearized bound is the
    centre's alone and the body's yaw is invisible to it.  Not the default yet: on the
    development seeds it removed three departures on the paper's track and brought one on
    ``l_shape`` (a car turning round in an emergency pass).
    Tuning history: ``docs/tuning.md``, MPCCBFParams.footprint_heading."""
    track_slack_weight: float = 1e4
    """Quadratic (and 10x that linear) penalty on the lateral bound's slack."""
    linearize_on: str = "previous"
    """Where the model is linearized beyond the measured state: ``"previous"`` (default)
    along this controller's own prediction of the last step, shifted by one step
    (real-time-iteration style), when the last step was an overtaking step it solved (else
    along the plan); ``"plan"`` (the paper's way, variant ``plan_linearization``) along the
    planned trajectory.
    Tuning history: ``docs/tuning.md``, MPCCBFParams.linearize_on."""
    solver: str = "sqp"
    """``"sqp"``: our SQP, each iteration one QP built once (the barrier linearized at the
    iterate; default, the fastest measured), solved by :attr:`qp_solver`; or a CasADi
    ``nlpsol`` plugin built once, ``"sqpmethod"`` (with ``qpsol``) or ``"ipopt"``."""
    qp_solver: str = "daqp"
    """QP solver of ``"sqp"``: ``"daqp"`` (default), the condensed QP (the states
    eliminated through the LTV model) by a dual active-set method, exact; or ``"osqp"``, the
    sparse QP by ADMM to ``qp_eps``.  Measured on m_shape_icra2022's Table III: OSQP stopped
    at its 4000-iteration cap (15-25 ms, then a blind fallback) in 183 of 1,200 races,
    mostly at 4-5 m/s with three opponents; DAQP solves those QPs in 0.2-0.35 ms."""
    qpsol: str = "osqp"
    """QP sub-solver of ``sqpmethod``: ``"osqp"`` or ``"qrqp"``."""
    max_iter: int = 20
    """Iteration cap of the SQP (``sqp``, ``sqpmethod``; 100x for ``ipopt``).  Stopped at
    its cap, the SQP returns its last QP's inputs, linearized elsewhere: at 5 (the cap
    before, variant ``sqp_max_iter_5``) 24 % of the solves guarding three cars stopped there
    (measured on development races), some with bang-bang inputs that the next step's
    linearization then took up (a track departure on the first arc).  At 20, 0.3 % do,
    for 13 % more QPs with three cars.
    Tuning history: ``docs/tuning.md``, MPCCBFParams.max_iter."""
    tol: float = 1e-3
    """Step tolerance of the SQP (``sqp``; the NLP tolerance otherwise)."""
    inactive_tol: float = 1e-6
    """The SQP (``sqp`` on DAQP) also stops when every barrier row of its QP is slack by more
    than this at the solution and the barrier holds there by more than this too: the QP
    linearized at that solution has the same solution (its rows are exact there and not
    binding), so the iteration that would only confirm it is skipped (measured on the
    safety set's recorded steps: 2.45 -> 1.61 QPs per solve, inputs equal to 1.4e-12)."""
    qp_eps: float = 1e-4
    """OSQP tolerance of each SQP iteration (``sqp`` with ``qp_solver="osqp"``)."""
    polish: bool = True
    """OSQP's solution polishing in each SQP iteration (an active-set refinement of the ADMM
    iterate).  Measured: without it the first acceleration differs from IPOPT's by 0.04 at
    ``qp_eps = 1e-4``; reaching IPOPT without polishing needs ``qp_eps = 1e-6``, 10x slower."""
    barrier_tol: float = 5e-3
    """A solution whose CBF rows are violated by more than this [m^2] counts as failed (for
    ``sqp``: as *relaxed*, see ``barrier_slack_weight``)."""
    barrier_slack_weight: float = 1e4
    """``sqp`` only: the CBF rows get a slack ``nu >= 0`` with penalty
    ``w nu^2 + 10 w nu``, so the QP is always feasible; when a collision cannot be avoided
    within the model the controller then minimises the violation (brakes and steers away)
    instead of failing into a blind fallback.  A step that needed it is counted
    (:attr:`MPCCBF.n_relaxed`) and reported in the result (``barrier_relaxed``)."""


@dataclass(frozen=True)
class StrategyParams:
    """Tuning of the racing strategy (:class:`racepaper.strategy.RacingStrategy`): when the
    planner engages, whom it plans around, how the ego follows, commits and hands back to the
    LMPC.  Tuning history: ``docs/tuning.md``, StrategyParams."""

    barrier_radius: float = 1.5
    """[m] Opponents within this ``|ds|`` get a barrier in the MPC-CBF even when they are not
    in the overtaking range (e.g. just passed, behind the ego), and the planner keeps the ego
    on its side of them (``TrajectoryPlanner.plan(others=...)``)."""
    rejoin_ey: float = 0.25
    """[m] After the last opponent has left the range, the planner (with no opponent: one
    Bezier back to the time-optimal lap) keeps driving until ``|e_y - e_y,T| <= rejoin_ey``
    and ``|e_psi - e_psi,T| <= rejoin_epsi``; then the LMPC takes over."""
    rejoin_epsi: float = 0.3
    """[rad] See :attr:`rejoin_ey`."""
    rejoin_max_steps: int = 30
    """Hand over to the LMPC after this many rejoining steps in any case."""
    commit_slack: float | None = 0.15
    """[m] When the ego cannot stop behind the opponent ahead in its lane any more (its
    braking distance ``v^2 / (2 |a_min|)`` exceeds the gap), the selected candidate is tracked
    instead of following, if its corridor is open and its separation slack is at most this (a
    pass that is nearly feasible).  None: always follow (the paper's)."""
    keep_pass: bool = True
    """Keep tracking the candidate tracked at the last step (the same corridor around the
    same cars) while its corridor stays open and its separation slack at most
    :attr:`commit_slack`, instead of following whenever it is not exactly feasible.  Without
    it a pass alongside a slow car flickered step by step between tracking (slack 0) and
    following (slack 0.05): the ego braked and accelerated beside the car for 20 s
    (l_shape, Table II, case 54).  False: the rule before (variant ``no_keep_pass``).
    Tuning history: ``docs/tuning.md``, StrategyParams.keep_pass."""
    follow_margin: float = 0.3
    """[m] Following keeps the car ahead this much farther than the planner's overlap
    distance ``l + separation_margin`` (at that distance the ego counts as alongside already,
    eq. (7)'s rule, so no corridor opens while it follows).  0: the gap before."""
    stopping_hysteresis: float = 1.0
    """[m] See :meth:`racepaper.strategy.RacingStrategy._within_stopping_distance`."""
    plan_around_others: bool = True
    """The planner keeps the ego on its side of the cars out of range but within
    :attr:`barrier_radius` (``TrajectoryPlanner.plan(others=...)``).  False: the paper's
    planner, which sees only the cars in range."""
    engage_at_stopping_distance: bool = True
    """Plan around an opponent ahead as soon as the ego's stopping distance to it reaches
    it, even before it is in the overtaking range of eq. (5) (``1.8 + 0.5 |dv|`` m ahead,
    4.3 m at 5 m/s against a braking distance of 12.5 m at the car's 1 m/s^2).  The paper's
    range stays the definition of an overtake's start (:mod:`racepaper.passing`).  False: the
    paper's strategy."""
