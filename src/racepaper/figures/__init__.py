"""Drawing code of every figure of the project; the notebooks call it and never re-implement it.

Conventions
-----------
* Only matplotlib's object API is used: a new figure comes from :func:`matplotlib.pyplot.subplots`
  (so that notebooks with the inline backend display it), everything else is a method of a
  ``Figure`` or ``Axes``.  No backend is selected here: headless runs (papermill, CI) work
  because Jupyter kernels use the inline backend, and scripts may choose their own backend.
* Functions that draw into one panel take an optional ``ax`` and return it; functions that
  build a multi-panel figure take optional ``axes`` and return the ``Figure``.
* Track style as in the paper: boundaries solid blue, centre line dashed brown, start line
  marked across the track at ``s = 0`` with an arrow in the direction of travel.
* :func:`save_figure` writes ``.pdf`` and ``.png`` (150 dpi) next to each other.

Modules, one per paper figure or family (every public name is re-exported here): :mod:`.base`
(tracks, a lap, the styles, saving), :mod:`.strategy` (Fig. 2, the strategy diagram),
:mod:`.lmpc` (Fig. 3, lap times), :mod:`.vehicles` (cars and the overtaking figures' helpers),
:mod:`.overtaking` (Figs. 1, 4-8), :mod:`.animation` (the GIF) and :mod:`.campaigns` (solve
times, success rates, overtaking times).  What a figure shows (which race, which recorded
step) is chosen in :mod:`racepaper.analysis`, not here.
"""


from __future__ import annotations

from .base import (BOUNDARY_STYLE, CENTERLINE_STYLE, START_STYLE, SPEED_CMAP,
                   draw_track, plot_tracks, plot_path_speed, plot_speed_profile,
                   plot_lateral_error, plot_lap, save_figure)
from .lmpc import LMPC_STYLE, plot_lap_times, plot_lmpc_step
from .vehicles import OVERTAKE_STYLE, draw_vehicle
from .overtaking import (plot_overtake_snapshot, plot_overtake_snapshots,
                         plot_planner_candidates, plot_bezier_control_points,
                         plot_bezier_corner_case, plot_speed_ey_comparison)
from .animation import animate_overtake
from .strategy import plot_strategy_diagram
from .campaigns import (CAMPAIGN_STYLE, plot_solve_time_boxplot, plot_success_rates,
                        plot_overtaking_time_distributions)
from .traffic import BEHAVIOUR_STYLE, plot_success_by_behaviour
from .compose import (figure_control_points, figure_lmpc_step, figure_overtaking_times,
                      figure_planner_step, figure_success_rates)

__all__ = ["BOUNDARY_STYLE", "CENTERLINE_STYLE", "START_STYLE", "SPEED_CMAP", "draw_track",
           "plot_tracks", "plot_path_speed", "plot_speed_profile", "plot_lateral_error",
           "plot_lap", "save_figure", "LMPC_STYLE", "plot_lmpc_step",
           "plot_lap_times", "OVERTAKE_STYLE", "draw_vehicle",
           "plot_overtake_snapshot", "plot_overtake_snapshots", "plot_planner_candidates",
           "plot_bezier_control_points", "plot_bezier_corner_case", "plot_speed_ey_comparison",
           "animate_overtake", "CAMPAIGN_STYLE", "plot_solve_time_boxplot",
           "plot_success_rates", "plot_overtaking_time_distributions", "plot_strategy_diagram",
           "BEHAVIOUR_STYLE", "plot_success_by_behaviour", "figure_lmpc_step",
           "figure_planner_step", "figure_control_points", "figure_success_rates",
           "figure_overtaking_times"]
