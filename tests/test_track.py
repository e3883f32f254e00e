"""Tests of racepaper.track: layouts, Frenet <-> global conversions, wrapping and errors."""

from __future__ import annotations

import cmath
import math

import numpy as np
import pytest

from racepaper.track import TRACK_NAMES, Track, make_track

# The layouts as written in the brief / design document: (length [m], turning angle [deg]),
# None = straight. Kept independent of the module's own table on purpose.
LAYOUTS_DEG: dict[str, list[tuple[float, float | None]]] = {
    "l_shape": [(1.0, None), (4.5, 180.0), (2.25, -90.0), (4.5, 180.0), (2.8648, None), (2.25, 90.0)],
    "m_shape": [
        (3.0, None), (2.3562, 90.0), (2.5, None), (9.1630, 150.0), (2.0, None),
        (3.1416, -120.0), (2.0, None), (9.1630, 150.0), (2.5, None), (2.3562, 90.0),
    ],
    "goggle": [
        (1.8, None), (2.4, -90.0), (0.6, None), (2.4, -90.0), (1.2, 18.0),
        (1.8, -36.0), (1.2, 18.0), (2.4, -90.0), (0.6, None), (2.4, -90.0),
    ],
    "ellipse": [
        (3.0, None), (2.3562, -90.0), (2.0, None), (2.3562, -90.0),
        (6.0, None), (2.3562, -90.0), (2.0, None), (2.3562, -90.0),
    ],
    # m_shape as when the paper was written: the first straight 7.0 m (racepaper.track_layouts)
    "m_shape_icra2022": [
        (7.0, None), (2.3562, 90.0), (2.5, None), (9.1630, 150.0), (2.0, None),
        (3.1416, -120.0), (2.0, None), (9.1630, 150.0), (2.5, None), (2.3562, 90.0),
    ],
}
DOC_LAP_2DP = {"l_shape": 19.23, "m_shape": 49.84, "goggle": 19.13, "ellipse": 25.42,
               "m_shape_icra2022": 49.84}
BRIEF_LAP_4DP = {"l_shape": 19.2296, "m_shape": 49.8403, "goggle": 19.1313, "ellipse": 25.4248,
                 "m_shape_icra2022": 49.8403}


def _chain_end(layout: list[tuple[float, float | None]]) -> tuple[complex, float]:
    """End point (complex X + iY) and heading of a layout, by exact chords (independent code)."""
    z, th = 0j, 0.0
    for length, deg in layout:
        if deg is None:
            z += length * cmath.exp(1j * th)
        else:
            phi = math.radians(deg)
            # chord of an arc = L * sin(phi/2) / (phi/2), along the mean heading th + phi/2
            z += length * np.sinc(phi / (2 * math.pi)) * cmath.exp(1j * (th + phi / 2))
            th += phi
    return z, th


def _expected_lap(name: str) -> float:
    z, _ = _chain_end(LAYOUTS_DEG[name])
    return sum(length for length, _ in LAYOUTS_DEG[name]) - z.real


@pytest.fixture(scope="module")
def tracks() -> dict[str, Track]:
    return {name: Track.from_name(name) for name in TRACK_NAMES}


def _mid_segments(track: Track) -> np.ndarray:
    lengths = np.array([length for length, _ in track.segments])
    return track.s_start + 0.5 * lengths


# ---------------------------------------------------------------------------------------- layouts
@pytest.mark.parametrize("name", TRACK_NAMES)
def test_lap_length(tracks: dict[str, Track], name: str) -> None:
    track = tracks[name]
    expected = _expected_lap(name)
    assert abs(track.lap_length - expected) < 1e-9
    assert abs(track.lap_length - DOC_LAP_2DP[name]) < 5e-3
    assert abs(track.lap_length - BRIEF_LAP_4DP[name]) < 1e-3
    # the closing straight is the only added segment and has length -X_end
    z, th = _chain_end(LAYOUTS_DEG[name])
    assert len(track.segments) == len(LAYOUTS_DEG[name]) + 1
    assert track.segments[-1][1] == 0.0
    assert abs(track.segments[-1][0] - (-z.real)) < 1e-9
    assert abs(th / (2 * math.pi) - round(th / (2 * math.pi))) < 1e-9
    assert abs(track.s_start[-1] + track.segments[-1][0] - track.lap_length) < 1e-12


