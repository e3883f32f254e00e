"""Closed loop: collisions, departures, errors, log schema, laps, reproducibility."""

import numpy as np
import pandas as pd
import pytest

from racepaper.controllers.tracking import PIDController
from racepaper.params import Config, NoiseParams, PIDParams
from racepaper.sim import (LOG_COLUMNS, ControlAction, Opponent, Simulator, rectangles_overlap,
                           run_closed_loop)

L, W = 0.4, 0.2


@pytest.mark.parametrize("other, expected", [
    ((0.0, 0.0, 0.0), True),             # same place
    ((0.39, 0.0, 0.0), True),            # bumpers overlap by 1 cm
    ((0.41, 0.0, 0.0), False),           # 1 cm gap behind
    ((0.0, 0.19, 0.0), True),            # side by side, 1 cm overlap
    ((0.0, 0.21, 0.0), False),           # side by side, 1 cm gap
    ((0.25, 0.0, np.pi / 2), True),      # T-bone: 0.2 + 0.1 reach > 0.25
    ((0.31, 0.0, np.pi / 2), False),     # T-bone just apart
    ((0.3, 0.3, np.pi / 4), False),      # diagonal: bounding boxes overlap, SAT separates
])
def test_rectangle_overlap(other, expected):
    assert rectangles_overlap((0.0, 0.0, 0.0), other, L, W)[0] == expected
    # symmetric and invariant to a common rigid motion
    assert rectangles_overlap(other, (0.0, 0.0, 0.0), L, W)[0] == expected
    th = 0.7
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    p = R @ np.array(other[:2]) + [3.0, -1.0]
    assert rectangles_overlap((3.0, -1.0, th), (*p, other[2] + th), L, W)[0] == expected


def _quiet():
    return Config(noise=NoiseParams(enabled=False))


def test_log_schema_laps_and_opponents(tracks, model):
    track = tracks["l_shape"]
    sim = Simulator(track, _quiet(), model=model)
    opp = [Opponent(s0=8.0, ey=0.7, vx=0.3), Opponent(s0=12.0, ey=-0.7, vx=0.2)]
    res = run_closed_loop(sim, PIDController(PIDParams(v_target=0.8)), np.zeros(6), opp,
                          n_laps=1, case=3)
    assert res.status == "ok"
    assert list(res.log.columns) == LOG_COLUMNS
    counts = res.log.groupby("vehicle").size()
    assert set(counts.index) == {"ego", "opp0", "opp1"} and counts.nunique() == 1
    assert (res.log["case"] == 3).all()
    assert len(res.laps) == 1
    lap_time = res.laps["lap_time"].iloc[0]
    # s advances at about v_t over the lap: the lap time is L / v_t within 15 %
    assert lap_time == pytest.approx(track.lap_length / 0.8, rel=0.15)
    o = res.log[res.log["vehicle"] == "opp0"]
    np.testing.assert_allclose(o["s"], 8.0 + 0.3 * o["t"], atol=1e-12)
    assert res.n_collisions == 0 and res.n_departures == 0


def test_collision_with_parked_car_is_detected(tracks, model):
    track = tracks["l_shape"]
    sim = Simulator(track, _quiet(), model=model)
    res = run_closed_loop(sim, PIDController(), np.zeros(6), [Opponent(0.8, 0.0, 0.0)],
                          n_laps=1, t_max=5.0)
    assert res.n_collisions > 0
    assert set(res.collisions["opponent"]) == {0}
    # first contact when the ego's front reaches the parked car's rear (0.4 m apart)
    t_hit = res.collisions["t"].min()
    s_hit = res.ego.set_index("t").loc[t_hit, "s"]
    assert 0.4 - 0.1 <= s_hit <= 0.4 + 0.1


def test_departure_is_detected(tracks, model):
    sim = Simulator(tracks["l_shape"], _quiet(), model=model)
    res = run_closed_loop(sim, PIDController(PIDParams(ey_target=1.2)), np.zeros(6), n_laps=1,
                          t_max=10.0)
    assert res.n_departures > 0
    # departure = a footprint corner beyond the edge: the centre is within half a diagonal of it
    assert (res.departures["ey"].abs() > 1.0 - 0.5 * np.hypot(L, W)).all()
    ego = res.ego
    inside = ego[ego["ey"].abs() < 1.0 - 0.5 * np.hypot(L, W)]
    assert not set(inside["t"]) & set(res.departures["t"])


class _Bad:
    def __init__(self, u):
        self.u = u

    def reset(self):
        pass

    def control(self, state):
        return ControlAction(u=np.array(self.u, dtype=float), mode="bad")


@pytest.mark.parametrize("u, word", [([2.0, 0.0], "acceleration"), ([0.0, -0.8], "steering"),
                                     ([np.nan, 0.0], "finite")])
def test_bad_input_stops_the_run_with_a_message(tracks, model, u, word):
    sim = Simulator(tracks["l_shape"], _quiet(), model=model)
    res = run_closed_loop(sim, _Bad(u), np.zeros(6), n_laps=1)
    assert res.status == "error"
    assert word in res.message and "step 0" in res.message
    assert len(res.ego) == 0


def test_non_finite_state_is_an_error(tracks, model):
    sim = Simulator(tracks["l_shape"], _quiet(), model=model)
    x0 = sim.initial_state(vx=1.0)
    x0[1] = np.inf
    res = run_closed_loop(sim, PIDController(), x0, n_laps=1)
    assert res.status == "error" and "finite" in res.message


