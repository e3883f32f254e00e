"""Opponents that react (racepaper.traffic): the policies, the pairwise contacts with their
fault, and the multi-car loop, which races the paper's constant opponents exactly as
run_closed_loop does."""

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from racepaper.controllers.tracking import PIDController
from racepaper.params import BlockParams, FollowParams, Limits, PIDParams, VehicleParams
from racepaper.sim import Opponent, RaceState, Simulator, run_closed_loop
from racepaper.track import Track
from racepaper.traffic import (BlockPolicy, FollowPolicy, ReactiveOpponent, contact_fault,
                               predict, run_traffic)

VEH = VehicleParams()


@pytest.fixture(scope="module")
def track():
    return Track.from_name("m_shape_icra2022")         # a 7 m straight from the start


def _cars(*rows):
    """Frenet rows (vx, vy, wz, epsi, s, ey) from (s, ey, vx) triples."""
    return np.array([[vx, 0.0, 0.0, 0.0, s, ey] for s, ey, vx in rows], dtype=float)


def test_reactive_opponents_are_checked_and_named():
    with pytest.raises(ValueError, match="behaviour 'swerve'"):
        ReactiveOpponent(3.0, 0.0, 0.5, "swerve")
    with pytest.raises(ValueError, match="needs a racer of its own"):
        run_traffic(Simulator(Track.from_name("l_shape"), rng=np.random.default_rng(0)),
                    PIDController(), np.zeros(6), [ReactiveOpponent(3.0, 0.0, 0.5, "race")])
    with pytest.raises(ValueError, match="field vx"):
        ReactiveOpponent(3.0, 0.0, -0.5, "follow")
    with pytest.raises(ValueError, match="Opponent or a ReactiveOpponent"):
        run_traffic(Simulator(Track.from_name("l_shape"), rng=np.random.default_rng(0)),
                    PIDController(), np.zeros(6), [(3.0, 0.0, 0.5)])


def test_follow_keeps_its_speed_on_a_free_road_and_brakes_behind_a_slower_car(track):
    p = FollowPolicy(0.3, 1.0)
    free = _cars((0.0, -0.6, 0.5), (2.0, 0.3, 0.6))              # the ego is in another lane
    assert p.leader(1, free, track) is None
    assert p.acceleration(1, free, track) == pytest.approx(1.5 * 0.4)    # k_v (v0 - v)
    close = _cars((0.0, -0.6, 0.5), (2.0, 0.3, 1.0), (2.6, 0.32, 0.2))  # 0.2 m bumper gap
    j, gap = p.leader(1, close, track)
    assert j == 2 and gap == pytest.approx(0.2)
    assert p.acceleration(1, close, track) == Limits().a_min             # brake hard
    # a car in the lane 3 m ahead at the same speed: the gap rule's term is small
    far = _cars((0.0, -0.6, 0.5), (2.0, 0.3, 1.0), (5.4, 0.3, 1.0))
    assert -0.1 < p.acceleration(1, far, track) < 0.0


def test_a_follower_never_drives_into_the_slow_car_ahead_in_its_lane(track):
    """Closed loop: a follower at 1.0 m/s, 1.5 m behind a constant car at 0.2 m/s in its lane
    (the ego far behind in another lane): it slows to the leader's speed and keeps a gap of
    at least the jam distance minus the noise's few centimetres, never touching it."""
    sim = Simulator(track, rng=np.random.default_rng(3))
    ego = PIDController(PIDParams(v_target=0.3, ey_target=-0.6))
    x0 = sim.initial_state(0.0, -0.6, 0.3)
    res = run_traffic(sim, ego, x0, [Opponent(3.0, 0.3, 0.2),
                                     ReactiveOpponent(1.5, 0.3, 1.0, "follow")], t_max=15.0)
    log = res.closed_loop.log
    lead, foll = (log[log["vehicle"] == v].reset_index(drop=True) for v in ("opp0", "opp1"))
    gap = lead["s"] - foll["s"] - VEH.length
    assert len(res.contacts) == 0 and res.closed_loop.status == "timeout"
    assert gap.min() > FollowParams().min_gap - 0.05
    assert foll["vx"].iloc[-20:].mean() == pytest.approx(0.2, abs=0.05)
    assert (foll["ey"] - 0.3).abs().max() < 0.05                        # it kept its lane


