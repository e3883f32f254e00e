"""THE vehicle model: a dynamic bicycle with Pacejka lateral tires, in Frenet coordinates.

The continuous-time right-hand side is written exactly once, as a CasADi expression, in
:func:`frenet_rhs`.  Everything else derives from it:

* :class:`VehicleModel.sim_step` -- the simulator's 0.1 s control period: 100 explicit-Euler
  sub-steps at 1 ms of the Frenet state *and* the global pose, with the track curvature kappa(s)
  evaluated inside every sub-step, compiled into one CasADi function (no Python loop per ms);
* :meth:`VehicleModel.discrete` -- the same Euler integration with a frozen curvature, the
  discrete-time model the optimizers use;
* :meth:`VehicleModel.linearize` -- its exact Jacobians (CasADi algorithmic differentiation),
  giving the affine models ``x+ = A x + B u + C`` of the paper's eqs. (3) and (4).

State ``x = [vx, vy, wz, epsi, s, ey]`` and input ``u = [a, delta]``, the paper's order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .codegen import BufferedFunction, compiled
from .params import NU, NX, SimParams, VehicleParams

__all__ = ["frenet_rhs", "global_rhs", "lateral_rate", "VehicleModel", "NX", "NU", "NXG"]

#: Size of the simulator state: the six Frenet states plus the global pose (X, Y, psi).
NXG = NX + 3


def tire_forces(x, u, vehicle: VehicleParams):
    """Front and rear lateral axle forces of the Pacejka law ``Fy = 2 D sin(C atan(B alpha))``.

    Parameters
    ----------
    x, u : casadi.SX or casadi.MX
        State (at least ``vx, vy, wz`` in its first three entries) and input ``[a, delta]``.
    vehicle : VehicleParams
        Vehicle parameters.

    Returns
    -------
    Fyf, Fyr : casadi expressions
        Lateral forces of the front and rear axle [N].
    """
    vx, vy, wz = x[0], x[1], x[2]
    delta = u[1]
    alpha_f = delta - ca.atan2(vy + vehicle.lf * wz, vx)
    alpha_r = -ca.atan2(vy - vehicle.lr * wz, vx)
    D, B, C = vehicle.D, vehicle.B, vehicle.C
    Fyf = 2.0 * D * ca.sin(C * ca.atan(B * alpha_f))
    Fyr = 2.0 * D * ca.sin(C * ca.atan(B * alpha_r))
    return Fyf, Fyr


def frenet_rhs(x, u, kappa, vehicle: VehicleParams):
    """Continuous-time dynamics ``x' = f(x, u)`` in Frenet coordinates (the paper's eq. (1)).

    Parameters
    ----------
    x : casadi.SX or casadi.MX, shape (6,)
        ``[vx, vy, wz, epsi, s, ey]``.
    u : casadi.SX or casadi.MX, shape (2,)
        ``[a, delta]``.
    kappa : casadi expression
        Centre-line curvature at the vehicle's ``s`` [1/m].
    vehicle : VehicleParams
        Vehicle parameters.

    Returns
    -------
    casadi expression, shape (6,)
        Time derivative of the state.
    """
    vx, vy, wz, epsi, _s, ey = (x[i] for i in range(NX))
    a, delta = u[0], u[1]
    Fyf, Fyr = tire_forces(x, u, vehicle)
    m, Iz, lf, lr = vehicle.m, vehicle.Iz, vehicle.lf, vehicle.lr
    s_dot = (vx * ca.cos(epsi) - vy * ca.sin(epsi)) / (1.0 - kappa * ey)
    return ca.vertcat(
        a - Fyf * ca.sin(delta) / m + wz * vy,
        (Fyf * ca.cos(delta) + Fyr) / m - wz * vx,
        (lf * Fyf * ca.cos(delta) - lr * Fyr) / Iz,
        wz - kappa * s_dot,
        s_dot,
        vx * ca.sin(epsi) + vy * ca.cos(epsi),
    )


def lateral_rate(x) -> float:
    """``d e_y / dt = v_x sin e_psi + v_y cos e_psi`` [m/s] of one numeric Frenet state ``x``
    (:func:`frenet_rhs`' last row, in plain floats for the planner's and the traffic's
    one-state uses)."""
    epsi = float(x[3])
    return float(x[0]) * math.sin(epsi) + float(x[1]) * math.cos(epsi)


def global_rhs(x, psi):
    """Time derivative of the global pose ``(X, Y, psi)`` given body velocities ``x[:3]``."""
    vx, vy, wz = x[0], x[1], x[2]
    return ca.vertcat(
        vx * ca.cos(psi) - vy * ca.sin(psi),
        vx * ca.sin(psi) + vy * ca.cos(psi),
        wz,
    )


def _curvature_expr(s, track):
    """kappa(s) of a track as a CasADi expression (piecewise constant, s wrapped to one lap)."""
    L = float(track.lap_length)
    s_w = s - L * ca.floor(s / L)
    starts = np.asarray(track.s_start, dtype=float)[1:]
    kappas = np.asarray(track.curvatures, dtype=float)
    if starts.size == 0:
        return ca.DM(kappas[0])
    return ca.pw_const(s_w, ca.DM(starts), ca.DM(kappas))


def _smooth_curvature_expr(s, track, width: float):
    """kappa(s) with the jump at the nearest segment boundary replaced by a logistic ramp of
    scale ``width`` [m]: the same heading change across the boundary, but differentiable, so
    a Jacobian taken through the Euler sub-steps sees when the boundary is crossed."""
    L = float(track.lap_length)
    s_w = s - L * ca.floor(s / L)
    kappas = np.asarray(track.curvatures, dtype=float)
    starts = np.asarray(track.s_start, dtype=float)
    bounds = [0.0] + list(starts[1:]) + [L]
    jumps = ([kappas[0] - kappas[-1]] + list(np.diff(kappas)) + [kappas[0] - kappas[-1]])
    keep = [i for i, j in enumerate(jumps) if j != 0.0]
    if not keep:
        return _curvature_expr(s, track)
    b = np.asarray(bounds)[keep]
    j = np.asarray(jumps)[keep]
    mids = 0.5 * (b[1:] + b[:-1])
    s_b = ca.pw_const(s_w, ca.DM(mids), ca.DM(b)) if mids.size else ca.DM(b[0])
    d_k = ca.pw_const(s_w, ca.DM(mids), ca.DM(j)) if mids.size else ca.DM(j[0])
    ramp = 0.5 * (1.0 + ca.tanh((s_w - s_b) / (2.0 * width))) - (s_w >= s_b)
    return _curvature_expr(s, track) + d_k * ramp


def _sensitivity_pattern(fx: ca.Sparsity, fu: ca.Sparsity) -> tuple[ca.Sparsity, ca.Sparsity]:
    """The entries of ``J_x = prod (I + h f_x)`` and ``J_u`` that can be nonzero, given the
    patterns of ``f_x`` and ``f_u``: the fixed point of ``J_x <- J_x + f_x J_x`` from ``I``
    and ``J_u <- J_u + f_x J_u + f_u`` from 0 (reached within ``n`` products)."""
    n = fx.size1()
    F, G = ca.DM(fx, 1.0), ca.DM(fu, 1.0)
    Jx, Ju = ca.DM(ca.Sparsity.diag(n), 1.0), ca.DM(n, fu.size2())
    for _ in range(n + 1):
        Jx_new = ca.DM(ca.sparsify(Jx + ca.mtimes(F, Jx)).sparsity(), 1.0)
        Ju_new = ca.DM(ca.sparsify(Ju + ca.mtimes(F, Ju) + G).sparsity(), 1.0)
        if Jx_new.sparsity() == Jx.sparsity() and Ju_new.sparsity() == Ju.sparsity():
            break
        Jx, Ju = Jx_new, Ju_new
    return Jx.sparsity(), Ju.sparsity()


#: Index of the steering angle in ``u``: held over a control period, so its sine and cosine are
#: the same at every sub-step (:func:`_steering_trig_hoisted`).
_DELTA = 1


def _steering_trig_hoisted(one: ca.Function) -> ca.Function:
    """A sub-step ``(z, u) -> z+`` rewritten as ``(z, [u, sin delta, cos delta]) -> z+``: every
    ``sin`` and ``cos`` of the steering angle ``u[1]`` read from the two appended entries
    instead of computed.

    The loop over the sub-steps (``fold``) hands each sub-step its own column of the held
    input, so the compiled loop took the sine and cosine of the same angle 100 times per
    period (libm's ``sincos``, ``sin`` and ``cos`` were 24 % of the track linearization,
    perf); the caller now computes them once.  Everything else is ``one``'s own algorithm
    replayed instruction by instruction (the same operations on the same operands, in the
    same order), so the results are the same numbers, bit for bit (tested against the
    plain form, :meth:`VehicleModel._sensitivity_step` with ``hoist_trig=False``)."""
    nz = one.nnz_in(0)
    z = ca.SX.sym("z", nz)
    v = ca.SX.sym("v", NU + 2)
    ins = ([z[j] for j in range(nz)], [v[j] for j in range(NU)])
    swap = {(ca.OP_SIN, 1, _DELTA): v[NU], (ca.OP_COS, 1, _DELTA): v[NU + 1]}
    work, source = {}, {}
    outs = [[ca.SX(0)] * one.nnz_out(j) for j in range(one.n_out())]
    for k in range(one.n_instructions()):
        op, i, o = one.instruction_id(k), one.instruction_input(k), one.instruction_output(k)
        if op == ca.OP_INPUT:
            work[o[0]], source[o[0]] = ins[i[0]][i[1]], (i[0], i[1])
            continue
        if op == ca.OP_OUTPUT:
            outs[o[0]][o[1]] = work[i[0]]
            continue
        if op == ca.OP_CONST:
            val = ca.SX(one.instruction_constant(k))
        elif len(i) == 1:
            val = swap.get((op, *source.get(i[0], (None, None))))
            if val is None:
                val = ca.SX.unary(op, work[i[0]])
        else:
            val = ca.SX.binary(op, work[i[0]], work[i[1]])
        work[o[0]] = val
        source.pop(o[0], None)
    return ca.Function(one.name() + "_trig", [z, v],
                       [ca.SX(one.sparsity_out(j), ca.vertcat(*outs[j]))
                        for j in range(one.n_out())])


def _over_period(one: ca.Function, z0, us, n_sub: int, hoist_trig: bool):
    """``n_sub`` sub-steps ``one`` (a ``fold``: a loop, not expanded) from ``z0`` with the
    input ``us`` held; with ``hoist_trig`` the sub-step reads the steering angle's sine and
    cosine, taken once here (:func:`_steering_trig_hoisted`)."""
    if hoist_trig:
        one = _steering_trig_hoisted(one)
        us = ca.vertcat(us, ca.sin(us[_DELTA]), ca.cos(us[_DELTA]))
    return one.fold(n_sub)(z0, ca.repmat(us, 1, n_sub))


@dataclass(frozen=True)
class LinearModel:
    """Affine discrete-time model ``x+ = A x + B u + C``."""

    A: np.ndarray
    """State matrix, shape (6, 6) (or (N, 6, 6) for a sequence)."""
    B: np.ndarray
    """Input matrix, shape (6, 2) (or (N, 6, 2))."""
    C: np.ndarray
    """Affine term, shape (6,) (or (N, 6))."""


def _stacked_affine(x, u, xn, A, B) -> LinearModel:
    """The affine models of N points from a mapped ``(x, u) -> (x+, A, B)`` CasADi call."""
    N = x.shape[0]
    A = np.asarray(A).reshape(NX, N, NX).transpose(1, 0, 2)
    B = np.asarray(B).reshape(NX, N, NU).transpose(1, 0, 2)
    C = np.asarray(xn).T - (A @ x[:, :, None])[:, :, 0] - (B @ u[:, :, None])[:, :, 0]
    return LinearModel(A, B, C)


class VehicleModel:
    """Numeric functions derived from :func:`frenet_rhs`, built once.

    Parameters
    ----------
    vehicle : VehicleParams, optional
        Vehicle parameters.
    sim : SimParams, optional
        Control period and number of Euler sub-steps.
    threads : int, optional
        Threads over which :meth:`linearize_on_track` evaluates its N points (CasADi ``map``
        with ``"thread"``); None: 1.  Each point is computed alone, so the result is
        bit-identical for any count (tested).  Compiled, the points are too cheap for
        threads to pay: measured for N = 12 on this 2-core machine, 0.84 ms on one thread
        against 0.92 on two (and a campaign already runs a worker per core).
    """

    def __init__(self, vehicle: VehicleParams | None = None, sim: SimParams | None = None,
                 threads: int | None = None):
        self.vehicle = vehicle or VehicleParams()
        self.sim = sim or SimParams()
        self.threads = int(threads) if threads is not None else 1
        if self.threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        self.dt = float(self.sim.dt)
        self.h = self.dt / int(self.sim.substeps)
        x = ca.SX.sym("x", NX)
        u = ca.SX.sym("u", NU)
        kappa = ca.SX.sym("kappa")
        self.f = ca.Function("f", [x, u, kappa], [frenet_rhs(x, u, kappa, self.vehicle)],
                             ["x", "u", "kappa"], ["xdot"])
        # Discrete model with frozen curvature: substeps Euler steps, unrolled at build time.
        xk = x
        for _ in range(int(self.sim.substeps)):
            xk = xk + self.h * frenet_rhs(xk, u, kappa, self.vehicle)
        self._F = ca.Function("F", [x, u, kappa], [xk], ["x", "u", "kappa"], ["xnext"])
        A = ca.jacobian(xk, x)
        B = ca.jacobian(xk, u)
        self._lin = ca.Function("lin", [x, u, kappa], [xk, A, B],
                                ["x", "u", "kappa"], ["xnext", "A", "B"])
        self._lin_maps: dict[int, ca.Function] = {}
        self._sim_steps: dict[int, tuple[ca.Function, object]] = {}

    # ------------------------------------------------------------------ optimizer side
    def discrete(self, x, u, kappa=0.0) -> np.ndarray:
        """One control period of the noise-free model with the curvature held at ``kappa``."""
        return np.asarray(self._F(x, u, kappa)).ravel()

    @property
    def discrete_function(self) -> ca.Function:
        """The CasADi function ``(x, u, kappa) -> x+`` behind :meth:`discrete` (for optimizers)."""
        return self._F

    def linearize(self, x, u, kappa=0.0) -> LinearModel:
        """Affine model ``x+ ~ A x + B u + C`` of one control period around ``(x, u, kappa)``.

        If ``x`` has shape (N, 6) (and ``u`` (N, 2), ``kappa`` (N,)), returns stacked matrices
        of shapes (N, 6, 6), (N, 6, 2), (N, 6), evaluated in one vectorised call.
        """
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        if x.ndim == 1:
            xn, A, B = self._lin(x, u, float(kappa))
            A = np.asarray(A)
            B = np.asarray(B)
            C = np.asarray(xn).ravel() - A @ x - B @ u
            return LinearModel(A, B, C)
        N = x.shape[0]
        kap = np.broadcast_to(np.asarray(kappa, dtype=float), (N,))
        fmap = self._lin_maps.get(N)
        if fmap is None:
            fmap = self._lin_maps[N] = self._lin.map(N)
        return _stacked_affine(x, u, *fmap(x.T, u.T, kap[None, :]))

    def linearize_on_track(self, track, x, u, boundary_width: float | None = None) -> LinearModel:
        """As :meth:`linearize` for a sequence, but with the curvature ``kappa(s)`` of ``track``
        evaluated inside every Euler sub-step (as the simulator does) instead of frozen at the
        step's start: a step that crosses a segment boundary is predicted as it is driven.

        Parameters
        ----------
        track : racepaper.track.Track
            The track.
        x : numpy.ndarray
            Linearization states, shape (N, 6), ``s`` anywhere on the track (wrapped inside).
        u : numpy.ndarray
            Linearization inputs, shape (N, 2).
        boundary_width : float, optional
            None: ``A`` and ``B`` are the exact derivatives of the simulator's step.  With the
            piecewise-constant curvature these miss the crossing of a segment boundary: moving
            ``s_k`` moves the crossing inside the step, which changes ``e_psi`` and ``s`` at
            its end (``d e_psi+ / d s_k = -1.03`` against 0 at the l_shape's curvature reversal,
            where a 3 cm shift changes ``e_psi+`` by -0.032).  A width [m] takes ``A`` and
            ``B`` through the same sub-steps with each jump of ``kappa`` replaced by a logistic
            ramp of that scale (same heading change across the boundary); 0.005 predicts that
            shift as -0.030.  The value ``A x + B u + C`` at the linearization point is the
            simulator's step either way.

        Returns
        -------
        LinearModel
            Stacked (N, 6, 6), (N, 6, 2), (N, 6).  Built once per (track, N, width), cached.
        """
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        N = x.shape[0]
        return _stacked_affine(x, u, *self._track_lin_buffered(track, N, boundary_width)(x.T, u.T))

    def prepare_track_linearization(self, track, N: int,
                                    boundary_width: float | None = None) -> None:
        """Build (and compile, :mod:`racepaper.codegen`) the function behind
        :meth:`linearize_on_track` for ``N`` points now, so that no solve pays for it."""
        self._track_lin_buffered(track, int(N), boundary_width)

    def _track_lin_buffered(self, track, N: int, width: float | None = None) -> BufferedFunction:
        """:meth:`_track_lin_function` on preallocated buffers (one per model and size)."""
        key = ("lin_buffered", id(track), N, width)
        cached = self._sim_steps.get(key)
        if cached is not None and cached[1] is track:
            return cached[0]
        fn = BufferedFunction(self._track_lin_function(track, N, width))
        self._sim_steps[key] = (fn, track)
        return fn

    def _track_lin_function(self, track, N: int, width: float | None = None) -> ca.Function:
        key = ("lin", id(track), N, width)
        cached = self._sim_steps.get(key)
        if cached is not None and cached[1] is track:
            return cached[0]
        base = self._sim_steps.get(("lin", id(track), width))
        if base is None or base[1] is not track:
            lin = compiled(self._sensitivity_step(track, width))
            self._sim_steps[("lin", id(track), width)] = base = (lin, track)
        fn = base[0].map(N, "thread", self.threads) if self.threads > 1 else base[0].map(N)
        self._sim_steps[key] = (fn, track)
        return fn

    # ------------------------------------------------------------------ simulator side
    def sim_step_function(self, track) -> ca.Function:
        """Compiled simulator step for ``track``: ``(xg, u) -> xg+`` over one control period.

        ``xg = [vx, vy, wz, epsi, s, ey, X, Y, psi]``.  The curvature is evaluated from ``s``
        inside each of the 1 ms Euler sub-steps, so segment changes inside a period are exact
        to the sub-step.  Built once per track (cached on the model) and compiled to C
        (:func:`racepaper.codegen.compiled`: the same numbers, bit for bit).
        """
        key = id(track)
        cached = self._sim_steps.get(key)
        if cached is not None and cached[1] is track:
            return cached[0]
        fn = compiled(self._sim_step_sx(track))
        self._sim_steps[key] = (fn, track)  # holding the track keeps its id() unique
        return fn

    def _sensitivity_step(self, track, width: float | None,
                          structured: bool = True, hoist_trig: bool = True) -> ca.Function:
        """``(x, u) -> (x+, A, B)`` over one control period: the simulator's sub-steps with the
        sensitivities carried along (forward-mode differentiation written out).

        Each 1 ms sub-step maps ``(x, J_x, J_u)`` to ``(x + h f, J_x + h f_x J_x,
        J_u + h (f_x J_u + f_u))`` with ``f_x, f_u`` the exact Jacobians of
        :func:`frenet_rhs`; ``x+`` is the simulator's step (the same operations as
        :meth:`sim_step_function`, bit for bit, tested).  With a ``width``, ``J`` is carried
        along a second trajectory whose curvature has its jumps ramped
        (:func:`_smooth_curvature_expr`), as :meth:`linearize_on_track` documents.  The
        sub-steps stay a loop (``fold``, not expanded): compiled, the code is ~1,000
        instructions run 100 times instead of 79,000 in a row, 0.44 ms for 12 points instead
        of 0.69 and a 0.3 s compilation instead of 8 s (measured, m_shape_icra2022).
        ``fold`` keeps only the last sub-step's result where ``mapaccum`` kept all 100 and
        copied each: 7.5 % fewer instructions per linearization (callgrind, 3,000 points
        of 10-point linearizations: 653 -> 604 million in the function and libm), the same
        operations on the same values otherwise (bit for bit, tested).

        ``structured``: ``J_x`` and ``J_u`` carry only the entries that can be nonzero
        (:func:`_sensitivity_pattern`: the speeds do not depend on ``e_psi, s, e_y``, so a
        quarter of ``J_x`` stays 0), and the products skip the rest: the same sums without
        their exact-zero terms, so the same numbers, bit for bit (tested against
        ``structured=False``, the dense matrices), 10 % faster (12 points on
        m_shape_icra2022: 0.32 -> 0.28 ms, with the boundary ramp 0.50 -> 0.46).

        ``hoist_trig``: the steering angle's sine and cosine taken once per period, not at
        each sub-step (:func:`_steering_trig_hoisted`; the same numbers, bit for bit)."""
        x = ca.SX.sym("x", NX)
        u = ca.SX.sym("u", NU)
        f = frenet_rhs(x, u, _curvature_expr(x[4], track), self.vehicle)
        x_next = x + self.h * f
        if width:
            xr = ca.SX.sym("xr", NX)          # the trajectory the derivatives follow
            fr = frenet_rhs(xr, u, _smooth_curvature_expr(xr[4], track, width), self.vehicle)
            states, nexts, src = [x, xr], [x_next, xr + self.h * fr], xr
        else:
            fr, states, nexts, src = f, [x], [x_next], x
        fx, fu = ca.jacobian(fr, src), ca.jacobian(fr, u)
        if structured:
            sp_x, sp_u = _sensitivity_pattern(fx.sparsity(), fu.sparsity())
        else:
            sp_x, sp_u = ca.Sparsity.dense(NX, NX), ca.Sparsity.dense(NX, NU)
        Jx = ca.SX.sym("Jx", sp_x)
        Ju = ca.SX.sym("Ju", sp_u)
        Jx_next = ca.project(Jx + self.h * ca.mtimes(fx, Jx), sp_x)
        Ju_next = ca.project(Ju + self.h * (ca.mtimes(fx, Ju) + fu), sp_u)
        z = ca.vertcat(*states, Jx.nz[:], Ju.nz[:])
        z_next = ca.vertcat(*nexts, Jx_next.nz[:], Ju_next.nz[:])
        one = ca.Function("sens1", [z, u], [z_next])
        n_sub = int(self.sim.substeps)
        xs = ca.MX.sym("x", NX)
        us = ca.MX.sym("u", NU)
        eye = ca.DM(ca.Sparsity.diag(NX), 1.0)
        z0 = ca.vertcat(*([xs] * len(states)), ca.DM(ca.project(eye, sp_x).nz[:]),
                        ca.MX.zeros(sp_u.nnz()))
        zN = _over_period(one, z0, us, n_sub, hoist_trig)
        off = NX * len(states)
        A = ca.densify(ca.MX(sp_x, zN[off:off + sp_x.nnz()]))
        B = ca.densify(ca.MX(sp_u, zN[off + sp_x.nnz():]))
        return ca.Function("lin_track", [xs, us], [zN[:NX], A, B], ["x", "u"],
                           ["x_next", "A", "B"])

    def _sim_step_sx(self, track) -> ca.Function:
        """The function behind :meth:`sim_step_function` (the sub-steps a ``fold`` loop)."""
        key = ("sx", id(track))
        cached = self._sim_steps.get(key)
        if cached is not None and cached[1] is track:
            return cached[0]
        fn = self._euler_step(lambda s: _curvature_expr(s, track))
        self._sim_steps[key] = (fn, track)
        return fn

    def _euler_step(self, kappa, hoist_trig: bool = True) -> ca.Function:
        """One control period of 1 ms Euler sub-steps with the curvature ``kappa(s)``
        (``hoist_trig`` as :meth:`_sensitivity_step`)."""
        xg = ca.SX.sym("xg", NXG)
        u = ca.SX.sym("u", NU)
        xdot = ca.vertcat(frenet_rhs(xg[:NX], u, kappa(xg[4]), self.vehicle),
                          global_rhs(xg[:NX], xg[8]))
        one = ca.Function("euler1", [xg, u], [xg + self.h * xdot])
        xs = ca.MX.sym("xg", NXG)
        us = ca.MX.sym("u", NU)
        out = _over_period(one, xs, us, int(self.sim.substeps), hoist_trig)
        # not expanded: the sub-steps stay a loop (compiled: small code, fast to build; the
        # same operations in the same order as the expanded form, bit for bit, tested)
        return ca.Function("sim_step", [xs, us], [out], ["xg", "u"], ["xg_next"])
