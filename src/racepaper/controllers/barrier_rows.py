"""The condensed MPC-CBF's barrier rows of one SQP iteration as one compiled function.

Each SQP iteration of :class:`racepaper.controllers.mpc_cbf_condensed.CondensedSQPBackend`
linearizes eq. (8)'s CBF rows ``h_i(x_{k+1}) - gamma w_ki h_i(x_k) >= 0`` at its iterate
(:meth:`racepaper.controllers.mpc_cbf.MPCCBF._barrier_lin`) and writes them in the inputs
through ``X = X0 + S U``.  In numpy that is some forty small array operations per iteration,
a third of a solve with three opponents (measured on the safety and cluster sets' recorded
solves: 55 us of each iteration's 100 us outside DAQP).  :func:`barrier_rows_function` is the
same arithmetic as one CasADi function, compiled (:mod:`racepaper.codegen`): every element is
the numpy expression written out in numpy's order of operations (elementwise only, no sums
reordered, no FMA), so the rows are the same numbers, bit for bit (tested against
``_barrier_lin`` and the numpy form of the rows; a switched-off opponent's rows are zeros
either way, +0.0 where numpy's products gave -0.0, and freed).  The products with the dense matrices
(``cu @ T``, DAQP) stay in numpy and DAQP.

:class:`BarrierRows` holds one such function per problem size on preallocated buffers: the
step's constants are written once per solve, the iterate at each iteration.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..codegen import BufferedFunction, compiled
from ..params import NU

__all__ = ["barrier_rows_function", "BarrierRows"]


def barrier_rows_function(N: int, M: int) -> ca.Function:
    """The barrier rows of one SQP iteration for ``N`` steps and ``M`` opponents.

    Inputs (CasADi shapes; the numpy arrays of :class:`BarrierRows` in brackets):
    ``s``, ``e`` (N+1, 1): the iterate's ``s`` and ``e_y`` at ``x_0 .. x_N``; ``W`` (M, N)
    [(N, M)]: its ``omega``; ``rho2``, ``r2`` (M, N+1) [(N+1, M)]: the barrier's shape;
    ``ods``, ``oey``, ``oc`` (N+1, M) [(M, N+1)]: the opponents' predicted ``ds``, ``e_y``
    and metric factor; ``s0``, ``e0`` (N+1, 1): the free response's ``s`` and ``e_y``
    (``x_0`` first); ``Ss``, ``Se`` (2N, N) [(N, 2N)]: the rows of ``s`` and ``e_y`` of the
    input sensitivity ``S``; ``on`` (M, 1): 1 for a guarded opponent, 0 for a switched-off
    one (its gradients 0, as ``_barrier_lin`` sets them); ``d_w`` (N M, 1): the scale of the
    omega columns; ``gamma``, ``zero`` (1, 1): the CBF rate and a 0 (``_barrier_lin``'s
    zero gradients at ``x_0`` enter the sums as the products numpy forms with them).

    Outputs: ``cu`` (2N, N M) [(N M, 2N)]: the rows' coefficients on the inputs; ``gw``
    (N M, 1): on omega; ``gwd``: ``gw / d_w``; ``lo`` (N M, 1): the rows' lower bounds
    before absent opponents are freed and the bounds clipped.  Row ``k M + i`` is step ``k``
    and opponent ``i``."""
    s, e = ca.SX.sym("s", N + 1), ca.SX.sym("e", N + 1)
    W = ca.SX.sym("W", M, N)
    rho2, r2 = ca.SX.sym("rho2", M, N + 1), ca.SX.sym("r2", M, N + 1)
    ods, oey, oc = (ca.SX.sym(n, N + 1, M) for n in ("ods", "oey", "oc"))
    s0, e0 = ca.SX.sym("s0", N + 1), ca.SX.sym("e0", N + 1)
    Ss, Se = ca.SX.sym("Ss", NU * N, N), ca.SX.sym("Se", NU * N, N)
    on = ca.SX.sym("on", M)
    d_w = ca.SX.sym("d_w", N * M)
    gam, zero = ca.SX.sym("gamma"), ca.SX.sym("zero")
    nuv = NU * N
    # _barrier_lin, element by element (numpy's left-to-right order)
    h, dhs, dhe = {}, {}, {}
    for k in range(N + 1):
        for i in range(M):
            ocv = oc[k, i]
            oc2 = ocv * ocv
            ds = s[k] - ods[k, i]
            de = e[k] - oey[k, i]
            h[k, i] = rho2[i, k] * oc2 * ds * ds + de * de - r2[i, k]
            dhs[k, i] = 2.0 * rho2[i, k] * oc2 * ds
            dhe[k, i] = 2.0 * de
    mgam = -gam
    cu = [[None] * (N * M) for _ in range(nuv)]
    gw_out, gwd_out, lo_out = [], [], []
    for k in range(N):
        for i in range(M):
            r = k * M + i
            gW = gam * W[i, k]
            if k == 0:
                g0s = g0e = zero                       # x_0 is not a variable
            else:
                g0s, g0e = (-gW) * dhs[k, i], (-gW) * dhe[k, i]
            g1s, g1e = dhs[k + 1, i], dhe[k + 1, i]
            gw = mgam * h[k, i]
            gval = h[k + 1, i] - gW * h[k, i]
            # a switched-off opponent: its gradients 0 (its rows are freed by the caller)
            g1s, g1e, g0s, g0e, gw = (ca.SX.binary(ca.OP_IF_ELSE_ZERO, on[i], g)
                                      for g in (g1s, g1e, g0s, g0e, gw))
            for j in range(nuv):
                c = g1s * Ss[j, k] + g1e * Se[j, k]
                if k > 0:
                    c = c + (g0s * Ss[j, k - 1] + g0e * Se[j, k - 1])
                cu[j][r] = c
            D4n, D5n = s[k + 1] - s0[k + 1], e[k + 1] - e0[k + 1]
            D4, D5 = s[k] - s0[k], e[k] - e0[k]
            lo_out.append(g1s * D4n + g1e * D5n + g0s * D4 + g0e * D5 + gw * W[i, k] - gval)
            gw_out.append(gw)
            gwd_out.append(gw / d_w[r])
    cu_m = ca.vertcat(*[ca.horzcat(*row) for row in cu])
    return ca.Function(f"barrier_rows_{N}_{M}",
                       [s, e, W, rho2, r2, ods, oey, oc, s0, e0, Ss, Se, on, d_w, gam, zero],
                       [cu_m, ca.vertcat(*gw_out), ca.vertcat(*gwd_out), ca.vertcat(*lo_out)],
                       ["s", "e", "W", "rho2", "r2", "ods", "oey", "oc", "s0", "e0", "Ss", "Se",
                        "on", "d_w", "gamma", "zero"], ["cu", "gw", "gwd", "lo"])


class BarrierRows:
    """:func:`barrier_rows_function` compiled, on preallocated buffers, for one problem size.

    :meth:`set_step` writes a solve's constants; :meth:`rows` writes an iterate, evaluates
    and returns the outputs as views of the buffers (valid until the next :meth:`rows`)."""

    def __init__(self, N: int, M: int):
        self.N, self.M = int(N), int(M)
        self._fn = BufferedFunction(compiled(barrier_rows_function(self.N, self.M)))
        (self._s, self._e, self._W, self._rho2, self._r2, self._ods, self._oey, self._oc,
         self._s0, self._e0, self._Ss, self._Se, self._on, self._dw, self._gam,
         self._zero) = self._fn.inputs
        self._zero[0] = 0.0
        nw, nuv = self.N * self.M, NU * self.N
        fn = self._fn.function
        if not all(fn.sparsity_out(i).is_dense() for i in range(fn.n_out())):
            raise RuntimeError(f"{fn.name()}: an output is not dense")
        cu, gw, gwd, lo = self._fn.outputs
        self.cu = cu.reshape(nw, nuv)           # row k M + i, C order
        self.gw, self.gwd, self.lo = gw, gwd, lo

    def set_step(self, ods, oey, oc, X0p, Ss, Se, on, d_w, gamma: float) -> None:
        """The solve's constants: the opponents' predictions ``ods, oey, oc`` (M, N+1), the
        free response ``X0p`` (N+1, 6), the sensitivity rows ``Ss, Se`` (N, 2N), ``on`` (M,)
        bool, ``d_w`` (N M,), ``gamma``."""
        self._ods[:] = ods.ravel()
        self._oey[:] = oey.ravel()
        self._oc[:] = oc.ravel()
        self._s0[:] = X0p[:, 4]
        self._e0[:] = X0p[:, 5]
        self._Ss[:] = Ss.ravel()
        self._Se[:] = Se.ravel()
        self._on[:] = on
        self._dw[:] = d_w
        self._gam[0] = gamma

    def rows(self, Xp, Wb, rho2, r2):
        """The rows at the iterate ``Xp`` (N+1, 6), ``Wb`` (N, M) with the shape ``rho2, r2``
        (floats or arrays broadcasting to (N+1, M)): ``(cu, gw, gwd, lo)``, views."""
        N1, M = self.N + 1, self.M
        self._s[:] = Xp[:, 4]
        self._e[:] = Xp[:, 5]
        self._W[:] = Wb.ravel()
        self._rho2.reshape(N1, M)[:] = rho2
        self._r2.reshape(N1, M)[:] = r2
        self._fn.evaluate()
        return self.cu, self.gw, self.gwd, self.lo