def test_m_shape_icra2022_is_m_shape_with_the_line_4_m_further(tracks) -> None:
    """The same loop with the line 4 m further along: the point of m_shape_icra2022 at s is
    the point of m_shape at s - 4 m, its frame shifted by 4 m along the first straight."""
    old, new = tracks["m_shape"], tracks["m_shape_icra2022"]
    assert new.segments[-1][0] == pytest.approx(7.6603, abs=1e-4)
    assert old.segments[-1][0] == pytest.approx(11.6603, abs=1e-4)
    assert new.lap_length == pytest.approx(old.lap_length, abs=1e-9)
    s = np.linspace(0.0, new.lap_length, 97)
    Xn, Yn, psin = new.to_global(s, 0.3)
    Xo, Yo, psio = old.to_global(s - 4.0, 0.3)
    np.testing.assert_allclose(Xn, Xo + 4.0, atol=1e-6)
    np.testing.assert_allclose(Yn, Yo, atol=1e-6)
    np.testing.assert_allclose(np.cos(psin - psio), 1.0, atol=1e-9)


def test_l_shape_end_point_offset() -> None:
    # The brief: Y_end is about -1.1e-5 m, hence close_tol = 1e-3; a tight tolerance must fail.
    z, _ = _chain_end(LAYOUTS_DEG["l_shape"])
    assert abs(z.imag - (-1.1024e-5)) < 1e-8
    with pytest.raises(ValueError, match="close"):
        Track(Track.from_name("l_shape").segments[:-1], close_tol=1e-6)


@pytest.mark.parametrize("name", TRACK_NAMES)
def test_segments_and_radii(tracks: dict[str, Track], name: str) -> None:
    track = tracks[name]
    for (length, deg), (L, R), kappa in zip(LAYOUTS_DEG[name], track.segments, track.curvatures):
        assert L == length
        if deg is None:
            assert R == 0.0 and kappa == 0.0
        else:
            assert R == pytest.approx(length / math.radians(deg), rel=1e-12)
            assert kappa == pytest.approx(math.radians(deg) / length, rel=1e-12)
            assert abs(R) > track.half_width
    lengths = np.array([L for L, _ in track.segments])
    np.testing.assert_allclose(track.s_start, np.concatenate(([0.0], np.cumsum(lengths)[:-1])), atol=1e-12)
    assert track.s_start.shape == (len(track.segments),)
    assert track.name == name and track.half_width == 1.0


# ------------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("seed, name", list(enumerate(TRACK_NAMES)))
def test_round_trips(tracks: dict[str, Track], seed: int, name: str) -> None:
    track = tracks[name]
    rng = np.random.default_rng(1000 + seed)
    hw = track.half_width
    s = rng.uniform(0.0, track.lap_length, 2000)
    ey = rng.uniform(-0.95 * hw, 0.95 * hw, 2000)

    X, Y, psi = track.to_global(s, ey)
    s2, ey2 = track.to_frenet(X, Y)
    assert s2.shape == (2000,) and ey2.shape == (2000,)
    assert np.all((s2 >= 0.0) & (s2 < track.lap_length))
    X2, Y2, _ = track.to_global(s2, ey2)
    assert np.max(np.hypot(X2 - X, Y2 - Y)) < 1e-6

    ds = np.abs(track.signed_ds(s2, s))
    dey = np.abs(ey2 - ey)
    tol = np.full(s.shape, 1e-6)
    if name == "l_shape":
        # The closing straight is tilted by ~5.9e-6 rad to close the rounded layout exactly, so near
        # its two ends the inner side has two valid feet up to hw * 5.9e-6 apart (genuinely ambiguous).
        s_close = track.s_start[-1]
        near = (np.abs(track.signed_ds(s, s_close)) < 1e-5) | (np.abs(track.signed_ds(s, 0.0)) < 1e-5)
        tol[near] = 1e-5
    assert np.all(ds < tol)
    assert np.all(dey < tol)


