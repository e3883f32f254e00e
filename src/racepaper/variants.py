"""The racing stack built once (:func:`make_racer`) and its variants: the ablations, each the
full strategy (:class:`racepaper.strategy.RacingStrategy`) with some fields changed
(:data:`VARIANTS`), and those whose one change a full race witnesses step by step
(:data:`WITNESSES`, :meth:`racepaper.strategy.RacingStrategy.divergences`).  Also importable
from :mod:`racepaper.strategy`."""

from __future__ import annotations

from dataclasses import replace

from .controllers.mpc_cbf import MPCCBF
from .params import Config, MPCCBFParams, PlannerParams, StrategyParams
from .planning.trajectory import TrajectoryPlanner

__all__ = ["VARIANTS", "WITNESSES", "make_racer"]


#: Strategy variants for the ablation table: name -> (use the planner, PlannerParams changes,
#: RacingStrategy attribute changes, MPCCBFParams changes).  ``paper_range``: the paper's
#: engagement, the planner started by the range of eq. (5) only and seeing only the cars in
#: it.  ``paper_barrier``: the paper's barrier, a circle of radius sqrt(l^2 + d^2) = 0.447 m,
#: with the planner's lateral separation (0.5 m) that keeps planned passes outside it.
#: ``plan_linearization``: the MPC-DCBF's model linearized along the plan (the paper's), not
#: along its own last prediction.  ``paper``: the paper's strategy as published wherever ours
#: departs from it by a switch: its engagement, barrier and separation, the corridor judged
#: by its width, no heading in the separation, no commit rule, plain Frenet ``ds`` in the
#: barrier, the centre's lateral bound, the plan's linearization, corridors open from
#: 0.10 m and the authors' weight on the Bezier path.  ``centre_bound``: the
#: MPC-DCBF bounds the car's centre, not its footprint.  ``no_follow_margin``: following at
#: the planner's overlap distance.  ``width_corridor``: a corridor judged open by the gap
#: between its two bounding cars (``PlannerParams.corridor_rule="width"``).
#: ``no_separation_heading``: eq. (7)'s separation without the racing line's heading.
#: ``frenet_ds``: the barrier's ``ds`` in plain Frenet ``s`` (``MPCCBFParams.metric_ds``).
#: ``fixed_sides``: the corridor check keeps the ego on the region's side of every car in
#: range, however late it reaches it (``PlannerParams.corridor_side_horizon = inf``).
#: ``sqp_max_iter_5``: the MPC-DCBF's SQP stopped after 5 iterations (the cap before).
#: ``no_keep_pass``: a pass that is not exactly feasible is left for following at once
#: (``StrategyParams.keep_pass``).  ``constant_margins``: the planner's separation margin and
#: the barrier's clearance the same at every speed (``PlannerParams.separation_margin_slow``,
#: ``MPCCBFParams.margin_slow``; ``paper`` and ``paper_barrier`` keep them constant too).
#: ``boundary_reference``: the top and bottom regions' Bezier references bulge to
#: ``+-boundary_fraction * half_width`` as the paper's (``PlannerParams.edge_clearance``).
#: ``steering_rate_5``: the MPC-DCBF's steering-rate weight 5 instead of 20
#: (``MPCCBFParams.R_rate``; neither is the paper's, whose eq. (8) has no rate term).
#: ``narrow_corridors``: a corridor open from 0.10 m at every speed, not 0.15 m at racing
#: speed (``PlannerParams.corridor_min_width``, ``corridor_min_width_slow``; ``paper``
#: keeps the 0.10 m too).  ``no_lookahead``: the selection compares the candidates' progress
#: at the end of their plans, eq. (6) as the paper's, not at the lookahead horizon
#: (``PlannerParams.lookahead_horizon``; ``paper`` has none either).  ``lane_change_6``: the
#: corridor check's lane change at 6 m/s^2, as before the lookahead, not 9
#: (``PlannerParams.corridor_lateral_accel``; ``paper`` judges corridors by their width).
#: ``no_ego_rate``: the corridor check's lane change from rest, not from the ego's lateral
#: rate (``PlannerParams.corridor_ego_rate``).  ``bezier_weight_20``: eq. (7)'s weight on the
#: region's Bezier path at the authors' 20, not 5 (``PlannerParams.Q_ref``; ``paper`` keeps
#: the 20 too).
VARIANTS = {
    "full": (True, {}, {}, {}),
    "mpc_cbf_only": (False, {}, {}, {}),
    "single_region": (True, {"single_region": True}, {}, {}),
    "no_switch_penalty": (True, {"switch_penalty": 0.0}, {}, {}),
    "paper_range": (True, {}, {"engage_at_stopping_distance": False,
                               "plan_around_others": False}, {}),
    "paper_barrier": (True, {"separation_margin": 0.3, "separation_margin_slow": None}, {},
                      {"barrier": "circle", "margin": 0.0, "margin_slow": None}),
    "plan_linearization": (True, {}, {}, {"linearize_on": "plan"}),
    "centre_bound": (True, {}, {}, {"footprint_bound": False}),
    "no_follow_margin": (True, {}, {"follow_margin": 0.0}, {}),
    "width_corridor": (True, {"corridor_rule": "width"}, {}, {}),
    "no_separation_heading": (True, {"separation_heading": False}, {}, {}),
    "frenet_ds": (True, {}, {}, {"metric_ds": False}),
    "fixed_sides": (True, {"corridor_side_horizon": float("inf")}, {}, {}),
    "sqp_max_iter_5": (True, {}, {}, {"max_iter": 5}),
    "no_keep_pass": (True, {}, {"keep_pass": False}, {}),
    "constant_margins": (True, {"separation_margin_slow": None}, {}, {"margin_slow": None}),
    "boundary_reference": (True, {"edge_clearance": None}, {}, {}),
    "steering_rate_5": (True, {}, {}, {"R_rate": (0.1, 5.0)}),
    "narrow_corridors": (True, {"corridor_min_width": 0.1, "corridor_min_width_slow": None},
                         {}, {}),
    "no_lookahead": (True, {"lookahead_horizon": None}, {}, {}),
    "lane_change_6": (True, {"corridor_lateral_accel": 6.0}, {}, {}),
    "no_ego_rate": (True, {"corridor_ego_rate": False}, {}, {}),
    "bezier_weight_20": (True, {"Q_ref": 20.0}, {}, {}),
    "paper": (True, {"separation_margin": 0.3, "corridor_rule": "width", "Q_ref": 20.0,
                     "separation_heading": False, "separation_margin_slow": None,
                     "edge_clearance": None, "corridor_min_width": 0.1,
                     "corridor_min_width_slow": None, "lookahead_horizon": None},
              {"engage_at_stopping_distance": False, "plan_around_others": False,
               "commit_slack": None},
              {"barrier": "circle", "margin": 0.0, "metric_ds": False, "linearize_on": "plan",
               "footprint_bound": False, "margin_slow": None}),
}


