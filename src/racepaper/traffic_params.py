"""The reacting opponents' behaviours (:mod:`racepaper.traffic`, Table IV, beyond the paper).

Re-exported by :mod:`racepaper.params` (import them from there).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FollowParams", "BlockParams"]


@dataclass(frozen=True)
class FollowParams:
    """A ``follow`` opponent (:class:`racepaper.traffic.FollowPolicy`): it keeps its lane and
    its speed, and slows behind a slower car ahead in its lane by the intelligent driver
    model's gap rule (Treiber, Hennecke & Helbing 2000), so it never drives through a car.
    The defaults are those of a cautious 1:10 car at the paper's 0-1.6 m/s."""

    time_headway: float = 0.6
    """IDM desired time gap T [s] to the car ahead."""
    min_gap: float = 0.25
    """IDM jam distance s0 [m], bumper to bumper."""
    accel: float = 1.0
    """IDM maximum acceleration a [m/s^2] (the car's bound)."""
    comfort_decel: float = 1.0
    """IDM comfortable deceleration b [m/s^2]."""
    exponent: float = 4.0
    """IDM acceleration exponent delta."""
    lane_margin: float = 0.05
    """A car is in this car's lane when their ``|de_y|`` is below the car width plus this [m]."""
    k_ey: float = 0.6
    """Steering gain on the lateral error (as :class:`PIDParams`)."""
    k_epsi: float = 0.9
    """Steering gain on the heading error."""
    k_v: float = 1.5
    """Speed gain when no car is ahead: ``a = k_v (v_cruise - v_x)``, bounded by the IDM's."""


@dataclass(frozen=True)
class BlockParams:
    """A ``block`` opponent (:class:`racepaper.traffic.BlockPolicy`): as ``follow``, and when a
    car behind comes within the overtaking range it moves towards that car's lateral
    position, with a bounded lateral speed and after a reaction delay; the defaults are those
    of a plausible defensive driver."""

    range_base: float = 1.8
    """A car behind within ``range_base + range_gamma max(v_behind - v, 0)`` [m] (centre to
    centre, on the lap circle) is blocked: the paper's overtaking range (eq. (5)) seen from
    the car being overtaken."""
    range_gamma: float = 0.5
    """[s] See :attr:`range_base`."""
    reaction_delay: float = 0.3
    """[s] The blocker reacts to the car behind as it was this long ago."""
    lateral_speed: float = 0.5
    """Largest rate [m/s] at which the blocker's lane target moves towards the car behind."""
    ey_limit: float = 0.7
    """The blocker's lane target stays within ``|e_y| <= ey_limit`` [m] (its footprint on
    the track)."""