def test_right_turn_sign_and_outside_points(tracks: dict[str, Track]) -> None:
    track = tracks["ellipse"]  # all turns are to the right
    i = 1
    L, R = track.segments[i]
    assert R < 0
    s_mid = track.s_start[i] + 0.5 * L
    x0, y0, _ = track.to_global(s_mid, 0.0)
    xl, yl, _ = track.to_global(s_mid, 0.5)  # left of a right turn = outside
    # the arc centre is |R| from the centre-line point; the left point is |R| + 0.5 from it
    X, Y, _ = track.to_global(s_mid + np.array([-0.3, 0.0, 0.3]), 0.0)
    # circumcentre of three centre-line points of the arc
    ax, ay, bx, by, cx, cy = X[0], Y[0], X[1], Y[1], X[2], Y[2]
    d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    ux = ((ax**2 + ay**2) * (by - cy) + (bx**2 + by**2) * (cy - ay) + (cx**2 + cy**2) * (ay - by)) / d
    uy = ((ax**2 + ay**2) * (cx - bx) + (bx**2 + by**2) * (ax - cx) + (cx**2 + cy**2) * (bx - ax)) / d
    assert math.hypot(x0 - ux, y0 - uy) == pytest.approx(abs(R), abs=1e-9)
    assert math.hypot(xl - ux, yl - uy) == pytest.approx(abs(R) + 0.5, abs=1e-9)
    s_b, ey_b = track.to_frenet(xl, yl)
    assert isinstance(s_b, float) and isinstance(ey_b, float)
    assert s_b == pytest.approx(s_mid, abs=1e-9) and ey_b == pytest.approx(0.5, abs=1e-9)

    # points far off the track map to the nearest centre-line point (brute force comparison)
    rng = np.random.default_rng(7)
    for name, tr in tracks.items():
        P = rng.uniform(-15.0, 15.0, size=(200, 2))
        s_p, ey_p = tr.to_frenet(P[:, 0], P[:, 1])
        Xc, Yc, _ = tr.to_global(s_p, 0.0)
        d_proj = np.hypot(P[:, 0] - Xc, P[:, 1] - Yc)
        Xd, Yd = tr.centerline(20001)
        d_dense = np.min(np.hypot(P[:, 0, None] - Xd[None], P[:, 1, None] - Yd[None]), axis=1)
        spacing = tr.lap_length / 20000
        assert np.all(d_proj <= d_dense + 1e-12), name
        assert np.all(d_proj >= d_dense - spacing), name
        # on the track the offset is the distance to the nearest point
        inside = d_proj < tr.half_width
        np.testing.assert_allclose(np.abs(ey_p[inside]), d_proj[inside], atol=1e-9)


# ------------------------------------------------------------------------ curvature / heading
def test_curvature_mid_segment_and_wrap(tracks: dict[str, Track]) -> None:
    track = tracks["l_shape"]
    s_mid = _mid_segments(track)
    expected = np.array([0.0 if R == 0.0 else 1.0 / R for _, R in track.segments])
    kap = track.curvature(s_mid)
    np.testing.assert_allclose(kap, expected, rtol=1e-12, atol=0.0)
    # independent values: angle / length from the layout table
    for k, (length, deg) in zip(kap, LAYOUTS_DEG["l_shape"]):
        assert k == pytest.approx(0.0 if deg is None else math.radians(deg) / length, rel=1e-12, abs=1e-15)
    assert isinstance(track.curvature(float(s_mid[1])), float)
    assert track.curvature(float(s_mid[1])) == pytest.approx(math.pi / 4.5, rel=1e-12)

    rng = np.random.default_rng(3)
    s = rng.uniform(0.0, track.lap_length, 1000)
    bounds = np.concatenate((track.s_start, [track.lap_length]))
    s = s[np.min(np.abs(s[:, None] - bounds[None]), axis=1) > 1e-9]
    L = track.lap_length
    np.testing.assert_array_equal(track.curvature(s + 3 * L), track.curvature(s))
    np.testing.assert_array_equal(track.curvature(s - 2 * L), track.curvature(s))
    np.testing.assert_array_equal(track.segment_index(s + 5 * L), track.segment_index(s))
    np.testing.assert_allclose(track.wrap(s + 3 * L), s, atol=1e-12)
    np.testing.assert_allclose(track.wrap(s - 7 * L), s, atol=1e-12)
    assert 0.0 <= track.wrap(-1e-17) < L  # np.mod alone would give L here
    assert track.segment_index(0.0) == 0
    assert track.segment_index(L - 1e-9) == len(track.segments) - 1
    assert track.segment_index(L) == 0


