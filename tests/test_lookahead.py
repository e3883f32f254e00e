"""The selection's lookahead (racepaper.planning.lookahead, PlannerParams.lookahead_horizon)."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from racepaper.offline import load_offline
from racepaper.params import PlannerParams, VehicleParams
from racepaper.planning.lookahead import Lookahead
from racepaper.planning.trajectory import (TimeOptimalTrajectory, TrajectoryPlanner,
                                           planner_model_from_laps)
from racepaper.track import Track

DATA = Path(__file__).resolve().parent.parent / "data"
VEH = VehicleParams()
LON, SEP = VEH.length + 0.15, VEH.width + 0.15


@pytest.fixture(scope="module")
def track():
    return Track.from_name("l_shape")


@pytest.fixture(scope="module")
def data():
    if not (DATA / "l_shape" / "laps.csv").is_file():
        pytest.skip("no LMPC data: run `make data`")
    return load_offline(DATA, "l_shape")


@pytest.fixture(scope="module")
def to(track, data):
    return TimeOptimalTrajectory.from_frame(data.time_optimal, track.lap_length)


@pytest.fixture(scope="module")
def look(track, to):
    return Lookahead(track, to, horizon=3.0, dt=0.1, lateral_rate=1.0, a_max=1.0,
                     ey_limit=0.8)


@pytest.mark.parametrize("s0", [1.0, 8.0, 12.5, 16.0])
def test_alone_it_drives_the_time_optimal_lap(track, data, to, look, s0):
    """With no car, from the time-optimal lap's state, 1.8 s of rollout cover the lap's own
    distance in that time within 8 % (the stored lap, its time column; the rollout knows
    no slip, and its speed rises by at most a_max)."""
    lap = data.time_optimal.sort_values("s")
    s, t = lap["s"].to_numpy(), lap["t"].to_numpy() - lap["t"].iloc[0]
    x = to.state_at(s0)
    got = look.progress(1.2, s0, float(x[5]), float(x[0]), np.zeros((0, 3)), [], LON, SEP)
    t0 = np.interp(s0, s, t)
    want = np.interp(t0 + 1.8, np.r_[t, t + t[-1] + 0.1], np.r_[s, s + track.lap_length]) - s0
    assert got - s0 == pytest.approx(want, rel=0.08)


def test_the_inside_of_an_arc_takes_the_ego_farther_than_the_outside(track, to, look):
    """A car on the centre line of l_shape's long left arc (kappa > 0 from s = 7.75 m): the
    pass on its left (inside, +1) reaches farther than the pass on its right (outside)."""
    s0 = 7.9
    assert float(track.curvature(9.0)) > 0.5
    x = to.state_at(s0)
    car = np.array([[s0 + 1.0, 0.0, 1.0]])
    inside = look.progress(1.2, s0, 0.0, float(x[0]), car, [1], LON, SEP)
    outside = look.progress(1.2, s0, 0.0, float(x[0]), car, [-1], LON, SEP)
    assert inside > outside + 0.3


def test_no_room_on_its_side_holds_the_ego_behind_the_car(to, look):
    """A car at e_y +0.7 to be passed above (no room: 0.7 + 0.35 > 0.8): the ego ends
    behind it, at most ``l + epsilon`` short of where the car is at the horizon."""
    s0 = 12.5
    x = to.state_at(s0)
    car = np.array([[s0 + 2.0, 0.7, 1.0]])
    got = look.progress(1.2, s0, 0.0, float(x[0]), car, [1], LON, SEP)
    assert got <= s0 + 2.0 + 1.0 * 3.0 - LON + 1e-9
    free = look.progress(1.2, s0, 0.0, float(x[0]), car, [-1], LON, SEP)
    assert free > got + 1.0


def test_a_car_beyond_the_range_gets_the_side_nearer_the_racing_line(to, look):
    """Side 0 (either) is decided when the ego reaches the car, in place: with the car at
    the edge, only the other side is left."""
    s0 = 12.5
    x = to.state_at(s0)
    sides = [0]
    look.progress(1.2, s0, 0.0, float(x[0]), np.array([[s0 + 1.5, 0.75, 0.5]]), sides, LON,
                  SEP)
    assert sides == [-1]


@pytest.mark.parametrize("bad", [dict(horizon=0.0), dict(dt=-0.1), dict(lateral_rate=np.nan),
                                 dict(a_max=np.inf)])
def test_bad_settings_are_refused(track, to, bad):
    kw = dict(horizon=3.0, dt=0.1, lateral_rate=1.0, a_max=1.0, ey_limit=0.8) | bad
    with pytest.raises(ValueError, match=next(iter(bad))):
        Lookahead(track, to, **kw)


def test_the_planner_refuses_a_lookahead_within_its_plan(track, data, to):
    model = planner_model_from_laps(track, data.laps)
    with pytest.raises(ValueError, match="lookahead_horizon"):
        TrajectoryPlanner(track, model, to, replace(PlannerParams(), lookahead_horizon=1.0))


def test_the_selection_takes_the_progress_at_the_lookahead(track, data, to):
    """Each solved candidate's J_s is -K_s (s_L - s_0) + K_h n_inside (+ the switch penalty),
    with s_L the rollout's from the plan's end (beyond it); without the lookahead, its plan's
    end and no s_L.  The witness counts a step whose selection the two costs decide apart."""
    model = planner_model_from_laps(track, data.laps)
    on = TrajectoryPlanner(track, model, to)
    off = TrajectoryPlanner(track, model, to, replace(PlannerParams(), lookahead_horizon=None))
    x = to.state_at(5.6)
    opps = np.array([[8.2, 0.27, 1.0]])
    p = on.params
    res = on.plan(x, opps)
    solved = [c for c in res.candidates if c.x is not None]
    assert len(solved) == 2
    for c in solved:
        assert c.s_lookahead > c.x[-1, 4]
        assert c.J_s == pytest.approx(-p.K_s * (c.s_lookahead - x[4]) + p.K_h * c.n_inside)
    ref = off.plan(x, opps)
    for c in ref.candidates:
        if c.x is not None:
            assert np.isnan(c.s_lookahead)
            assert c.J_s == pytest.approx(-p.K_s * (c.x[-1, 4] - x[4]) + p.K_h * c.n_inside)
    differs = res.selected != ref.selected
    assert on.divergences["lookahead_horizon=None"] == int(differs)