def test_a_blocker_moves_towards_the_car_behind_at_a_bounded_rate_after_its_delay(track):
    """The ego closes on a blocker from its right: the blocker's lane target follows the
    ego's e_y seen a reaction delay ago, never faster than the lateral speed, and returns
    nowhere beyond its bound."""
    b = BlockParams()
    p = BlockPolicy(0.4, 0.3, block=b, dt=0.1)
    cars = _cars((0.0, -0.5, 1.0), (1.5, 0.4, 0.3))
    lanes = []
    for k in range(20):
        p.control(0.1 * k, 1, cars, track)
        lanes.append(p.lane)
    steps = np.diff([0.4] + lanes)
    delay = round(b.reaction_delay / 0.1)
    assert np.all(steps[:delay] == 0.0)                        # not seen long enough yet
    assert np.all(steps[delay:] < 0) and np.max(np.abs(steps)) <= b.lateral_speed * 0.1 + 1e-12
    far = _cars((0.0, -0.5, 1.0), (5.0, 0.4, 0.3))            # nobody within range behind
    q = BlockPolicy(0.4, 0.3, block=b, dt=0.1)
    for k in range(10):
        q.control(0.1 * k, 1, far, track)
    assert q.lane == 0.4
    edge = _cars((0.0, -0.95, 1.0), (1.5, -0.6, 0.3))
    r = BlockPolicy(-0.6, 0.3, block=b, dt=0.1)
    for k in range(30):
        r.control(0.1 * k, 1, edge, track)
    assert r.lane == pytest.approx(-b.ey_limit)


def test_a_blocker_never_moves_into_a_car_alongside(track):
    """A car beside the blocker (within a car length) bounds its lane: the ego behind on the
    far side pulls the lane towards it only up to a car width plus the lane margin from the
    car alongside (measured before this rule: 3 of 48 races with three blockers had two of
    them side by side in contact)."""
    p = BlockPolicy(0.5, 0.3, dt=0.1)
    cars = _cars((0.0, -0.6, 1.0), (1.5, 0.5, 0.3), (1.6, 0.1, 0.3))   # car 2 alongside, below
    for k in range(40):
        p.control(0.1 * k, 1, cars, track)
    room = VEH.width + FollowParams().lane_margin
    assert p.lane == pytest.approx(0.1 + room)


def test_contact_fault_the_car_behind_or_the_one_that_moved_across():
    L, W = VEH.length, VEH.width
    a, b = _cars((0.0, 0.0, 1.0), (0.35, 0.02, 0.5))            # a's front into b's rear
    assert contact_fault(a, (0.0, 0.0, 0.0), b, (0.35, 0.02, 0.0), L, W) == ("rear_end", "a")
    assert contact_fault(b, (0.35, 0.02, 0.0), a, (0.0, 0.0, 0.0), L, W) == ("rear_end", "b")
    # side by side, b to a's left; a steers left (towards b) while b goes straight
    a = np.array([1.0, 0.0, 0.0, 0.3, 0.0, 0.0])
    b = np.array([1.0, 0.0, 0.0, 0.0, 0.05, 0.18])
    assert contact_fault(a, (0.0, 0.0, 0.3), b, (0.05, 0.18, 0.0), L, W) == ("side_contact", "a")
    b_in = np.array([1.0, 0.0, 0.0, -0.5, 0.05, 0.18])           # b cuts down harder
    assert contact_fault(a, (0.0, 0.0, 0.3), b_in, (0.05, 0.18, -0.5), L, W)[1] == "b"


def test_predict_extrapolates_the_current_measurement():
    o = predict([0.8, 0.0, 0.0, 0.1, 12.0, -0.3], t=5.0)
    assert (o.s_at(5.0), o.ey, o.vx) == (pytest.approx(12.0), -0.3, 0.8)
    assert float(o.s_at(6.0)) == pytest.approx(12.8)
    # only a prediction, so the ego's barriers keep a margin for it; the paper's car is exact
    assert o.predicted and not Opponent(1.0, 0.0, 0.5).predicted
    state = RaceState(t=5.0, x=np.zeros(6), track=None, opponents=[Opponent(1.0, 0.0, 0.5), o])
    np.testing.assert_array_equal(state.predicted(), [False, True])
    assert state.opponents_at(0).shape == (2, 3)