@pytest.mark.parametrize("name", TRACK_NAMES)
def test_centerline_closed(tracks: dict[str, Track], name: str) -> None:
    track = tracks[name]
    X, Y = track.centerline(400)
    assert X.shape == (400,) and Y.shape == (400,)
    assert math.hypot(X[-1] - X[0], Y[-1] - Y[0]) < 1e-9
    assert abs(X[0]) < 1e-15 and abs(Y[0]) < 1e-15
    # the unwrapped end of the last segment is the start point
    xe, ye, _ = track.to_global(track.lap_length - 1e-10, 0.0)
    assert math.hypot(xe, ye) < 1e-9
    assert track.closure_gap < 1e-9
    # uniform sampling in s: chords never exceed the arc-length step and are close to it
    step = track.lap_length / 399
    chords = np.hypot(np.diff(X), np.diff(Y))
    assert np.all(chords <= step + 1e-12)
    assert np.all(chords >= step * (1 - step**2 / 24 * max(np.abs(track.curvatures)) ** 2) - 1e-12)
    # heading at the lap end is a multiple of 2 pi (l_shape: up to the tilt of its closing straight)
    psi_end = track.heading(track.lap_length - 1e-9)
    rem = psi_end - 2 * math.pi * round(psi_end / (2 * math.pi))
    z, _ = _chain_end(LAYOUTS_DEG[name])
    assert abs(rem - math.atan2(-z.imag, -z.real)) < 1e-9
    assert abs(rem) < (1e-5 if name == "l_shape" else 1e-12)
    assert abs(psi_end) > 6.0  # total turning of one lap, +-2 pi
    # boundaries are the centre line offset by +-half_width along the left normal
    (xl, yl), (xr, yr) = track.boundaries(400)
    np.testing.assert_allclose(np.hypot(xl - X, yl - Y), track.half_width, atol=1e-12)
    np.testing.assert_allclose(np.hypot(xr - X, yr - Y), track.half_width, atol=1e-12)
    _, ey_l = track.to_frenet(xl, yl)
    _, ey_r = track.to_frenet(xr, yr)
    np.testing.assert_allclose(ey_l, track.half_width, atol=1e-9)
    np.testing.assert_allclose(ey_r, -track.half_width, atol=1e-9)


@pytest.mark.parametrize("name", TRACK_NAMES)
def test_heading_derivative(tracks: dict[str, Track], name: str) -> None:
    track = tracks[name]
    s_mid = _mid_segments(track)
    h = 1e-4
    fd = (track.heading(s_mid + h) - track.heading(s_mid - h)) / (2 * h)
    np.testing.assert_allclose(fd, track.curvature(s_mid), rtol=1e-6, atol=1e-9)
    # the position derivative is the unit tangent of the returned heading
    X1, Y1, _ = track.to_global(s_mid + h, 0.0)
    X0, Y0, psi = track.to_global(s_mid - h, 0.0)
    _, _, psi_m = track.to_global(s_mid, 0.0)
    np.testing.assert_allclose((X1 - X0) / (2 * h), np.cos(psi_m), atol=1e-6)
    np.testing.assert_allclose((Y1 - Y0) / (2 * h), np.sin(psi_m), atol=1e-6)
    np.testing.assert_allclose(psi_m, track.heading(s_mid), atol=1e-15)
    # continuity of position and heading at the joins (l_shape: tilt of its closing straight)
    joins = track.s_start[1:]
    xa, ya, pa = track.to_global(joins - 1e-9, 0.0)
    xb, yb, pb = track.to_global(joins + 1e-9, 0.0)
    assert np.max(np.hypot(xb - xa, yb - ya)) < 1e-8
    assert np.max(np.abs(pb - pa)) < (1e-5 if name == "l_shape" else 1e-8)