#: The ablation variants whose races a race of this racer witnesses
#: (:meth:`racepaper.strategy.RacingStrategy.divergences`): variant -> (where its one change acts, the change).
#: Each is :data:`VARIANTS`' full strategy with that one field changed (a test holds the two
#: together); ``"margins"``: the slow-speed margins of the planner and the barrier together
#: (``PlannerParams.separation_margin_slow``, ``MPCCBFParams.margin_slow``), the same at
#: every step the ego's speed gives both their full value.
WITNESSES: dict[str, tuple[str, str]] = {
    "no_switch_penalty": ("planner", "switch_penalty=0"),
    "no_lookahead": ("planner", "lookahead_horizon=None"),
    "no_follow_margin": ("strategy", "follow_margin=0"),
    "width_corridor": ("planner", "corridor_rule=width"),
    "fixed_sides": ("planner", "corridor_side_horizon=inf"),
    "sqp_max_iter_5": ("controller", "max_iter=5"),
    "no_keep_pass": ("strategy", "keep_pass=False"),
    "constant_margins": ("margins", "margin_slow=None"),
    "lane_change_6": ("planner", "corridor_lateral_accel=6"),
    "no_ego_rate": ("planner", "corridor_ego_rate=False"),
}


def make_racer(track, data, config=None, planner_params=None, cbf_params=None,
               lmpc_params=None, model=None, variant: str = "full",
               strategy_params=None):
    """The whole racing stack for ``track`` from its offline data, built once.

    Parameters
    ----------
    track : racepaper.track.Track
        The track.
    data : racepaper.offline.OfflineData
        The stored LMPC laps (:func:`racepaper.offline.load_offline`).
    config : racepaper.params.Config, optional
        Vehicle and limits.
    planner_params, cbf_params, lmpc_params, strategy_params : optional
        Tuning of the planner, the MPC-CBF, the LMPC and the strategy
        (:class:`racepaper.params.StrategyParams`; a variant changes some fields of each).
    model : racepaper.dynamics.VehicleModel, optional
        The one vehicle model to share.
    variant : str
        One of :data:`VARIANTS`: ``"full"`` (the paper's strategy with our safety rules) or
        an ablation.

    Returns
    -------
    racepaper.strategy.RacingStrategy
    """
    from .strategy import RacingStrategy     # imports this module: not at module level
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; expected one of {', '.join(VARIANTS)}")
    use_planner, changes, strategy_changes, cbf_changes = VARIANTS[variant]
    from .dynamics import VehicleModel
    from .offline import lmpc_from_data
    from .planning.trajectory import TimeOptimalTrajectory, planner_model_from_laps
    config = config or Config()
    model = model or VehicleModel(config.vehicle, config.sim)
    lmpc = lmpc_from_data(track, data, lmpc_params, model, config.limits, learning=False)
    to = TimeOptimalTrajectory.from_frame(data.time_optimal, track.lap_length)
    lti = planner_model_from_laps(track, data.laps, model=model)
    pp = replace(planner_params or PlannerParams(), **changes)
    planner = TrajectoryPlanner(track, lti, to, pp, config.limits, config.vehicle)
    cbf = replace(cbf_params or MPCCBFParams(), **cbf_changes)
    ctrl = MPCCBF(track, cbf, config.limits, model, config.vehicle)
    planner.barrier = tuple(float(v) for v in cbf.barrier_constants(config.vehicle))
    sp = replace(strategy_params or StrategyParams(), **strategy_changes)
    return RacingStrategy(track, lmpc, planner, ctrl, use_planner=use_planner, params=sp)