def test_constant_opponents_race_exactly_as_in_run_closed_loop(track):
    """With the paper's opponents only, run_traffic is run_closed_loop: the same ego states,
    inputs, laps and contacts, bit for bit (the same simulator calls in the same order)."""
    opps = [Opponent(3.0, 0.3, 0.2), Opponent(5.0, -0.4, 0.4)]
    ego = PIDController(PIDParams(v_target=0.8, ey_target=-0.6))
    runs = []
    for run in (run_closed_loop, run_traffic):
        sim = Simulator(track, rng=np.random.default_rng(11))
        out = run(sim, ego, sim.initial_state(0.0, -0.6, 0.8), opps, t_max=12.0)
        runs.append(out if run is run_closed_loop else out.closed_loop)
    a, b = runs
    cols = ["t", "vx", "vy", "wz", "epsi", "s", "ey", "X", "Y", "psi", "a", "delta", "lap"]
    pd.testing.assert_frame_equal(a.ego[cols], b.ego[cols])
    for v in ("opp0", "opp1"):
        pd.testing.assert_frame_equal(
            a.log.loc[a.log["vehicle"] == v, ["t", "s", "ey", "X", "Y"]].reset_index(drop=True),
            b.log.loc[b.log["vehicle"] == v, ["t", "s", "ey", "X", "Y"]].reset_index(drop=True))
    assert a.status == b.status and a.laps.equals(b.laps) and a.collisions.equals(b.collisions)
    assert math.isclose(a.n_departures, b.n_departures)


def test_table4_cases_race_the_same_starts_once_per_behaviour():
    from pathlib import Path

    from racepaper.campaign import campaign_cases
    data = Path(__file__).resolve().parent.parent / "data"
    if not (data / "m_shape_icra2022" / "ocp.csv").is_file():
        pytest.skip("no LMPC data: run `make data`")
    cases = campaign_cases("table4", 2, data_dir=data)
    per = len(cases) // 4
    assert len(cases) == 4 * 3 * 2 * 2 and [c.index for c in cases] == list(range(len(cases)))
    assert [c.behaviour for c in cases[::per]] == ["constant", "follow", "block", "race"]
    assert {c.speed_bin for c in cases} == {(0.4, 0.8), (0.8, 1.2)}
    for j in range(per):             # a paired comparison: the same draw for each behaviour
        assert (cases[j].opponents == cases[per + j].opponents == cases[2 * per + j].opponents
                == cases[3 * per + j].opponents)
    from racepaper.traffic import reacting
    assert all(isinstance(o, ReactiveOpponent) and o.behaviour == "race"
               for o in reacting(cases[-1].opponents, cases[-1].behaviour))
    assert all(type(o) is Opponent for o in reacting(cases[0].opponents, "constant"))
    with pytest.raises(ValueError, match="behaviour 'swerve'"):
        reacting(cases[0].opponents, "swerve")


def test_table4_counts_success_and_collisions_by_fault():
    from racepaper.table4 import table4
    rows = []
    for b in ("constant", "follow", "block"):
        for k in range(4):
            rows.append({"campaign": "table4", "case": len(rows), "n_opponents": 1,
                         "speed_lo": 0.4, "speed_hi": 0.8, "complete": True,
                         "success": k < 3 or b == "constant", "collisions": int(b == "block" and k == 3),
                         "departures": 0, "deadlock": False, "bound_success": True,
                         "behaviour": b, "ego_fault_steps": 0,
                         "opponent_fault_steps": int(b == "block" and k == 3),
                         "between_opponents_steps": 0, "overtake_time_max": 1.0 + k,
                         "opponent_cbf_failures": int(b == "follow" and k == 0),
                         "opponent_planner_fallback_steps": 0})
    t = table4(pd.DataFrame(rows), behaviours=("constant", "follow", "block"), counts=(1,),
               bins=((0.4, 0.8),))
    assert t["behaviour"].tolist() == ["constant", "follow", "block"]
    assert t["successes"].tolist() == [4, 3, 3] and t["cases"].tolist() == [4, 4, 4]
    assert t.loc[2, "opponent_fault_collision_cases"] == 1 and t["ego_fault_collision_cases"].sum() == 0
    assert t.loc[0, "overtake_time_mean_s"] == pytest.approx(2.5)
    assert t["opponent_fallback_cases"].tolist() == [0, 1, 0]
    with pytest.raises(ValueError, match="behaviour \\['swerve'\\]"):
        table4(pd.DataFrame([dict(rows[0], behaviour="swerve")]), counts=(1,), bins=((0.4, 0.8),))