# ------------------------------------------------------------------------------------- errors
def test_errors() -> None:
    with pytest.raises(ValueError, match="l_shape") as exc:
        Track.from_name("oval")
    for known in TRACK_NAMES:
        assert known in str(exc.value)
    with pytest.raises(ValueError, match="m_shape"):
        make_track("nope")
    with pytest.raises(ValueError, match="segment 1"):
        Track([(1.0, 0.0), (0.0, 0.0)])
    with pytest.raises(ValueError, match="segment 0.*-1"):
        Track([(-1.0, 0.0)])
    with pytest.raises(ValueError, match="segment 2"):
        Track([(1.0, 0.0), (1.0, 0.0), (float("inf"), 0.0)])
    with pytest.raises(ValueError, match="segment 0.*NaN"):
        Track([(1.0, float("nan"))])
    with pytest.raises(ValueError, match="segment 1.*half_width"):
        Track([(1.0, 0.0), (1.0, 0.8)])
    with pytest.raises(ValueError, match="segment 0.*half_width"):
        Track([(1.0, -1.0)])
    with pytest.raises(ValueError, match="close") as exc:
        Track([(1, 0), (1.0, 2.0)])
    assert "heading" in str(exc.value) and "0.5" in str(exc.value)
    with pytest.raises(ValueError, match="close.*Y = 4"):
        Track([(math.pi, 2.0), (math.pi, -2.0)])  # S-bend: heading 0, end point (4, 4)
    with pytest.raises(ValueError, match="close.*X = 1"):
        Track([(1.0, 0.0), (4 * math.pi, 2.0)])  # full circle back to (1, 0)
    with pytest.raises(ValueError, match="close"):
        Track([(1.0, 0.0), (4 * math.pi, 2.0)], close=False)
    with pytest.raises(ValueError, match="empty"):
        Track([])
    with pytest.raises(ValueError, match="half_width"):
        Track([(4 * math.pi, 2.0)], half_width=0.0)
    with pytest.raises(ValueError, match="half_width"):
        Track.from_name("goggle", half_width=-1.0)


def test_custom_tracks() -> None:
    # a circle already closes: nothing is appended, also with close=False
    for close in (True, False):
        circle = Track([(4 * math.pi, 2.0)], half_width=0.5, close=close)
        assert len(circle.segments) == 1
        assert circle.lap_length == pytest.approx(4 * math.pi, abs=1e-12)
        assert circle.name == "custom"
    X, Y, psi = circle.to_global(2 * math.pi, np.array([0.5, -0.5]))  # half way round
    np.testing.assert_allclose(X, 0.0, atol=1e-12)
    np.testing.assert_allclose(Y, [3.5, 4.5], atol=1e-12)  # left of a left turn = inside
    np.testing.assert_allclose(psi, math.pi, atol=1e-12)
    # straight, left U-turn, longer straight back, left U-turn: closing straight of length 2
    stadium = make_track([(3.0, 0.0), (2 * math.pi, 2.0), (5.0, math.inf), (2 * math.pi, 2.0)])
    assert len(stadium.segments) == 5
    assert stadium.segments[-1] == pytest.approx((2.0, 0.0), abs=1e-12)
    assert stadium.lap_length == pytest.approx(10.0 + 4 * math.pi, abs=1e-12)
    assert stadium.segments[2] == (5.0, 0.0)  # inf radius normalised to 0
    assert stadium.curvature(3.0 + math.pi) == pytest.approx(0.5)
    assert stadium.curvature(-0.1) == 0.0
    tr = make_track("goggle", half_width=0.5)
    assert tr.name == "goggle" and tr.half_width == 0.5
    assert tr.lap_length == pytest.approx(BRIEF_LAP_4DP["goggle"], abs=1e-3)


# ------------------------------------------------------------------------- small utilities
def test_signed_ds(tracks: dict[str, Track]) -> None:
    track = tracks["m_shape"]
    L = track.lap_length
    assert track.signed_ds(0.1, L - 0.1) == pytest.approx(0.2, abs=1e-12)
    assert track.signed_ds(L - 0.1, 0.1) == pytest.approx(-0.2, abs=1e-12)
    assert track.signed_ds(5.0, 3.0) == pytest.approx(2.0, abs=1e-12)
    assert track.signed_ds(3.0 + 4 * L, 5.0 - L) == pytest.approx(-2.0, abs=1e-9)
    assert track.signed_ds(0.5 * L, 0.0) == pytest.approx(-0.5 * L)  # half-open [-L/2, L/2)
    rng = np.random.default_rng(11)
    a = rng.uniform(-3 * L, 3 * L, 500)
    b = rng.uniform(-3 * L, 3 * L, (4, 1))
    d = track.signed_ds(a, b)
    assert d.shape == (4, 500)
    assert np.all((d >= -0.5 * L) & (d < 0.5 * L))
    k = (a - b - d) / L  # differs from a - b by a whole number of laps
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)


