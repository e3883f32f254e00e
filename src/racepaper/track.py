"""Closed race tracks built from straights and constant-curvature arcs, in Frenet coordinates.

A track is a chain of segments ``(L, R)``: a length ``L`` [m] and a signed radius ``R`` [m]
(``R = 0`` or ``R = inf`` is a straight, ``R > 0`` turns left, ``R < 0`` turns right). The
centre line starts at the global origin ``(X, Y) = (0, 0)`` heading ``psi = 0`` (along +X) and
is tangent-continuous. A point of the plane is described by its Frenet coordinates: the arc
length ``s`` of the nearest centre-line point, in ``[0, lap_length)``, and the signed lateral
offset ``e_y``, positive to the LEFT of the direction of travel::

    (X, Y) = centreline(s) + e_y * (-sin psi_c(s), cos psi_c(s))

All queries are vectorised over points (numpy loops run over segments only); a scalar input
gives a Python scalar back, an array input an array (with numpy broadcasting).

The project's layouts are available by name (:data:`TRACK_NAMES`, :meth:`Track.from_name`;
the data and which one the paper raced on: :mod:`racepaper.track_layouts`).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .track_layouts import LAYOUTS as _LAYOUTS
from .track_layouts import PAPER_TRACK, TRACK_NAMES  # noqa: F401  (re-exported)

#: One segment: (length L [m], signed radius R [m]); R = 0 or +-inf is a straight, R > 0 turns left.
Segment = tuple[float, float]

_HEADING_TOL = 1e-6
"""Largest |remainder| [rad] of the heading after the given segments modulo 2 pi (close=True)."""


def _wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to ``[-pi, pi)``."""
    w = np.mod(a + np.pi, 2.0 * np.pi)
    w = np.where(w >= 2.0 * np.pi, 0.0, w)  # np.mod may round up to the modulus
    return w - np.pi


def _heading_remainder(theta: float) -> float:
    """Signed remainder of ``theta`` modulo 2 pi, in ``[-pi, pi)``."""
    return float(_wrap_angle(np.asarray(theta, dtype=float)))


#: Up to this many arc lengths against one are computed one at a time (:meth:`Track.signed_ds`).
_FEW = 16


_SCALARS = (float, int, np.generic)


def is_scalar(v) -> bool:
    """Whether ``v`` is one number (a Python or numpy scalar, or a 0-d array): the test the
    one-value paths take, the common cases first (``np.ndim`` alone costs a microsecond)."""
    return isinstance(v, _SCALARS) or np.ndim(v) == 0


def _out(a: np.ndarray, scalar: bool) -> Any:
    """Return a Python scalar for scalar inputs, the array otherwise."""
    return a.item() if scalar else a


def _validate_segments(segments: Sequence[Segment], half_width: float) -> list[tuple[float, float]]:
    """Check the user's segments and return them as float ``(L, R)`` pairs (``R = 0.0`` for straights).

    Parameters
    ----------
    segments : sequence of (float, float)
        ``(L, R)`` pairs.
    half_width : float
        Half width of the track [m]; every arc must have ``|R| > half_width``.

    Returns
    -------
    list of (float, float)
        ``(L, R)`` with ``R = 0.0`` for straights (given as 0 or +-inf).

    Raises
    ------
    ValueError
        On an empty list, a malformed pair, a non-positive or non-finite length, a NaN radius or
        a radius with ``|R| <= half_width``.
    """
    try:
        segs = list(segments)
    except TypeError as exc:
        raise ValueError(f"segments must be a sequence of (L, R) pairs, got {segments!r}") from exc
    if not segs:
        raise ValueError("segments is empty: a track needs at least one (L, R) segment")
    out: list[tuple[float, float]] = []
    for i, seg in enumerate(segs):
        try:
            length_raw, radius_raw = seg
            length = float(length_raw)
            radius = float(radius_raw)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"segment {i} must be a pair of numbers (L, R), got {seg!r}") from exc
        if not math.isfinite(length) or length <= 0.0:
            raise ValueError(f"segment {i}: length L = {length!r} m must be finite and > 0")
        if math.isnan(radius):
            raise ValueError(f"segment {i}: radius R is NaN")
        if radius == 0.0 or math.isinf(radius):
            radius = 0.0
        elif abs(radius) <= half_width:
            raise ValueError(
                f"segment {i}: |R| = {abs(radius)!r} m must exceed half_width = {half_width!r} m "
                "(the inner edge of the arc would fold)"
            )
        out.append((length, radius))
    return out


