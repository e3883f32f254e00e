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


def _progress_reference(look, t0, s, ey, v, cars, sides, lon, sep):
    """The rollout of :meth:`Lookahead.progress` written with the builtins ``min``/``max``
    (its form before they were written out): the reference its values must equal bit for
    bit."""
    import math
    dt, rate, lim = look.dt, look.rate * look.dt, look.ey_limit
    eyT, vT, kap, cos, at = look._ey, look._v, look._kap, look._cos, look._at
    L, inv, last = look.L, 1.0 / 0.02, look._n - 1
    cars = [(float(c[0]), float(c[1]), float(c[2])) for c in cars]
    t = float(t0)
    s, ey, v = float(s), float(ey), float(v)
    while t < look.horizon - 1e-9:
        t += dt
        i0 = min(int((s % L) * inv), last)
        k0 = kap[i0]
        f = (1.0 - k0 * ey) / (1.0 - k0 * eyT[i0])
        v_new = min(v + look.a_max * dt, vT[i0] * math.sqrt(min(max(f, 0.25), 4.0)))
        s_new = s + dt * v_new * cos[i0] / max(1.0 - k0 * ey, 0.2)
        lo, hi = -lim, lim
        blocked = None
        for j, (sj, eyj, vj) in enumerate(cars):
            gap = sj + vj * t - s_new
            alongside = abs(gap) < lon
            if not alongside:
                closing = v_new - vj
                if gap < 0.0 or closing <= 0.0:
                    continue
                t_in = (gap - lon) / closing
                if t_in > 2.0 * lim / look.rate:
                    continue
            if sides[j] == 0:
                tgt = eyT[at(s_new + gap)]
                up, dn = eyj + sep <= lim, eyj - sep >= -lim
                sides[j] = 1 if up and (not dn or abs(max(tgt, eyj + sep) - ey)
                                        <= abs(min(tgt, eyj - sep) - ey)) else -1
            b_lo, b_hi = (eyj + sep, lim) if sides[j] > 0 else (-lim, eyj - sep)
            room = b_lo <= b_hi
            away = max(b_lo - ey, ey - b_hi, 0.0) if room else math.inf
            if alongside and gap > 0.0 and away > rate + 1e-12:
                if blocked is None or gap < blocked[2]:
                    blocked = (s_new + gap - lon, vj, gap)
                continue
            if not room or (not alongside and away < look.rate * (t_in - 2.0 * dt)):
                continue
            lo, hi = max(lo, b_lo), min(hi, b_hi)
        if blocked is not None:
            s_new = max(min(s_new, blocked[0]), s)
            v_new = min(v_new, blocked[1])
        target = eyT[min(int((s_new % L) * inv), last)]
        if lo <= hi:
            target = min(max(target, lo), hi)
        ey += min(max(target - ey, -rate), rate)
        s, v = s_new, v_new
    return s


@pytest.mark.parametrize("seed", range(4))
def test_the_rollout_equals_its_builtin_min_max_form_bit_for_bit(track, to, look, seed):
    """400 random rollouts (1-4 cars anywhere near, every side, offsets to the edges and
    beyond, speeds 0-6 m/s, the lap's wrap crossed): the same ``s`` and the same sides
    decided as the reference written with ``min``/``max``."""
    rng = np.random.default_rng(seed)
    for _ in range(100):
        s0 = rng.uniform(0.0, 2.0 * track.lap_length)
        n = int(rng.integers(1, 5))
        cars = np.column_stack([s0 + rng.uniform(-1.0, 6.0, n), rng.uniform(-1.0, 1.0, n),
                                rng.uniform(0.0, 6.0, n)])
        sides = [int(v) for v in rng.integers(-1, 2, n)]
        ey0, v0 = float(rng.uniform(-0.9, 0.9)), float(rng.uniform(0.0, 6.0))
        got_sides, want_sides = list(sides), list(sides)
        got = look.progress(1.2, s0, ey0, v0, cars, got_sides, LON, SEP)
        want = _progress_reference(look, 1.2, s0, ey0, v0, cars, want_sides, LON, SEP)
        assert got == want and got_sides == want_sides


def test_the_lap_columns_are_the_stored_lap_on_any_lap(track, data, to):
    """``columns_at`` (behind ``vx_at``, ``ey_at``, ``epsi_at`` and ``state_at``): at the
    stored lap's own samples it returns their states, the same a lap before and after, and
    between two samples a value between theirs."""
    lap = data.time_optimal.sort_values("s")
    s = lap["s"].to_numpy()
    names = ("vx", "ey", "epsi")
    for shift in (0.0, track.lap_length, -track.lap_length):
        got = to.columns_at(s + shift, names)
        for name, g in zip(names, got):
            np.testing.assert_allclose(g, lap[name].to_numpy(), rtol=0, atol=1e-12)
    mid = to.columns_at(0.5 * (s[:-1] + s[1:]), names)
    for name, g in zip(names, mid):
        v = lap[name].to_numpy()
        assert np.all(g >= np.minimum(v[:-1], v[1:]) - 1e-12)
        assert np.all(g <= np.maximum(v[:-1], v[1:]) + 1e-12)