def test_contains(tracks: dict[str, Track]) -> None:
    track = tracks["l_shape"]
    ey = np.array([-1.2, -1.0, -0.95, 0.0, 0.5, 0.95, 1.0, 1.0001])
    s = np.linspace(0.0, 10.0, ey.size)
    inside = track.contains(s, ey)
    assert inside.dtype == bool and inside.shape == ey.shape
    np.testing.assert_array_equal(inside, [False, True, True, True, True, True, True, False])
    np.testing.assert_array_equal(
        track.contains(s, ey, margin=0.1), [False, False, False, True, True, False, False, False]
    )
    assert track.contains(3.0, 0.2) is True
    assert track.contains(3.0, 1.5) is False
    assert track.contains(np.zeros((2, 3)), 0.0).shape == (2, 3)


@pytest.mark.parametrize("name", TRACK_NAMES)
def test_pose_to_frenet(tracks: dict[str, Track], name: str) -> None:
    track = tracks[name]
    rng = np.random.default_rng(21)
    s = rng.uniform(0.0, track.lap_length, 300)
    X, Y, psi_c = track.to_global(s, 0.0)
    turns = rng.integers(-3, 4, s.size) * 2 * math.pi
    s2, ey2, epsi = track.pose_to_frenet(X, Y, psi_c + 0.1 + turns)
    np.testing.assert_allclose(epsi, 0.1, atol=1e-9)
    np.testing.assert_allclose(ey2, 0.0, atol=1e-9)
    assert np.max(np.abs(track.signed_ds(s2, s))) < 1e-6
    _, _, epsi_b = track.pose_to_frenet(X, Y, psi_c - 3.0)
    np.testing.assert_allclose(epsi_b, -3.0, atol=1e-9)
    _, _, epsi_pi = track.pose_to_frenet(X, Y, psi_c + math.pi + 1e-6)
    np.testing.assert_allclose(epsi_pi, -math.pi + 1e-6, atol=1e-9)  # wrapped into [-pi, pi)
    sc, eyc, epc = track.pose_to_frenet(float(X[0]), float(Y[0]), float(psi_c[0]) - 0.2)
    assert isinstance(epc, float) and epc == pytest.approx(-0.2, abs=1e-9)


@pytest.mark.parametrize("name", ["l_shape", "m_shape_icra2022"])
def test_one_value_queries_are_the_array_queries_bit_for_bit(tracks: dict[str, Track], name: str) -> None:
    """wrap, signed_ds and curvature of one value (and signed_ds of a few values against one:
    the racing loop's calls, computed in floats) give the numbers of the same queries on
    arrays exactly, at random points and on segment boundaries, the finish line and the
    values np.mod rounds up to the lap length."""
    track = tracks[name]
    L = track.lap_length
    rng = np.random.default_rng(8)
    edges = np.r_[track.s_start, track.s_start + L, -track.s_start, 0.0, L, -L, 2 * L,
                  -1e-17, L - 1e-15, np.nextafter(L, 0.0)]
    a = np.r_[rng.uniform(-3 * L, 3 * L, 5000), edges]
    b = np.r_[rng.uniform(-3 * L, 3 * L, 5000), edges[::-1]]
    cases = [(track.wrap(a), [track.wrap(v) for v in a]),
             (track.signed_ds(a, b), [track.signed_ds(x, y) for x, y in zip(a, b)]),
             (track.curvature(a), [track.curvature(v) for v in a])]
    for arr, one in cases:
        assert all(isinstance(v, float) for v in one)
        assert np.asarray(arr, dtype=float).tobytes() == np.array(one, dtype=float).tobytes()
    few = track.signed_ds(a[:3], float(b[0]))        # a few cars against one ego
    assert few.shape == (3,) and few.tobytes() == track.signed_ds(a[:3], b[:1]).tobytes()
