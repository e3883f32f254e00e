"""One definition of passing on the lap circle (racepaper.passing), and the physical bound."""

import numpy as np
import pandas as pd
import pytest

from racepaper.passing import (OvertakeMonitor, UnobstructedEgo, bound_outcome, gap,
                               overtakes, window)
from racepaper.sim import Opponent
from racepaper.track import Track

LEN = 0.4
DT = 0.1


@pytest.fixture(scope="module")
def l_shape():
    return Track.from_name("l_shape")


def _race(track, v_ego, opponents, t_end, s_ego0=0.0):
    """An ego at constant speed (cumulative s), the opponents at theirs: arrays for overtakes."""
    t = np.arange(int(round(t_end / DT)) + 1) * DT
    s_e = s_ego0 + v_ego * t if np.ndim(v_ego) == 0 else s_ego0 + np.cumsum(np.r_[0, v_ego[:-1]]) * DT
    vx_e = np.broadcast_to(np.asarray(v_ego, dtype=float), t.shape)
    s_o = np.stack([o.s_at(t) for o in opponents], axis=1)
    return t, s_e, vx_e, s_o, [o.vx for o in opponents]


def test_an_opponent_drawn_more_than_a_lap_ahead_is_passed_where_it_physically_is(l_shape):
    """Table II on l_shape: s0 = 25 m is 5.77 m ahead; cumulative s would need a lap more."""
    L = l_shape.lap_length
    opp = Opponent(25.0, 0.3, 0.3)
    t, s_e, vx, s_o, v_o = _race(l_shape, 3.0, [opp], 20.0)
    (r,) = overtakes(t, s_e, vx, s_o, v_o, l_shape, LEN)
    # the ego's rear passes the opponent's front when 3 t > 25 - L + 0.3 t + 0.4
    t_pass = (25.0 - L + LEN) / (3.0 - 0.3)
    assert r.end == pytest.approx(np.ceil(t_pass / DT + 1e-9) * DT, abs=1e-9)
    assert r.end < 3.0 < (25.0 + LEN) / 2.7                 # not the lapping pass (9.4 s)
    # it starts when the opponent enters the range: ahead by 1.8 + 0.5 |dv| = 3.15 m
    t_in = (25.0 - L - 3.15) / 2.7
    assert r.start == pytest.approx(np.ceil(t_in / DT - 1e-9) * DT, abs=1e-9)
    assert r.time == pytest.approx(r.end - r.start) and r.passed


def test_the_gap_is_followed_continuously_after_the_start(l_shape):
    """A stopped ego: the opponent drives away beyond half a lap (the circle gap jumps from
    -L/2 to +L/2), and it is not mistaken for one left behind."""
    L = l_shape.lap_length
    opp = Opponent(1.0, 0.0, 1.5)
    t, s_e, vx, s_o, v_o = _race(l_shape, 0.0, [opp], 12.0)
    g = gap(l_shape, s_e, s_o[:, 0])
    assert g.max() > LEN                                  # the wrapped gap does turn positive
    (r,) = overtakes(t, s_e, vx, s_o, v_o, l_shape, LEN)
    assert r.start == 0.0 and np.isnan(r.end) and not r.passed
    k0, k1, followed = window(np.r_[True, np.zeros(len(t) - 1, bool)], g, LEN, L)
    assert (k0, k1) == (0, None) and followed[-1] == pytest.approx(-(1.0 + 1.5 * 12.0))


def test_still_behind_at_the_finish_line(l_shape):
    """Passed early, then the ego pulls away by more than half a lap: still overtaken at the
    finish line; passed and then passed back: not overtaken."""
    L = l_shape.lap_length
    opp = Opponent(3.0, 0.0, 0.2)
    t, s_e, vx, s_o, v_o = _race(l_shape, 3.0, [opp], 8.0)
    finish = int(np.argmax(s_e >= L))
    (r,) = overtakes(t, s_e, vx, s_o, v_o, l_shape, LEN, finish=finish)
    assert gap(l_shape, s_e[finish], s_o[finish, 0]) < 0     # the shortest way says "ahead"
    assert r.passed                                         # but it was left behind
    # the ego passes, stops, and goes on at the opponent's speed: passed back before the line
    opp = Opponent(3.0, 0.0, 1.0)
    v = np.r_[np.full(30, 3.0), np.zeros(50), np.full(120, 1.0)]
    t, s_e, vx, s_o, v_o = _race(l_shape, v, [opp], (len(v) - 1) * DT)
    finish = int(np.argmax(s_e >= L))
    (r,) = overtakes(t, s_e, vx, s_o, v_o, l_shape, LEN, finish=finish)
    assert np.isfinite(r.end) and r.end < 3.0 and not r.passed


def test_the_monitor_applies_the_same_definition_step_by_step(l_shape):
    opps = [Opponent(25.0, 0.3, 0.3), Opponent(6.0, -0.3, 1.0)]
    t, s_e, vx, s_o, v_o = _race(l_shape, 3.0, opps, 20.0)
    res = overtakes(t, s_e, vx, s_o, v_o, l_shape, LEN)
    mon = OvertakeMonitor(opps, l_shape, LEN)
    done_at = next(tk for tk, s in zip(t, s_e) if mon.update(tk, [3.0, 0, 0, 0, s, 0]))
    assert done_at == pytest.approx(max(r.end for r in res))


def test_the_physical_bound_is_the_unobstructed_minimum_time_lap(l_shape):
    """A synthetic OCP lap at 4 m/s: the bound passes a slow opponent by the line, not one it
    cannot reach, and times Table II's pass like overtakes() does."""
    L = l_shape.lap_length
    s = np.linspace(0.0, L, 200)
    ocp = pd.DataFrame({"s": s, "t": s / 4.0, "vx": 4.0})
    ego = UnobstructedEgo(ocp, L)
    assert ego.lap_time == pytest.approx(L / 4.0)
    assert ego.s_at(ego.lap_time + 1.0) == pytest.approx(L + 4.0)
    slow, fast = Opponent(10.0, 0.5, 0.5), Opponent(10.0, -0.5, 3.0)
    assert bound_outcome(ego, [slow], l_shape, LEN)["success"]
    assert not bound_outcome(ego, [fast], l_shape, LEN)["success"]
    assert not bound_outcome(ego, [slow, fast], l_shape, LEN)["success"]
    b = bound_outcome(ego, [Opponent(25.0, 0.0, 1.0)], l_shape, LEN, stop="overtake", t_max=30)
    t, s_e, vx, s_o, v_o = _race(l_shape, 4.0, [Opponent(25.0, 0.0, 1.0)], 30.0)
    (r,) = overtakes(t, s_e, vx, s_o, v_o, l_shape, LEN)
    assert b["success"] and b["overtake_time_0"] == pytest.approx(r.time, abs=1e-9)
    with pytest.raises(ValueError, match="stop"):
        bound_outcome(ego, [slow], l_shape, LEN, stop="forever")
    with pytest.raises(ValueError, match="t must increase"):
        UnobstructedEgo(ocp.iloc[::-1], L)
