"""Every number of the project, imported from one place: frozen dataclasses whose defaults are
the paper's.

The values come from the paper (He, Zeng, Sreenath, ICRA 2022) and, where the paper is
silent, from the authors' public code (each such field says so).  Each field is documented
where it is declared; why a tuned value has its value is in ``docs/tuning.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Names of the six Frenet states, in the paper's order.
STATE_NAMES: tuple[str, ...] = ("vx", "vy", "wz", "epsi", "s", "ey")
#: Names of the two inputs, in the paper's order.
INPUT_NAMES: tuple[str, ...] = ("a", "delta")
NX = len(STATE_NAMES)
NU = len(INPUT_NAMES)

#: The metrics' constants (:mod:`racepaper.passing`, :mod:`racepaper.campaign`).
#: A deadlock is more than this many seconds in a row in range of an opponent, not ahead [s].
DEADLOCK_S: float = 10.0
#: Scenarios are drawn physically possible over this many minimum lap times of the track.
HORIZON_LAPS: float = 1.5


@dataclass(frozen=True)
class VehicleParams:
    """Dynamic bicycle model with Pacejka lateral tire forces (1:10 RC car)."""

    m: float = 1.98
    """Mass [kg]."""
    lf: float = 0.125
    """Distance from the centre of gravity to the front axle [m]."""
    lr: float = 0.125
    """Distance from the centre of gravity to the rear axle [m]."""
    Iz: float = 0.024
    """Yaw moment of inertia [kg m^2]."""
    B: float = 1.0
    """Pacejka stiffness factor (front = rear)."""
    C: float = 1.25
    """Pacejka shape factor (front = rear)."""
    g: float = 9.81
    """Gravitational acceleration [m/s^2]."""
    length: float = 0.4
    """Body length l, used for collision checks and the CBF [m]."""
    width: float = 0.2
    """Body width d, used for collision checks and the CBF [m]."""

    @property
    def D(self) -> float:
        """Pacejka peak factor D = 0.8 m g / 2 [N]; the axle force is 2 D sin(C atan(B alpha))."""
        return 0.8 * self.m * self.g / 2.0


@dataclass(frozen=True)
class Limits:
    """Input and state bounds of the vehicle (the sets U and X of the paper)."""

    a_min: float = -1.0
    """Lowest longitudinal acceleration [m/s^2]."""
    a_max: float = 1.0
    """Highest longitudinal acceleration [m/s^2]."""
    delta_max: float = 0.5
    """Largest steering angle magnitude [rad]."""
    vx_min: float = 0.0
    """Lowest longitudinal speed [m/s]."""
    vx_max: float = 10.0
    """Highest longitudinal speed [m/s]."""

    @property
    def u_min(self) -> np.ndarray:
        """Lower input bound ``[a_min, -delta_max]``."""
        return np.array([self.a_min, -self.delta_max])

    @property
    def u_max(self) -> np.ndarray:
        """Upper input bound ``[a_max, delta_max]``."""
        return np.array([self.a_max, self.delta_max])


@dataclass(frozen=True)
class NoiseParams:
    """Process noise added once per control period, after the 1 kHz sub-steps.

    ``x[i] += gain * clip(N(0, std[i]^2), -clip[i], clip[i])`` for i in (vx, vy, wz).
    """

    enabled: bool = True
    """Switch the noise on or off."""
    std: tuple[float, float, float] = (0.01, 0.01, 0.005)
    """Standard deviations of the draws for (vx, vy, wz)."""
    clip: tuple[float, float, float] = (0.05, 0.1, 0.05)
    """Clipping bounds of the draws for (vx, vy, wz)."""
    gain: float = 0.5
    """Factor applied to the clipped draw."""


@dataclass(frozen=True)
class SimParams:
    """Time discretisation of the simulator."""

    dt: float = 0.1
    """Control period [s]; inputs are held over it."""
    substeps: int = 100
    """Explicit-Euler sub-steps per control period (100 -> 1 ms, 1 kHz)."""


@dataclass(frozen=True)
class PIDParams:
    """PID tracking of the centre line used for the very first lap."""

    v_target: float = 0.7
    """Target speed v_t [m/s]."""
    ey_target: float = 0.0
    """Target lateral offset e_y,t [m]."""
    k_ey: float = 0.6
    """Steering gain on the lateral error: delta = -k_ey (e_y - e_y,t) - k_epsi e_psi."""
    k_epsi: float = 0.9
    """Steering gain on the heading error."""
    k_v: float = 1.5
    """Acceleration gain: a = k_v (v_t - v_x)."""


@dataclass(frozen=True)
class TrackingMPCParams:
    """LTI-MPC tracking of the centre line at a target speed (first laps)."""

    N: int = 10
    """Horizon length (steps of SimParams.dt)."""
    Q: tuple[float, ...] = (10.0, 0.0, 0.0, 4.0, 0.0, 40.0)
    """State weights on (vx, vy, wz, epsi, s, ey) deviations from the reference."""
    R: tuple[float, float] = (0.1, 0.1)
    """Input weights on (a, delta)."""
    v_target: float = 0.8
    """Target speed [m/s]."""
    ey_target: float = 0.0
    """Target lateral offset [m]."""
    max_iter: int = 200
    """OSQP iteration cap per solve."""
    eps: float = 1e-5
    """OSQP absolute and relative tolerance."""


@dataclass(frozen=True)
class TrackParams:
    """Which track to drive on."""

    name: str = "l_shape"
    """One of :data:`racepaper.track.TRACK_NAMES`: ``l_shape``, ``m_shape``, ``goggle``,
    ``ellipse``, ``m_shape_icra2022`` (the track of the paper's tables, see
    :mod:`racepaper.track`)."""
    half_width: float = 1.0
    """Half of the track width [m] (the paper's track is 2 m wide)."""


@dataclass(frozen=True)
class Config:
    """Bundle of the parameter groups a closed-loop run needs."""

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    """Vehicle model parameters."""
    limits: Limits = field(default_factory=Limits)
    """Input and state bounds."""
    noise: NoiseParams = field(default_factory=NoiseParams)
    """Process noise."""
    sim: SimParams = field(default_factory=SimParams)
    """Simulator time discretisation."""
    track: TrackParams = field(default_factory=TrackParams)
    """Track choice."""


@dataclass(frozen=True)
class LMPCParams:
    """Learning MPC (Rosolia & Borrelli) used when no opponent is near (the paper's Sec. II-B)."""

    N: int = 12
    """Horizon length."""
    n_laps: int = 2
    """k: number of most recent laps whose data form the safe set."""
    n_points: int = 22
    """Consecutive safe-set points taken from each of those laps (44 in all by default)."""
    ss_offset: int = 11
    """The window of ``n_points`` starts this many points before the stored point nearest the
    previous plan's terminal state (``n_points // 2``: centred)."""
    q_weight: float = 1.0
    """Weight of the interpolated cost-to-go (in steps) relative to the input costs."""
    R: tuple[float, float] = (0.01, 0.01)
    """Input weights on (a, delta).  The authors' (1, 0.25) with rate (4, 0) make accelerating
    cost more than the steps it saves here: measured on l_shape, laps stay at 24-31 s."""
    R_rate: tuple[float, float] = (0.5, 2.0)
    """Input-rate weights on (a, delta), including the change from the last applied input.
    Tuning history: ``docs/tuning.md``, LMPCParams.R_rate."""
    slack_weight: float = 1e4
    """Quadratic weight on the terminal-set slack (x_N - SS lambda)."""
    track_slack_weight: float = 1e3
    """Quadratic (and 10x that linear) weight on the soft lateral track bound."""
    ey_margin: float = 0.2
    """The lateral bound is |e_y| <= half_width - ey_margin (room for the car's footprint)."""
    footprint_bound: bool = True
    """Bound the footprint, not only the centre: ``|e_y| + l/2 |sin e_psi| + d/2 cos e_psi <=
    half_width - ey_margin + d/2``, linearized in ``e_psi`` along the linearization trajectory
    (:meth:`racepaper.controllers.lmpc.LMPC._footprint_rows`); at ``e_psi = 0`` the centre's
    bound.
    Tuning history: ``docs/tuning.md``, LMPCParams.footprint_bound."""
    n_neighbors: int = 40
    """Data points per local regression of the (vx, vy, wz) dynamics (paper's eq. (4))."""
    data_model: bool = False
    """Identify the (vx, vy, wz) rows from the stored data (the paper's eq. (4); True) or use
    the exact linearization of the one model (False).  Measured on l_shape, 10 LMPC laps, seed 0:
    the exact rows give steadier laps (8.1-8.8 s against 7.8-11.3 s), hence the default.  Re-measured
    with the input trust region (u_trust), 15 LMPC laps: 5.4-5.9 s against 5.5-7.2 s and 5
    track departures."""
    u_trust: tuple[float, float] | None = (1.0, 0.15)
    """Trust region ``|u_k - ubar_k| <= u_trust`` on (a, delta) around the inputs the LTV model
    is linearized at (the shifted previous plan); None: none.  Without it the QP exploits the
    linearization in delta (the steering drag ``Fyf sin(delta)`` is convex in delta).
    Tuning history: ``docs/tuning.md``, LMPCParams.u_trust."""
    boundary_width: float | None = 0.005
    """Scale [m] of the logistic ramp that replaces each curvature jump in the LTV model's
    derivatives (:meth:`racepaper.dynamics.VehicleModel.linearize_on_track`; None: the plain
    derivatives, which miss when a step crosses a segment boundary).
    Tuning history: ``docs/tuning.md``, LMPCParams.boundary_width."""
    qp_solver: str = "daqp"
    """The QP solver: ``"daqp"`` (the default: the QP condensed, the states eliminated, on
    DAQP hot-started from its last working set,
    :class:`racepaper.controllers.lmpc_condensed.CondensedLMPCQP`), ``"piqp"`` (the sparse form
    on :class:`racepaper.qp.InteriorPointQP`, the default before) or ``"osqp"`` (the sparse
    form on :class:`racepaper.qp.SparseQP`, ADMM, the first solver).  On 358 recorded LMPC QPs
    PIQP took a median 0.45 ms and 12 iterations against OSQP's 1.49 ms and 250 iterations.  On
    955 QPs of closed-loop races the condensed form on DAQP took 0.34 ms against PIQP's 0.61 ms
    (the whole QP step each), its first input within 8e-4 of PIQP's (median 7e-7).
    Tuning history: ``docs/history.md``, "The LMPC's QP on DAQP"."""
    lambda_reg: float = 1e-4
    """Quadratic weight on the safe-set multipliers ``lambda`` in the condensed form
    (``qp_solver="daqp"``; the sparse form has ``1e-8``).  DAQP needs a positive definite
    Hessian, and its primal tolerance (1e-6) acts on ``sqrt(lambda_reg) lambda``.  On 955 LMPC
    QPs of closed-loop races: at ``1e-8`` multipliers came out as low as -0.08 (a tenth of the
    QPs below -3e-3); at ``1e-4`` the lowest was -8e-5 and the costs matched PIQP's within 4e-5.
    Tuning history: ``docs/history.md``, "The LMPC's QP on DAQP"."""
    daqp_max_iter: int = 1000
    """DAQP's iteration cap (``qp_solver="daqp"``; measured: a median 23, at most 143 on 955
    LMPC QPs of closed-loop races)."""
    ipm_eps: float = 1e-6
    """PIQP's absolute tolerance (primal and dual residuals, duality gap)."""
    ipm_max_iter: int = 100
    """PIQP's iteration cap (measured: a median 12, at most 16 on 358 LMPC QPs)."""
    eps: float = 1e-3
    """OSQP tolerance (``qp_solver="osqp"``)."""
    max_iter: int = 4000
    """OSQP iteration cap (``qp_solver="osqp"``)."""


# The overtaking racer's and the reacting opponents' settings live in their own modules; they
# are imported from here like every other number of the project.
from .overtaking_params import MPCCBFParams, PlannerParams, StrategyParams  # noqa: E402,F401
from .traffic_params import BlockParams, FollowParams  # noqa: E402,F401