def test_a_policy_that_fails_stops_the_race_naming_the_car(track):
    class Broken(FollowPolicy):
        def control(self, t, me, cars, track):
            return np.array([np.nan, 0.0])

    import racepaper.traffic as tr
    orig = tr.make_policy
    tr.make_policy = lambda o, *a, **k: Broken(o.ey, o.vx)
    try:
        sim = Simulator(track, rng=np.random.default_rng(0))
        res = run_traffic(sim, PIDController(PIDParams(ey_target=-0.6)),
                          sim.initial_state(0.0, -0.6, 0.5),
                          [ReactiveOpponent(3.0, 0.3, 0.5)], t_max=2.0)
    finally:
        tr.make_policy = orig
    assert res.closed_loop.status == "error"
    assert res.closed_loop.message.startswith("step 0 (t = 0.0 s), opp0: input must be")


@pytest.fixture(scope="module")
def race_data(track):
    from racepaper.offline import load_offline
    root = Path(__file__).resolve().parent.parent / "data"
    if not (root / track.name / "laps.csv").is_file():
        pytest.skip("no LMPC data: run `make data`")
    return load_offline(root, track.name, require_ocp=True)


def test_a_race_opponent_keeps_its_cap_and_lane_and_passes_a_slower_car(track, race_data):
    """``race``: the racing strategy capped at the car's speed.  On the start straight, a race
    car at 1.0 m/s in the lane e_y = 0.3, 4 m behind a constant car at 0.3 m/s in the same
    lane, with the ego (a PID car at 0.3 m/s) far behind on the other side: it cruises in its
    lane at its cap (speed within 0.03 m/s of it before it reaches the slow car, never above
    cap + 0.03), then plans around the slow car and passes it within 12 s, no contact
    between any two cars; alone afterwards, it is back in cruise mode."""
    from racepaper.strategy import make_racer
    opp_racer = make_racer(track, race_data)
    sim = Simulator(track, rng=np.random.default_rng(5))
    ego = PIDController(PIDParams(v_target=0.3, ey_target=-0.6))
    opps = [ReactiveOpponent(2.0, 0.3, 1.0, "race"), Opponent(6.0, 0.3, 0.3)]
    out = run_traffic(sim, ego, sim.initial_state(0.0, -0.6, 0.3), opps, t_max=12.0,
                      racers=[opp_racer, None])
    log = out.closed_loop.log
    car = log[log["vehicle"] == "opp0"].reset_index(drop=True)
    slow = log[log["vehicle"] == "opp1"].reset_index(drop=True)
    assert len(out.contacts) == 0, out.contacts
    assert car["vx"].max() <= 1.0 + 0.03
    early = car[(car["t"] >= 1.0) & (car["t"] <= 2.0)]
    np.testing.assert_allclose(early["vx"], 1.0, atol=0.03)
    np.testing.assert_allclose(early["ey"], 0.3, atol=0.05)
    assert car["s"].iloc[-1] > slow["s"].iloc[-1] + VEH.length     # passed it
    assert (car["ey"] - 0.3).abs().max() > 2 * VEH.width - 0.05    # by changing lane
    assert opp_racer.mode == "cruise"
    assert opp_racer.stats()["cbf_failures"] == 0        # its own solver, counted
    with pytest.raises(ValueError, match="set_cruise: speed"):
        opp_racer.set_cruise(0.0)
    opp_racer.set_cruise(None)
    assert opp_racer.planner.limits.vx_max > 1.0                  # uncapped again


def test_predict_takes_the_speed_along_s_on_a_curve(track):
    """With the track, the prediction's speed is the Frenet rate of ``s``: ``v_x`` on a
    straight at ``e_psi = 0``, ``(v_x cos e_psi - v_y sin e_psi) / (1 - kappa e_y)`` on a
    curve (0.32 m outside a curve of radius 1 m: 1.12 m/s of body speed is 0.85 m/s of s)."""
    straight = predict([0.8, 0.0, 0.0, 0.0, 3.0, 0.2], 0.0, track)
    assert straight.vx == pytest.approx(0.8, abs=1e-12)
    s_c = next(s for s in np.linspace(0.0, track.lap_length, 2001)
               if abs(float(track.curvature(s))) > 0.5)
    k = float(track.curvature(s_c))
    row = [1.12, 0.05, 0.0, 0.1, s_c, -0.32 * np.sign(k)]
    o = predict(row, 0.0, track)
    expect = (1.12 * math.cos(0.1) - 0.05 * math.sin(0.1)) / (1.0 + 0.32 * abs(k))
    assert o.vx == pytest.approx(expect, rel=1e-12)
    assert o.vx < 0.95 * 1.12                                  # slower along s outside
    assert predict(row, 0.0).vx == 1.12                       # no track: v_x itself
    # its lateral rate, for the planner's corridor check; the paper's car has none
    assert o.ey_rate == pytest.approx(1.12 * math.sin(0.1) + 0.05 * math.cos(0.1), rel=1e-12)
    state = RaceState(t=0.0, x=np.zeros(6), track=track, opponents=[Opponent(1.0, 0.0, 0.5), o])
    np.testing.assert_array_equal(state.lateral_rates(), [0.0, o.ey_rate])


