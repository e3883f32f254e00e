"""Geometry of the overtaking planner: range (eq. (5)), homotopy regions, Bezier references."""

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from racepaper.planning.geometry import (
    PlannerParams,
    bezier_control_points,
    bezier_ey_at,
    bezier_point,
    bezier_reference,
    corridor_segments,
    corridor_traversable,
    curve_conflicts,
    homotopy_regions,
    in_overtaking_range,
    lane_change_reach,
    region_references,
    sweep_corridor,
)
from racepaper.planning.corridors import SLOW_LANE_CHANGE
from racepaper.track import Track

P = PlannerParams()
L_CAR, W_CAR = 0.4, 0.2  # VehicleParams.length, .width


@pytest.fixture(scope="module")
def track():
    return Track.from_name("l_shape")


# ------------------------------------------------------------------ overtaking range
def test_range_limits_exact_at_boundaries(track):
    s_ego, vx_ego, vx_opp = 5.0, 2.0, 1.0
    ahead = P.range_ahead_base + P.range_gamma * abs(vx_ego - vx_opp)  # 2.3 m
    eps = 1e-12
    s_opp = s_ego + np.array([ahead - eps, ahead + eps, -P.range_behind + eps, -P.range_behind - eps])
    got = in_overtaking_range(s_ego, vx_ego, s_opp, vx_opp, track, P)
    assert got.dtype == bool and got.shape == (4,)
    np.testing.assert_array_equal(got, [True, False, True, False])


def test_range_grows_with_speed_difference(track):
    s_ego = 3.0
    s_opp = s_ego + 2.5  # beyond 1.8 m, within 1.8 + 0.5 |dv| when |dv| >= 1.4 m/s
    vx_opp = np.array([3.0, 2.0, 1.6, 1.5, 4.5])  # |dv| = 0, 1, 1.4, 1.5, 1.5 (faster opponent too)
    got = in_overtaking_range(3.0, 3.0, np.full(5, s_opp), vx_opp, track, P)
    np.testing.assert_array_equal(got, [False, False, True, True, True])


def test_range_wraps_across_finish_line(track):
    L = track.lap_length
    # ego just before the line, opponent just after it: ds = +1.0, in range
    assert in_overtaking_range(L - 0.5, 1.0, [0.5], [1.0], track, P).tolist() == [True]
    # cumulative s of a later lap gives the same answer
    assert in_overtaking_range(3 * L - 0.5, 1.0, [2 * L + 0.5], [1.0], track, P).tolist() == [True]
    # opponent just before the line, ego after it: 1.0 m behind, out of range (behind <= 0.4)
    assert in_overtaking_range(0.5, 1.0, [L - 0.5], [1.0], track, P).tolist() == [False]
    # half a lap away is never in range
    assert in_overtaking_range(0.0, 1.0, [0.5 * L], [1.0], track, P).tolist() == [False]


# ------------------------------------------------------------------ homotopy regions
def test_regions_no_opponent():
    regs = homotopy_regions([], 1.0, 0.9, W_CAR)
    assert len(regs) == 1
    r = regs[0]
    assert (r.index, r.lo, r.hi, r.above, r.below, r.feasible_width) == (0, -0.9, 0.9, None, None, True)


def test_regions_two_opponents_top_to_bottom():
    # given bottom-first, opponent 0 at -0.3 and opponent 1 at +0.5: the top one is opponent 1
    regs = homotopy_regions([-0.3, 0.5], 1.0, 0.9, W_CAR)
    assert [r.index for r in regs] == [0, 1, 2]
    bounds = np.array([(r.lo, r.hi) for r in regs])
    np.testing.assert_allclose(bounds, [[0.6, 0.9], [-0.2, 0.4], [-0.9, -0.4]], atol=1e-12)
    assert [(r.above, r.below) for r in regs] == [(None, 1), (1, 0), (0, None)]
    assert [r.feasible_width for r in regs] == [True, True, True]