def test_same_seed_same_log(tracks, model):
    track = tracks["goggle"]
    logs = []
    for seed in (1, 1, 2):
        sim = Simulator(track, Config(), rng=np.random.default_rng(seed), model=model)
        logs.append(run_closed_loop(sim, PIDController(), np.zeros(6), n_laps=1, t_max=5.0).log)
    pd.testing.assert_frame_equal(logs[0], logs[1])
    assert not logs[0]["vy"].equals(logs[2]["vy"])


def test_bad_arguments(tracks, model):
    sim = Simulator(tracks["l_shape"], _quiet(), model=model)
    with pytest.raises(ValueError, match="n_laps"):
        run_closed_loop(sim, PIDController(), np.zeros(6), n_laps=0)


# --------------------------------------------------------------------------- opponents checked
@pytest.mark.parametrize("kwargs, match", [
    (dict(s0=float("nan"), ey=0.0, vx=0.5), "field s0"),
    (dict(s0=5.0, ey=float("inf"), vx=0.5), "field ey"),
    (dict(s0=5.0, ey=0.0, vx=-0.1), "field vx .* >= 0"),
    (dict(s0="far", ey=0.0, vx=0.5), "field s0"),
])
def test_an_opponent_with_a_bad_field_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Opponent(**kwargs)


@pytest.mark.parametrize("opps, match", [
    ([Opponent(5.0, 0.95, 0.5)], r"opponent 0: field ey = 0.95 .* off the track"),
    ([Opponent(5.0, 0.0, 0.5), Opponent(8.0, -0.91, 0.5)], "opponent 1: field ey"),
    ([Opponent(0.2, 0.05, 0.5)], "opponent 0: field s0 .* on top of the ego"),
    ([Opponent(5.0, 0.0, 0.5), Opponent(5.3, 0.1, 0.2)], "opponent 1: .* overlaps opponent 0"),
])
def test_a_race_refuses_impossible_opponents_before_it_starts(tracks, model, opps, match):
    sim = Simulator(tracks["l_shape"], _quiet(), model=model)
    calls = []

    class Spy(PIDController):
        def control(self, state):
            calls.append(state.t)
            return super().control(state)

    with pytest.raises(ValueError, match=match):
        run_closed_loop(sim, Spy(), np.zeros(6), opps, n_laps=1)
    assert calls == []                      # nothing raced


def test_a_race_refuses_more_opponents_than_the_controller_handles(tracks, model):
    sim = Simulator(tracks["l_shape"], _quiet(), model=model)
    ctrl = PIDController()
    ctrl.max_opponents = 2
    opps = [Opponent(3.0 + 2 * i, 0.0, 0.5) for i in range(3)]
    with pytest.raises(ValueError, match="3 opponents, but the controller handles at most 2"):
        run_closed_loop(sim, ctrl, np.zeros(6), opps, n_laps=1)


@pytest.mark.parametrize("ego, cause", [
    ((-0.35, 0.02, 0.0), "ego_into_opponent"),      # the ego's nose in the opponent's tail
    ((0.35, -0.03, 0.1), "opponent_from_behind"),   # the opponent's nose in the ego's tail
    ((0.05, 0.17, 0.0), "side_contact"),            # side by side
    ((-0.2, 0.16, 0.3), "side_contact"),            # a swerve into the opponent's flank
])
def test_collision_cause_from_the_contact_geometry(ego, cause):
    from racepaper.sim import collision_cause
    assert rectangles_overlap(ego, (0.0, 0.0, 0.0), L, W)[0]
    assert collision_cause(ego, (0.0, 0.0, 0.0), L, W) == cause
    # the same contact anywhere, in any direction
    th = -2.1
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    p = R @ np.array(ego[:2]) + [1.0, 4.0]
    assert collision_cause((*p, ego[2] + th), (1.0, 4.0, th), L, W) == cause


def test_the_log_names_the_cause_of_every_contact(tracks, model):
    sim = Simulator(tracks["l_shape"], _quiet(), model=model)
    res = run_closed_loop(sim, PIDController(), np.zeros(6), [Opponent(0.8, 0.0, 0.0)],
                          n_laps=1, t_max=5.0)
    assert list(res.collisions.columns) == ["t", "opponent", "cause"]
    assert res.collisions["cause"].iloc[0] == "ego_into_opponent"


def test_overlap_prefilter_never_changes_the_answer():
    """The circumradius prefilter of rectangles_overlap against the bare separating-axis test,
    on random pairs around the distance where corners first touch (diagonal 0.447 m)."""
    from racepaper.sim import _sat_overlap
    rng = np.random.default_rng(3)
    n = 20000
    a = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-4, 4, n)])
    r = rng.uniform(0.15, 0.5, n)
    th = rng.uniform(0, 2 * np.pi, n)
    b = np.column_stack([a[:, 0] + r * np.cos(th), a[:, 1] + r * np.sin(th),
                         rng.uniform(-4, 4, n)])
    got, ref = rectangles_overlap(a, b, 0.4, 0.2), _sat_overlap(a, b, 0.4, 0.2)
    assert 0.05 < ref.mean() < 0.95          # both answers occur
    np.testing.assert_array_equal(got, ref)