@pytest.fixture(scope="module")
def opp_racer(track, race_data):
    from racepaper.strategy import make_racer
    return make_racer(track, race_data)


def test_a_capped_racer_plans_on_a_model_linearized_at_its_cap(opp_racer):
    """The planner's model at racing speed (3.8 m/s) is no model of a car at 0.5 m/s: at the
    first corner's entry it plans ``v_y`` above 0.5 m/s and ``omega`` above 2 rad/s there
    (measured 1.0 and 2.6), which the MPC-DCBF then cannot follow.  Capped at 0.5 m/s the
    racer plans on the model at 0.5 m/s (``v_y`` below 0.2 m/s, measured 0.11); the model is
    kept per speed rounded to 0.05 m/s and the ego's planner comes back uncapped."""
    from dataclasses import replace
    r = opp_racer
    r.set_cruise(None)
    base = r.planner
    assert base.model.speed > 3.0
    x = np.array([0.5, 0.0, 0.0, 0.0, 6.5, -0.3])
    opps = np.array([[7.5, -0.3, 0.2]])
    lim = base.limits
    base.limits = replace(lim, vx_max=0.5)
    try:
        pb = base.plan(x, opps, ids=np.array([0]))
    finally:
        base.limits = lim
    r.set_cruise(0.5, -0.3)
    assert r.planner is not base and r.planner.model.speed == pytest.approx(0.5)
    pc = r.planner.plan(x, opps, ids=np.array([0]))
    assert pb.success and pc.success
    assert np.abs(pb.x[:, 1]).max() > 0.5 and np.abs(pb.x[:, 2]).max() > 2.0
    assert np.abs(pc.x[:, 1]).max() < 0.2
    assert pc.x[:, 0].max() <= 0.5 + 1e-6
    planner_05 = r.planner
    r.set_cruise(0.51, 0.0)
    assert r.planner is planner_05                         # one planner per 0.05 m/s
    r.set_cruise(0.63, 0.0)
    assert r.planner.model.speed == pytest.approx(0.65)
    r.set_cruise(10.0, 0.0)
    assert r.planner is base                               # at racing speed: the ego's
    r.set_cruise(None)
    assert r.planner is base and r.planner.limits.vx_max == lim.vx_max


def test_a_capped_racer_plans_only_around_slower_cars_ahead_in_its_lane(opp_racer):
    """Which cars start a capped racer's planner: ahead, in its lane and slower than its cap;
    not a car beside its lane (0.64 m across), a faster car ahead, or a car behind."""
    r = opp_racer
    r.set_cruise(0.9, 0.1)
    try:
        x = np.array([0.9, 0.0, 0.0, 0.0, 3.0, 0.1])
        opps = np.array([[4.0, 0.1, 0.5],        # ahead, in lane, slower: pass it
                         [4.0, -0.54, 0.5],      # ahead, 0.64 m beside the lane
                         [4.0, 0.2, 1.2],        # ahead in lane, faster
                         [2.5, 0.1, 3.0]])       # behind
        np.testing.assert_array_equal(r._cruise_engages(x, opps), [True, False, False, False])
    finally:
        r.set_cruise(None)


def test_the_planner_takes_one_lateral_rate_per_car(opp_racer):
    """``plan(ey_rate=)``: one rate per car of each group, else a ValueError naming the
    sizes; with every rate 0 the plan is the one without rates."""
    pl = opp_racer.planner
    x = np.array([3.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    opps = np.array([[4.0, 0.3, 0.5], [4.1, -0.4, 0.5]])
    pl.reset()
    base = pl.plan(x, opps)
    pl.reset()
    same = pl.plan(x, opps, ey_rate=(np.zeros(2), None, None))
    np.testing.assert_array_equal(base.x, same.x)
    assert [c.open for c in base.candidates] == [c.open for c in same.candidates]
    with pytest.raises(ValueError, match=r"expected rates for \(2, 0, 0\) cars"):
        pl.plan(x, opps, ey_rate=(np.zeros(1), None, None))