class Track:
    """Closed track of straights and arcs with Frenet <-> global conversions.

    Parameters
    ----------
    segments : sequence of (float, float)
        ``(L, R)`` pairs: length ``L > 0`` [m] and signed radius ``R`` [m] (``0`` or ``inf`` for a
        straight, ``R > 0`` turns left, ``|R| > half_width`` for arcs).
    half_width : float, optional
        Half of the track width [m], > 0. Default 1.0 (``TrackParams.half_width``).
    name : str, optional
        Label of the track. Default ``"custom"``.
    close : bool, optional
        If True (default) a closing straight is appended: after the given segments the heading
        must be a multiple of 2 pi (remainder below 1e-6 rad) and the end point must lie on the X
        axis behind the origin (``|Y_end| <= close_tol``, ``X_end < 0``); the straight runs from
        the end point exactly to the origin, so its length is ``hypot(X_end, Y_end)`` (``-X_end`` up
        to a relative ``(Y_end / X_end)^2 / 2``) and its heading differs from the multiple of 2 pi
        by ``atan(Y_end / X_end)``, which keeps the centre line closed in position. If the end
        point is already within ``close_tol`` of the origin nothing is appended. If False the
        segments must end at the origin (within ``close_tol``) with a heading that is a multiple
        of 2 pi (within ``close_tol`` rad).
    close_tol : float, optional
        Tolerance [m] on the closure of the end point. Default 1e-3.

    Attributes
    ----------
    name : str
        Label of the track.
    half_width : float
        Half of the track width [m].
    segments : tuple of (float, float)
        ``(L, R)`` of every segment, closing straight included (``R = 0.0`` for straights).
    lap_length : float
        Total centre-line length [m].
    s_start : numpy.ndarray
        Arc length at the start of each segment, shape ``(n_seg,)``.
    curvatures : numpy.ndarray
        Curvature ``1 / R`` of each segment (0 for straights), shape ``(n_seg,)``.
    closure_gap : float
        Distance [m] between the end of the last segment and the origin (0 up to rounding for an
        exactly closing layout; about 1.1e-5 m for ``l_shape`` whose data are rounded).

    Raises
    ------
    ValueError
        On invalid segments or half width (the message names the segment index and value) and on
        segments that cannot close (the message contains ``"close"``).
    """

    def __init__(
        self,
        segments: Sequence[Segment],
        half_width: float = 1.0,
        name: str = "custom",
        close: bool = True,
        close_tol: float = 1e-3,
    ) -> None:
        half_width = float(half_width)
        if not math.isfinite(half_width) or half_width <= 0.0:
            raise ValueError(f"half_width = {half_width!r} m must be finite and > 0")
        close_tol = float(close_tol)
        if not close_tol >= 0.0:
            raise ValueError(f"close_tol = {close_tol!r} must be >= 0")
        segs = _validate_segments(segments, half_width)

        x_end, y_end, th_end = self._chain_end(segs)
        rem = _heading_remainder(th_end)
        n_given = len(segs)
        closing_heading = th_end
        if close:
            if abs(rem) >= _HEADING_TOL:
                raise ValueError(
                    f"track cannot close: heading after the segments is {th_end:.6g} rad, "
                    f"not a multiple of 2*pi (remainder {rem:.3g} rad, tolerance {_HEADING_TOL:g})"
                )
            if math.hypot(x_end, y_end) > close_tol:
                if abs(y_end) > close_tol:
                    raise ValueError(
                        f"track cannot close: end point Y = {y_end:.6g} m after the segments is "
                        f"off the X axis (|Y| must be <= close_tol = {close_tol:g} m)"
                    )
                if x_end >= 0.0:
                    raise ValueError(
                        f"track cannot close: end point X = {x_end:.6g} m after the segments is not "
                        "behind the origin (a closing straight needs X < 0)"
                    )
                # The straight is aimed exactly at the origin so that the centre line is closed in
                # position (no gap at the start line); for layouts with |Y_end| > 0 (l_shape: about
                # -1.1e-5 m) this tilts it by atan(Y_end / X_end) (6e-6 rad) and lengthens it by a
                # relative (Y_end / X_end)^2 / 2 (1.7e-11) with respect to the length -X_end.
                closing_heading = (th_end - rem) + math.atan2(-y_end, -x_end)
                segs.append((math.hypot(x_end, y_end), 0.0))
        else:
            if abs(rem) > close_tol:
                raise ValueError(
                    f"track does not close: heading after the segments is {th_end:.6g} rad, "
                    f"not a multiple of 2*pi (remainder {rem:.3g} rad, close_tol {close_tol:g})"
                )
            if math.hypot(x_end, y_end) > close_tol:
                raise ValueError(
                    f"track does not close: end point (X, Y) = ({x_end:.6g}, {y_end:.6g}) m is "
                    f"farther than close_tol = {close_tol:g} m from the origin"
                )

        self.name: str = str(name)
        self.half_width: float = half_width
        self.segments: tuple[Segment, ...] = tuple((float(L), float(R)) for L, R in segs)
        lengths = np.array([L for L, _ in segs], dtype=float)
        self._lengths: np.ndarray = lengths
        self.curvatures: np.ndarray = np.array([0.0 if R == 0.0 else 1.0 / R for _, R in segs])
        self._radii: np.ndarray = np.array([R for _, R in segs], dtype=float)  # 0 for straights
        self.s_start: np.ndarray = np.concatenate(([0.0], np.cumsum(lengths)[:-1]))
        self.lap_length: float = float(np.sum(lengths))

        # Start pose of every segment and centre of every arc (NaN for straights).
        n = len(segs)
        self._p0 = np.zeros((n, 2))
        self._th0 = np.zeros(n)
        self._centre = np.full((n, 2), np.nan)
        x, y, th = 0.0, 0.0, 0.0
        for i, (L, R) in enumerate(segs):
            if i == n_given:  # the appended closing straight
                th = closing_heading
            self._p0[i] = (x, y)
            self._th0[i] = th
            if R != 0.0:
                self._centre[i] = (x - R * math.sin(th), y + R * math.cos(th))
            x, y, th = self._advance(x, y, th, L, R)
        self._th_end: float = th
        self.closure_gap: float = math.hypot(x, y)

    # ------------------------------------------------------------------ construction helpers
    @staticmethod
    def _advance(x: float, y: float, th: float, length: float, radius: float) -> tuple[float, float, float]:
        """Pose after driving ``length`` along a segment of radius ``radius`` (0 = straight)."""
        if radius == 0.0:
            return x + length * math.cos(th), y + length * math.sin(th), th
        th1 = th + length / radius
        return (
            x + radius * (math.sin(th1) - math.sin(th)),
            y - radius * (math.cos(th1) - math.cos(th)),
            th1,
        )

    @classmethod
    def _chain_end(cls, segs: Sequence[tuple[float, float]]) -> tuple[float, float, float]:
        """End pose ``(X, Y, psi)`` of a chain of validated ``(L, R)`` segments from the origin."""
        x, y, th = 0.0, 0.0, 0.0
        for L, R in segs:
            x, y, th = cls._advance(x, y, th, L, R)
        return x, y, th

    @classmethod
    def from_name(cls, name: str, half_width: float = 1.0) -> Track:
        """Build one of the built-in layouts.

        Parameters
        ----------
        name : str
            One of :data:`TRACK_NAMES`.
        half_width : float, optional
            Half of the track width [m]. Default 1.0.

        Returns
        -------
        Track
            The layout with its computed closing straight.

        Raises
        ------
        ValueError
            If ``name`` is not a known layout (the message lists the known names).
        """
        if name not in _LAYOUTS:
            raise ValueError(f"unknown track name {name!r}; known names: {', '.join(TRACK_NAMES)}")
        segs = [(L, 0.0 if angle is None else L / angle) for L, angle in _LAYOUTS[name]]
        return cls(segs, half_width=half_width, name=name)

    def __repr__(self) -> str:
        return (
            f"Track(name={self.name!r}, n_segments={len(self.segments)}, "
            f"lap_length={self.lap_length:.4f}, half_width={self.half_width:g})"
        )

    # ------------------------------------------------------------------ arc-length queries
    def wrap(self, s: Any) -> Any:
        """Wrap arc lengths into ``[0, lap_length)``.

        Parameters
        ----------
        s : float or array_like
            Arc length(s) [m], any real.

        Returns
        -------
        float or numpy.ndarray
            ``s mod lap_length``.
        """
        if is_scalar(s):
            return self._wrap_float(float(s))
        w = np.mod(np.asarray(s, dtype=float), self.lap_length)
        w = np.where(w >= self.lap_length, 0.0, w)  # np.mod(-tiny, L) rounds to L
        return w

    def signed_ds(self, s_other: Any, s: Any) -> Any:
        """Shortest signed arc-length difference ``s_other - s`` on the lap circle.

        Parameters
        ----------
        s_other, s : float or array_like
            Arc lengths [m] (any real, broadcast together).

        Returns
        -------
        float or numpy.ndarray
            Difference in ``[-lap_length / 2, lap_length / 2)``; positive if ``s_other`` is ahead.
        """
        if is_scalar(s):
            if isinstance(s_other, np.ndarray) and s_other.ndim == 1 \
                    and s_other.size <= _FEW:                    # a few cars, one ego
                s, f = float(s), self._signed_ds_float
                return np.array([f(v, s) for v in s_other.tolist()], dtype=float)
            if is_scalar(s_other):
                return self._signed_ds_float(float(s_other), float(s))
        L = self.lap_length
        d = np.mod(np.asarray(s_other, dtype=float) - np.asarray(s, dtype=float) + 0.5 * L, L)
        return np.where(d >= L, 0.0, d) - 0.5 * L

    # one value at a time (the racing loop asks for a few values, thousands of times a race):
    # the array arithmetic in floats, the same numbers (Python's float ``%`` is numpy's
    # ``mod``, ``bisect_right`` its ``searchsorted(side="right")``; tested bit for bit)
    # without numpy's per-call cost
    def _wrap_float(self, s: float) -> float:
        L = self.lap_length
        w = s % L
        return 0.0 if w >= L else w

    def _signed_ds_float(self, s_other: float, s: float) -> float:
        L = self.lap_length
        d = (s_other - s + 0.5 * L) % L
        return (0.0 if d >= L else d) - 0.5 * L

    def _curvature_float(self, s: float) -> float:
        fast = self.__dict__.get("_fast_lookup")
        if fast is None:
            fast = self.__dict__["_fast_lookup"] = (self.s_start[1:].tolist(),
                                                    self.curvatures.tolist())
        return fast[1][bisect.bisect_right(fast[0], self._wrap_float(s))]

    def _index(self, sw: np.ndarray) -> np.ndarray:
        """Segment index of already wrapped arc lengths."""
        # the starts of segments 1.. : the count at or below sw is the index, 0 .. n - 1
        return self.s_start[1:].searchsorted(sw, side="right")     # np.searchsorted, unwrapped

    def segment_index(self, s: Any) -> Any:
        """Index of the segment that contains ``wrap(s)``.

        Parameters
        ----------
        s : float or array_like
            Arc length(s) [m].

        Returns
        -------
        int or numpy.ndarray of int
            Segment index in ``[0, n_seg)``; a segment owns ``[s_start[i], s_start[i + 1])``.
        """
        scalar = np.ndim(s) == 0
        return _out(self._index(np.asarray(self.wrap(s), dtype=float)), scalar)

    def curvature(self, s: Any) -> Any:
        """Centre-line curvature ``kappa(s) = 1 / R`` (0 on straights, > 0 on left turns).

        Parameters
        ----------
        s : float or array_like
            Arc length(s) [m], wrapped into the lap.

        Returns
        -------
        float or numpy.ndarray
            Curvature [1/m].
        """
        if is_scalar(s):
            return self._curvature_float(float(s))
        return self.curvatures[self._index(np.asarray(self.wrap(s), dtype=float))]

    def _heading_w(self, sw: np.ndarray) -> np.ndarray:
        idx = self._index(sw)
        return self._th0[idx] + self.curvatures[idx] * (sw - self.s_start[idx])

    def heading(self, s: Any) -> Any:
        """Centre-line heading ``psi_c(s)`` [rad].

        The heading is continuous within the lap (it starts at 0 and ends at the total turning,
        a multiple of 2 pi) and is not wrapped into ``[-pi, pi)``; ``s`` is wrapped first.

        Parameters
        ----------
        s : float or array_like
            Arc length(s) [m].

        Returns
        -------
        float or numpy.ndarray
            Heading [rad].
        """
        scalar = np.ndim(s) == 0
        return _out(self._heading_w(np.asarray(self.wrap(s), dtype=float)), scalar)

    # ------------------------------------------------------------------ coordinate changes
    def _centre_point(self, idx: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centre-line point and heading at local arc length ``u`` of segments ``idx``."""
        th0 = self._th0[idx]
        kappa = self.curvatures[idx]
        radius = self._radii[idx]
        psi = th0 + kappa * u
        straight = kappa == 0.0
        # Straights: p0 + u * t; arcs: centre + R * (sin psi, -cos psi).
        xs = self._p0[idx, 0] + u * np.cos(th0)
        ys = self._p0[idx, 1] + u * np.sin(th0)
        with np.errstate(invalid="ignore"):
            xa = self._centre[idx, 0] + radius * np.sin(psi)
            ya = self._centre[idx, 1] - radius * np.cos(psi)
        return np.where(straight, xs, xa), np.where(straight, ys, ya), psi

    def to_global(self, s: Any, ey: Any) -> tuple[Any, Any, Any]:
        """Global position of Frenet coordinates.

        Parameters
        ----------
        s : float or array_like
            Arc length(s) [m] (wrapped into the lap).
        ey : float or array_like
            Lateral offset(s) [m], positive to the left; broadcast against ``s``.

        Returns
        -------
        X, Y : float or numpy.ndarray
            Global position ``centreline(s) + ey * (-sin psi_c, cos psi_c)`` [m].
        psi_c : float or numpy.ndarray
            Centre-line heading at ``s`` [rad], as :meth:`heading`.
        """
        scalar = np.ndim(s) == 0 and np.ndim(ey) == 0
        s_b, ey_b = np.broadcast_arrays(np.asarray(s, dtype=float), np.asarray(ey, dtype=float))
        sw = np.asarray(self.wrap(s_b), dtype=float)
        idx = self._index(sw)
        xc, yc, psi = self._centre_point(idx, sw - self.s_start[idx])
        X = xc - ey_b * np.sin(psi)
        Y = yc + ey_b * np.cos(psi)
        return _out(X, scalar), _out(Y, scalar), _out(psi, scalar)

    def to_frenet(self, X: Any, Y: Any) -> tuple[Any, Any]:
        """Project global positions onto the centre line.

        Each point is projected in closed form on every segment (orthogonal projection clipped to
        the straight; polar angle about the centre clipped to the arc) and the segment whose
        projected centre-line point is nearest wins. Points off the track map to their nearest
        centre-line point as well.

        Parameters
        ----------
        X, Y : float or array_like
            Global position(s) [m], broadcast together.

        Returns
        -------
        s : float or numpy.ndarray
            Arc length of the nearest centre-line point, in ``[0, lap_length)`` [m].
        ey : float or numpy.ndarray
            Offset along the left normal at that point [m] (the exact signed lateral offset
            whenever the projection is interior to its segment, e.g. for every point on the track).
        """
        scalar = np.ndim(X) == 0 and np.ndim(Y) == 0
        Xb, Yb = np.broadcast_arrays(np.asarray(X, dtype=float), np.asarray(Y, dtype=float))
        shape = Xb.shape
        qx = Xb.ravel()
        qy = Yb.ravel()
        best_d2 = np.full(qx.shape, np.inf)
        best_s = np.zeros(qx.shape)
        best_ey = np.zeros(qx.shape)
        for i in range(len(self.segments)):
            L = self._lengths[i]
            th0 = self._th0[i]
            x0, y0 = self._p0[i]
            if self.curvatures[i] == 0.0:
                c, sn = math.cos(th0), math.sin(th0)
                dx, dy = qx - x0, qy - y0
                u = np.clip(dx * c + dy * sn, 0.0, L)
                px, py = x0 + u * c, y0 + u * sn
                psi = np.full(qx.shape, th0)
            else:
                R = self._radii[i]
                sgn = 1.0 if R > 0.0 else -1.0
                cx, cy = self._centre[i]
                vx, vy = qx - cx, qy - cy
                # Heading psi of the foot point: (sin psi, -cos psi) = sgn * v / |v|.
                psi_q = np.arctan2(sgn * vx, -sgn * vy)
                # Angle travelled from the start of the arc, in the direction of travel, in [0, 2pi).
                phi = np.mod(sgn * (psi_q - th0), 2.0 * np.pi)
                phi = np.where(phi >= 2.0 * np.pi, 0.0, phi)
                span = L / abs(R)
                # Outside the arc: the nearest arc point is the endpoint nearer in angle.
                past_end = phi > span
                nearer_end = (phi - span) <= (2.0 * np.pi - phi)
                phi = np.where(past_end, np.where(nearer_end, span, 0.0), phi)
                u = np.minimum(phi * abs(R), L)
                psi = th0 + u / R
                px = cx + R * np.sin(psi)
                py = cy - R * np.cos(psi)
            ex, ey_ = qx - px, qy - py
            d2 = ex * ex + ey_ * ey_
            better = d2 < best_d2
            best_d2 = np.where(better, d2, best_d2)
            best_s = np.where(better, self.s_start[i] + u, best_s)
            best_ey = np.where(better, -ex * np.sin(psi) + ey_ * np.cos(psi), best_ey)
        s_out = np.asarray(self.wrap(best_s), dtype=float).reshape(shape)
        return _out(s_out, scalar), _out(best_ey.reshape(shape), scalar)

    def pose_to_frenet(self, X: Any, Y: Any, psi: Any) -> tuple[Any, Any, Any]:
        """Frenet pose of global poses.

        Parameters
        ----------
        X, Y : float or array_like
            Global position(s) [m].
        psi : float or array_like
            Global heading(s) [rad]; broadcast with ``X`` and ``Y``.

        Returns
        -------
        s, ey : float or numpy.ndarray
            As :meth:`to_frenet`.
        epsi : float or numpy.ndarray
            Heading error ``psi - psi_c(s)`` wrapped into ``[-pi, pi)`` [rad].
        """
        scalar = np.ndim(X) == 0 and np.ndim(Y) == 0 and np.ndim(psi) == 0
        Xb, Yb, Pb = np.broadcast_arrays(
            np.asarray(X, dtype=float), np.asarray(Y, dtype=float), np.asarray(psi, dtype=float)
        )
        s, ey = self.to_frenet(Xb, Yb)
        s = np.asarray(s, dtype=float)
        epsi = _wrap_angle(Pb - self._heading_w(s))
        return _out(s, scalar), _out(np.asarray(ey, dtype=float), scalar), _out(epsi, scalar)

    # ------------------------------------------------------------------ drawing and checks
    def centerline(self, n: int = 500) -> tuple[np.ndarray, np.ndarray]:
        """Centre line sampled uniformly in ``s`` over one lap.

        Parameters
        ----------
        n : int, optional
            Number of samples (>= 2), ``s = linspace(0, lap_length, n)``; the last point is the
            first one (closed polyline). Default 500.

        Returns
        -------
        X, Y : numpy.ndarray
            Coordinates [m], shape ``(n,)``.
        """
        return self._offset_line(0.0, n)

    def boundaries(self, n: int = 500) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """Left and right track edges (``ey = +half_width`` and ``-half_width``).

        Parameters
        ----------
        n : int, optional
            Number of samples per edge, as in :meth:`centerline`. Default 500.

        Returns
        -------
        (X_left, Y_left), (X_right, Y_right) : tuple of numpy.ndarray
            Coordinates [m], each of shape ``(n,)``.
        """
        return self._offset_line(self.half_width, n), self._offset_line(-self.half_width, n)

    def _offset_line(self, ey: float, n: int) -> tuple[np.ndarray, np.ndarray]:
        n = int(n)
        if n < 2:
            raise ValueError(f"n = {n} must be >= 2")
        s = np.linspace(0.0, self.lap_length, n)
        X, Y, _ = self.to_global(s, np.full(n, ey))  # s = lap_length wraps to 0: closed
        return X, Y

    def contains(self, s: Any, ey: Any, margin: float = 0.0) -> Any:
        """Whether Frenet points lie on the track, ``|ey| <= half_width - margin``.

        Parameters
        ----------
        s : float or array_like
            Arc length(s) [m] (unused by the straight-walled corridor, kept for the signature
            and broadcast against ``ey``).
        ey : float or array_like
            Lateral offset(s) [m].
        margin : float, optional
            Safety margin subtracted from the half width [m]. Default 0.

        Returns
        -------
        bool or numpy.ndarray of bool
            True where the point is inside.
        """
        scalar = np.ndim(s) == 0 and np.ndim(ey) == 0
        _, ey_b = np.broadcast_arrays(np.asarray(s, dtype=float), np.asarray(ey, dtype=float))
        return _out(np.abs(ey_b) <= self.half_width - float(margin), scalar)


def make_track(name_or_segments: str | Sequence[Segment], half_width: float = 1.0) -> Track:
    """Build a track from a layout name or from a list of segments.

    Parameters
    ----------
    name_or_segments : str or sequence of (float, float)
        A name of :data:`TRACK_NAMES` (see :meth:`Track.from_name`) or ``(L, R)`` segments
        (closed with a computed straight, see :class:`Track`).
    half_width : float, optional
        Half of the track width [m]. Default 1.0.

    Returns
    -------
    Track
        The track.
    """
    if isinstance(name_or_segments, str):
        return Track.from_name(name_or_segments, half_width=half_width)
    return Track(name_or_segments, half_width=half_width)