def test_regions_narrow_corridor_kept_and_flagged():
    regs = homotopy_regions([0.75, 0.0, -0.15], 1.0, 0.9, W_CAR)
    assert len(regs) == 4
    # top: [0.85, 0.9] (0.05 wide); between 0 and -0.15: [0.05, -0.05] (negative width)
    assert [r.feasible_width for r in regs] == [False, True, False, True]
    assert regs[2].hi < regs[2].lo



@pytest.mark.parametrize("seed", range(3))
def test_regions_order_and_bounds_as_numpy_computes_them(seed):
    """The regions in plain floats: the order of numpy's stable argsort of -e_y (ties kept in
    input order, NaN last) and the bounds of its array arithmetic, bit for bit."""
    rng = np.random.default_rng(seed)
    for _ in range(200):
        n = int(rng.integers(0, 6))
        ey = rng.choice([-0.4, 0.0, 0.1, 0.1, 0.35, np.nan], n) if rng.random() < 0.3 \
            else rng.uniform(-1.0, 1.0, n)
        regs = homotopy_regions(ey, 1.0, 0.8, W_CAR)
        order = np.argsort(-ey, kind="stable")
        his = np.concatenate(([0.8], ey[order] - 0.5 * W_CAR))
        los = np.concatenate((ey[order] + 0.5 * W_CAR, [-0.8]))
        assert [r.above for r in regs] == [None, *order.tolist()]
        assert [r.below for r in regs] == [*order.tolist(), None]
        assert np.array_equal([r.hi for r in regs], his, equal_nan=True)
        assert np.array_equal([r.lo for r in regs], los, equal_nan=True)
        assert [r.feasible_width for r in regs] == (his - los >= W_CAR).tolist()


def test_intersect_of_two_intervals_is_the_general_rule():
    """The shortcut for one interval on each side gives the general rule's answer (touching,
    disjoint, nested, infinite and degenerate intervals)."""
    from racepaper.planning import geometry as geo
    inf = float("inf")
    vals = [-inf, -1.0, -0.5, 0.0, 0.0, 0.3, 1.0, inf]
    pairs = [(a, b) for a in vals for b in vals if a <= b]
    for a in pairs:
        for b in pairs:
            general = geo._intersect([a], [b, b])     # b twice: the general rule, merged
            assert geo._intersect([a], [b]) == general, (a, b)


# ------------------------------------------------------------------ Bezier curve
CASE = dict(s0=2.0, ey0=-0.6, s_end=7.3, ey_end=0.25, ey_mid=0.7)


def test_bezier_endpoints_exact():
    s, ey = bezier_reference(**CASE, n=12)
    assert s.shape == ey.shape == (12,)
    assert (s[0], ey[0]) == (CASE["s0"], CASE["ey0"])
    assert (s[-1], ey[-1]) == (CASE["s_end"], CASE["ey_end"])
    ctrl = bezier_control_points(**CASE)
    np.testing.assert_allclose(ctrl[:, 0], [2.0, 2.0 + 5.3 / 3, 2.0 + 2 * 5.3 / 3, 7.3], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(ctrl[:, 1], [-0.6, 0.7, 0.7, 0.25])


def test_bezier_ey_at_inverts_parametric_curve():
    rng = np.random.default_rng(7)
    tau = rng.uniform(0.0, 1.0, 50)
    s, ey = bezier_point(tau, bezier_control_points(**CASE))
    np.testing.assert_allclose(bezier_ey_at(s, **CASE), ey, rtol=0, atol=1e-9)
    # array queries through bezier_reference, and the clamping beyond the ends
    s2, ey2 = bezier_reference(**CASE, n=s)
    np.testing.assert_allclose(ey2, ey, rtol=0, atol=1e-9)
    assert bezier_ey_at(np.array([CASE["s_end"] + 3.0]), **CASE)[0] == CASE["ey_end"]
    assert bezier_ey_at(np.array([CASE["s0"] - 1.0]), **CASE)[0] == CASE["ey0"]


def test_bezier_convex_hull_and_monotone_s():
    s, ey = bezier_reference(**CASE, n=2001)
    ctrl_ey = bezier_control_points(**CASE)[:, 1]
    assert ey.min() >= ctrl_ey.min() - 1e-12 and ey.max() <= ctrl_ey.max() + 1e-12
    assert np.all(np.diff(s) > 0)
    # the curve is not trivially flat: it rises well above both end points towards ey_mid
    assert ey.max() > max(CASE["ey0"], CASE["ey_end"]) + 0.2


def test_bezier_rejects_backward_curve():
    with pytest.raises(ValueError, match="s_end"):
        bezier_control_points(1.0, 0.0, 1.0, 0.0, 0.0)


# ------------------------------------------------------------------ region references
def test_region_references_control_points_and_samples(track):
    s_ego, ey_ego, vx_ego = 10.0, 0.0, 2.5
    opps = np.array([[11.0, 0.5, 1.0], [11.5, -0.3, 1.5]])
    refs = region_references(s_ego, ey_ego, vx_ego, opps, lambda s: 0.3, track, P, width=W_CAR)
    assert [r.region for r in refs] == [0, 1, 2]
    s_end = s_ego + P.bezier_dv_gain * 1.5 + P.bezier_base
    np.testing.assert_allclose([r.ey_mid for r in refs], [0.8, 0.1, -0.8], atol=1e-12)
    k = np.arange(1, 13)
    for r in refs:
        c = r.control_points
        assert c[0, 0] == s_ego and c[0, 1] == ey_ego
        assert abs(c[3, 0] - s_end) < 1e-12 and c[3, 1] == 0.3
        np.testing.assert_allclose(r.s, s_ego + vx_ego * 0.1 * k, atol=1e-12)
        np.testing.assert_allclose(r.ey, bezier_ey_at(r.s, s_ego, ey_ego, s_end, 0.3, r.ey_mid),
                                   atol=1e-12)
        # inner control points inside the region's corridor here
        assert r.lo <= c[1, 1] <= r.hi


def test_outer_references_near_the_racing_line_cleared_of_the_bounding_car(track):
    """``PlannerParams.edge_clearance`` (0.5 m): the top and bottom regions' inner control
    points take the time-optimal e_y halfway along the curve, moved to 0.5 m beside the
    bounding car when nearer, never beyond +-boundary_fraction * half_width (0.8 m); None
    (variant ``boundary_reference``) keeps the paper's +-0.8 m."""
    s_ego, ey_ego, vx_ego = 10.0, 0.0, 2.5
    s_end = s_ego + P.bezier_dv_gain * 1.0 + P.bezier_base
    s_half = 0.5 * (s_ego + s_end)
    seen = []

    def line(ey_half, ey_end=0.3):
        def f(s):
            seen.append(float(s))
            return ey_half if abs(s - s_half) < 1e-9 else ey_end
        return f

    opp = np.array([[11.0, 0.0, 1.5]])
    mids = lambda refs: [r.ey_mid for r in refs]   # noqa: E731
    # the racing line halfway at 0.1: the top reference 0.5 left of the car, the bottom 0.5 right
    got = region_references(s_ego, ey_ego, vx_ego, opp, line(0.1), track, P, width=W_CAR)
    np.testing.assert_allclose(mids(got), [0.5, -0.5], atol=1e-12)
    assert any(abs(s - s_half) < 1e-9 for s in seen)
    # the racing line 0.65 left: the top reference follows it, the bottom stays 0.5 right
    got = region_references(s_ego, ey_ego, vx_ego, opp, line(0.65), track, P, width=W_CAR)
    np.testing.assert_allclose(mids(got), [0.65, -0.5], atol=1e-12)
    # a car at 0.45 leaves 0.35 on its left: the top reference is capped at 0.8
    got = region_references(s_ego, ey_ego, vx_ego, opp + [0, 0.45, 0], line(0.1), track, P,
                            width=W_CAR)
    np.testing.assert_allclose(mids(got), [0.8, -0.05], atol=1e-12)
    # the middle region of two cars is unchanged: the midpoint of their e_y
    two = np.array([[11.0, 0.5, 1.0], [11.5, -0.3, 1.5]])
    got = region_references(s_ego, ey_ego, vx_ego, two, line(0.1), track, P, width=W_CAR)
    assert got[1].ey_mid == pytest.approx(0.1, abs=1e-12)
    # the paper's references at the edge
    paper = replace(P, edge_clearance=None)
    got = region_references(s_ego, ey_ego, vx_ego, opp, line(0.1), track, paper, width=W_CAR)
    np.testing.assert_allclose(mids(got), [0.8, -0.8], atol=1e-12)


def test_region_references_end_point_wraps(track):
    L = track.lap_length
    seen = []

    def f(s):
        seen.append(s)
        return 2.0  # clipped to ey_limit

    refs = region_references(L - 1.0, 0.0, 2.0, np.empty((0, 3)), f, track, P, width=W_CAR)
    assert len(refs) == 1 and len(seen) == 1
    assert 0.0 <= seen[0] < L and abs(seen[0] - (P.bezier_base - 1.0)) < 1e-9
    assert refs[0].control_points[3, 1] == P.ey_limit


# ------------------------------------------------------------------ corner case (paper Fig. 6)
def test_corner_case_control_points_clear_but_curve_conflicts(track):
    """The paper's Fig. 6, with its top reference at the edge (``edge_clearance=None``)."""
    s_ego, ey_ego, vx_ego = 5.0, -0.7, 3.0
    opp = np.array([[5.6, 0.1, 1.0]])  # just ahead, slower, to the ego's left
    assert in_overtaking_range(s_ego, vx_ego, opp[:, 0], opp[:, 2], track, P).all()
    paper = replace(P, edge_clearance=None)
    refs = region_references(s_ego, ey_ego, vx_ego, opp, lambda s: 0.5, track, paper,
                             width=W_CAR)
    top = refs[0]
    assert top.region == 0 and top.below == 0
    clearance = W_CAR + P.safety_margin
    # every control point clears the opponent laterally ...
    assert np.all(np.abs(top.control_points[:, 1] - opp[0, 1]) >= clearance)
    # ... but the curve crosses its lane while passing it
    steps = curve_conflicts(top, opp, L_CAR, W_CAR, P.safety_margin, track=track)
    assert steps.size > 0
    # at the step where the ego reaches the opponent's s (k = 3: 5.0 + 0.9 = 5.6 + 0.3) the curve
    # is closer than one car width to the opponent's centre line: the boxes overlap
    s_opp_k = opp[0, 0] + opp[0, 2] * top.t
    i = int(np.argmin(np.abs(top.s - s_opp_k)))
    assert top.k[i] == 3 and top.k[i] in steps
    assert abs(top.ey[i] - opp[0, 1]) < W_CAR
    # the conflict is only while passing: it has cleared the lane at the end of the horizon
    assert steps.max() < top.k[-1]


def test_curve_conflicts_none_when_already_on_the_side(track):
    opp = np.array([[5.6, 0.1, 1.0]])
    refs = region_references(5.0, 0.7, 3.0, opp, lambda s: 0.5, track, P, width=W_CAR)
    assert curve_conflicts(refs[0], opp, L_CAR, W_CAR, P.safety_margin, track=track).size == 0
    # the bottom region from the left side does cross the opponent
    assert curve_conflicts(refs[1], opp, L_CAR, W_CAR, P.safety_margin, track=track).size > 0
    assert curve_conflicts(refs[0], np.empty((0, 3)), L_CAR, W_CAR).size == 0


def test_curve_conflicts_footprint_limits():
    # hand-made reference: three steps at the opponent's e_y, the opponent at rest at s = 0
    ref = SimpleNamespace(k=np.array([1, 2, 3]), t=np.array([0.1, 0.2, 0.3]),
                          s=np.array([-0.56, 0.54, 0.0]), ey=np.array([0.0, 0.0, 0.34]))
    opp = np.array([[0.0, 0.0, 0.0]])
    # |ds| = 0.56 > l + margin = 0.55 (clear), 0.54 < 0.55 (hit), |dey| = 0.34 < d + margin (hit)
    np.testing.assert_array_equal(curve_conflicts(ref, opp, L_CAR, W_CAR, 0.15), [2, 3])
    np.testing.assert_array_equal(curve_conflicts(ref, opp, L_CAR, W_CAR, 0.13), [])


# the planner's separations: d + epsilon = 0.35 m across, l + epsilon = 0.55 m along s
_CORRIDOR = dict(sep=0.35, lon=0.55, ey_limit=0.8, min_width=0.1, lateral_accel=4.0,
                 horizon=2.5)


def test_corridor_between_cars_side_by_side_is_their_gap():
    # 0.6 m apart laterally: the centre would need 0.7 m (2 x 0.35)
    cars = [[3.0, 0.3, 0.5], [3.1, -0.3, 0.5]]
    assert not corridor_traversable(0.0, 3.0, cars, [-1, +1], **_CORRIDOR)
    # 0.85 m apart: 0.15 m left for the centre, above the 0.1 m minimum
    cars = [[3.0, 0.425, 0.5], [3.1, -0.425, 0.5]]
    assert corridor_traversable(0.0, 3.0, cars, [-1, +1], **_CORRIDOR)
    assert not corridor_traversable(0.0, 3.0, cars, [-1, +1],
                                    **{**_CORRIDOR, "min_width": 0.2})


def test_corridor_between_cars_far_apart_leaves_time_to_cross():
    """The pass of Table III case 971 on m_shape_icra2022: right of a car 3.2 m ahead, then
    left of one 8 m beyond it on the right (the two 0.41 m apart laterally: no gap side by
    side).  At 5 m/s there are 1.45 s between the two overlaps: 0.3 m across is easy."""
    cars = [[3.2, 0.05, 0.77], [11.1, -0.36, 0.5]]
    assert corridor_traversable(-0.39, 5.0, cars, [-1, +1], **_CORRIDOR)
    # a lane change of a T^2 / 4 with a tenth of the acceleration cannot make the 0.3 m
    assert not corridor_traversable(-0.39, 5.0, cars, [-1, +1],
                                    **{**_CORRIDOR, "lateral_accel": 0.4})
    # the other side of the first car: 0.79 m across in the 0.6 s before reaching it
    assert not corridor_traversable(-0.39, 5.0, cars, [+1, +1], **_CORRIDOR)
    # from e_y = +0.39 it can: 0.4 m is 1 cm away, and it stays above the second car
    assert corridor_traversable(0.39, 5.0, cars, [+1, +1], **_CORRIDOR)


def test_a_car_beyond_can_close_the_way_past_the_one_being_passed():
    """Table III case 964 on l_shape: left of a car 3.2 m ahead (e_y 0.14), a third car 1.5 m
    beyond it at e_y 0.59 leaves neither side (0.94 is past the 0.8 bound, 0.24 is 0.25 m
    across in the 0.15 s between the two overlaps); 6 m beyond it leaves time to cross."""
    near = [3.24, 0.14, 0.68]
    assert corridor_traversable(0.16, 2.63, [near], [+1], **_CORRIDOR)
    assert not corridor_traversable(0.16, 2.63, [near, [4.72, 0.59, 0.64]], [+1, 0],
                                    **_CORRIDOR)
    assert corridor_traversable(0.16, 2.63, [near, [9.0, 0.59, 0.64]], [+1, 0], **_CORRIDOR)
    # reached after the look-ahead (2.1 s), behind the ego, or faster than it: no constraint
    assert corridor_traversable(0.16, 2.63, [near, [4.72, 0.59, 0.64]], [+1, 0],
                                **{**_CORRIDOR, "horizon": 2.0})
    for far in ([-3.0, 0.59, 0.0], [4.72, 0.59, 3.0]):
        assert corridor_traversable(0.16, 2.63, [near, far], [+1, 0], **_CORRIDOR)
    with pytest.raises(ValueError, match="2 cars but 1 sides"):
        corridor_traversable(0.0, 2.0, [near, near], [1], **_CORRIDOR)


def test_a_car_moving_across_closes_the_gap_it_moves_into():
    """Two blockers side by side 0.85 m apart leave the ego 0.15 m between them; one moving
    towards the other at 0.25 m/s (a blocker closing on the ego's offset, development seed
    9, block cases 129 and 135) closes it before the ego, 1.3 s behind, is alongside; moving
    away it stays open, and so does it once the rate is kept only 0.1 s."""
    cars = [[4.0, 0.425, 0.5], [4.1, -0.425, 0.5]]
    assert corridor_traversable(0.0, 3.5, cars, [-1, +1], **_CORRIDOR)
    closing = dict(ey_rate=[0.0, 0.25], rate_horizon=1.0)
    assert not corridor_traversable(0.0, 3.5, cars, [-1, +1], **_CORRIDOR, **closing)
    assert corridor_traversable(0.0, 3.5, cars, [-1, +1], **_CORRIDOR,
                                ey_rate=[0.0, -0.25], rate_horizon=1.0)
    assert corridor_traversable(0.0, 3.5, cars, [-1, +1], **_CORRIDOR,
                                ey_rate=[0.0, 0.25], rate_horizon=0.1)
    # the other side of the moving car opens as it leaves the edge: below it is free
    assert corridor_traversable(-0.6, 3.5, cars, [-1, -1], **_CORRIDOR, **closing)
    with pytest.raises(ValueError, match="2 cars but 1 lateral rates"):
        corridor_traversable(0.0, 3.5, cars, [-1, +1], **_CORRIDOR, ey_rate=[0.1])


def _random_sweeps(seed: int, n: int):
    """``n`` random corridor checks: 1-3 cars 0.5-6 m ahead at -0.8..0.8 m, random sides,
    the ego at 2-5 m/s from -0.8..0.8 m (the sweep's arguments but the least width and the
    lane change)."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        k = int(rng.integers(1, 4))
        cars = np.column_stack([rng.uniform(0.5, 6.0, k), rng.uniform(-0.8, 0.8, k),
                                rng.uniform(0.0, 1.6, k)])
        vx = float(rng.uniform(2.0, 5.0))
        segments = corridor_segments(vx, cars, lon=0.55, horizon=2.5)
        yield dict(ey0=float(rng.uniform(-0.8, 0.8)), segments=segments,
                   ey=cars[:, 1].tolist(), sides=rng.choice([-1, 0, 1], k).tolist(),
                   sep=0.35, ey_limit=0.8)


def test_a_slower_lane_change_never_opens_a_corridor_the_faster_one_closes():
    """The witness of ``lane_change_6`` sweeps again at 6 m/s^2 only the corridors open at
    9: a slower lane change reaches a subset of the offsets, so a corridor closed at 9 is
    closed at 6 (checked on random corridors; and some open at 9 close at 6)."""
    closes = 0
    rates = np.random.default_rng(2).uniform(-3.0, 3.0, 3000)
    for j, kw in enumerate(_random_sweeps(1, 3000)):
        rate = float(rates[j]) if j % 2 else 0.0        # half of them from the ego's rate
        fast = sweep_corridor(**kw, min_width=0.15, lateral_accel=9.0, ey0_rate=rate)
        slow = sweep_corridor(**kw, min_width=0.15, lateral_accel=SLOW_LANE_CHANGE,
                              ey0_rate=rate)
        assert fast or not slow, kw
        closes += fast and not slow
    assert closes > 0


def _bang_bang_reach(rate, accel, T, n=4000):
    """The furthest up a lateral motion from ``rate`` gets at rest at ``T``, by brute force:
    +accel then -accel switched at each of the n steps (integrated exactly on the steps),
    those that end within one step's speed of rest."""
    dt = T / n
    best = -np.inf
    t = np.arange(n) * dt
    for k in range(n + 1):
        acc = np.where(t < k * dt, accel, -accel)
        v = rate + np.concatenate([[0.0], np.cumsum(acc) * dt])
        if abs(v[-1]) <= accel * dt:
            best = max(best, float(np.sum(0.5 * (v[1:] + v[:-1])) * dt))
    return best


@pytest.mark.parametrize("rate", [-1.5, -0.4, 0.0, 0.7, 2.0])
def test_lane_change_reach_is_the_bang_bang_lane_change_from_the_ego_rate(rate):
    """At rest it is the sweep's ``a T^2 / 4`` either way; from a rate it is the one-switch
    bang-bang motion that ends at rest (brute force over the switch, within 2 mm), shifted
    the way the ego already moves; a faster lane change reaches further either way."""
    a, T = 9.0, 0.6
    down, up = lane_change_reach(rate, a, T)
    assert up == pytest.approx(_bang_bang_reach(rate, a, T), abs=2e-3)
    assert down == pytest.approx(_bang_bang_reach(-rate, a, T), abs=2e-3)
    if rate == 0.0:
        assert down == up == pytest.approx(0.25 * a * T * T, rel=1e-12)
    else:
        assert (up > 0.25 * a * T * T) == (rate > 0) and (down > 0.25 * a * T * T) == (rate < 0)
    for faster in (9.5, 12.0):
        d2, u2 = lane_change_reach(rate, faster, T)
        assert d2 >= down and u2 >= up
    # a motion too fast to stop in T: as far on as from a T, and braking all the way back
    assert lane_change_reach(10.0, a, T)[1] == pytest.approx(0.5 * a * T * T, rel=1e-12)
    assert lane_change_reach(10.0, a, T)[0] == pytest.approx(0.5 * a * T * T - 10.0 * T)
    assert lane_change_reach(-10.0, a, T) == lane_change_reach(10.0, a, T)[::-1]
    assert lane_change_reach(rate, a, 0.0) == (0.0, 0.0)


def test_the_ego_moving_into_a_corridor_opens_it_and_moving_away_closes_it():
    """The S-bend of l_shape (development seed 8, hard case 105, t = 1.9 s): the ego at
    e_y = -0.64 m, 2.85 m/s, a car 1.53 m ahead at e_y = +0.10 and 1.21 m/s; passing it on the
    left needs e_y >= 0.45 when the two overlap, 0.6 s from now.  From rest a 9 m/s^2 lane
    change reaches 0.81 m of the 1.09 m: closed.  Moving left at 1.2 m/s it reaches 1.13 m:
    open.  Moving right at 1.2 m/s it cannot: closed; and the right-hand pass stays open."""
    cars = np.array([[1.53, 0.10, 1.21]])
    segments = corridor_segments(2.85, cars, lon=0.55, horizon=2.5)
    kw = dict(ey0=-0.64, segments=segments, ey=[0.10], sep=0.35, ey_limit=0.8,
              min_width=0.12, lateral_accel=9.0)
    assert not sweep_corridor(**kw, sides=[1])
    assert sweep_corridor(**kw, sides=[1], ey0_rate=1.2)
    assert not sweep_corridor(**kw, sides=[1], ey0_rate=-1.2)
    for rate in (0.0, 1.2, -1.2):
        assert sweep_corridor(**kw, sides=[-1], ey0_rate=rate)


def test_the_time_line_from_given_overlap_windows_is_the_same():
    """``corridor_segments(windows=)`` (judge_corridors passes the windows it also reads for
    the late cars) equals the time line computed from the cars, and the windows of the
    first rows are those of the cars alone."""
    from racepaper.planning.geometry import overlap_windows
    rng = np.random.default_rng(5)
    for _ in range(300):
        k = int(rng.integers(1, 5))
        cars = np.column_stack([rng.uniform(-0.6, 6.0, k), rng.uniform(-0.8, 0.8, k),
                                rng.uniform(0.0, 5.0, k)])
        vx = float(rng.uniform(0.0, 5.0))
        w = overlap_windows(vx, cars, lon=0.55, horizon=2.5)
        assert w[:2] == overlap_windows(vx, cars[:2], lon=0.55, horizon=2.5)
        assert corridor_segments(vx, cars, lon=0.55, horizon=2.5, windows=w) == \
            corridor_segments(vx, cars, lon=0.55, horizon=2.5)
