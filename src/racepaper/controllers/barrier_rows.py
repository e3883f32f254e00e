"""The condensed MPC-CBF's barrier rows of one SQP iteration as one compiled function.

Each SQP iteration of :class:`racepaper.controllers.mpc_cbf_condensed.CondensedSQPBackend`
linearizes eq. (8)'s CBF rows ``h_i(x_{k+1}) - gamma w_ki h_i(x_k) >= 0`` at its iterate
(:meth:`racepaper.controllers.mpc_cbf.MPCCBF._barrier_lin`) and writes them in the inputs
through ``X = X0 + S U``.  In numpy that is some forty small array operations per iteration,
a third of a solve with three opponents (measured on the safety and cluster sets' recorded
solves: 55 us of each iteration's 75 us outside DAQP).  :func:`barrier_rows_function` is the
same arithmetic as one CasADi function, compiled (:mod:`racepaper.codegen`): every element is
the numpy expression written out in numpy's order of operations (elementwise only, no sums
reordered, no FMA), so the rows are the same numbers, bit for bit (tested against
``_barrier_lin`` and the numpy form of the rows).  The products with the dense matrices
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
    and opponent ``i``.

    Three small functions mapped (loops in C): the barrier at each point ``(k, i)``, each
    row's gradients and bound, each row's coefficients; the code and its compilation stay
    small whatever ``N`` and ``M`` (written out, six opponents took 8 s to compile)."""
    nw, nuv = N * M, NU * N
    x = {n: ca.SX.sym(n) for n in ("s", "e", "ods", "oey", "oc", "rho2", "r2")}
    # the barrier and its gradients at one point (k, i), numpy's left-to-right order
    oc2 = x["oc"] * x["oc"]
    ds, de = x["s"] - x["ods"], x["e"] - x["oey"]
    point = ca.Function("barrier_point", list(x.values()),
                        [x["rho2"] * oc2 * ds * ds + de * de - x["r2"],
                         2.0 * x["rho2"] * oc2 * ds, 2.0 * de])
    # one row (k, i): its gradients (0 for a switched-off car), the scaled omega entry and
    # the lower bound, from the point values at k and k+1 and the iterate's deviation from
    # the free response there; at k = 0 the gradients on x_0 are the 0 numpy multiplies
    y = {n: ca.SX.sym(n) for n in ("gamma", "w", "h0", "h1", "dhs0", "dhe0", "dhs1", "dhe1",
                                   "on", "d4", "d5", "d4n", "d5n", "d_w", "zero")}
    gW = y["gamma"] * y["w"]
    rows = []
    for first in (True, False):
        g0s, g0e = ((y["zero"], y["zero"]) if first
                    else ((-gW) * y["dhs0"], (-gW) * y["dhe0"]))
        g1s, g1e, g0s, g0e, gw = (ca.SX.binary(ca.OP_IF_ELSE_ZERO, y["on"], g) for g in
                                  (y["dhs1"], y["dhe1"], g0s, g0e, (-y["gamma"]) * y["h0"]))
        gval = y["h1"] - gW * y["h0"]
        lo = (g1s * y["d4n"] + g1e * y["d5n"] + g0s * y["d4"] + g0e * y["d5"] + gw * y["w"]
              - gval)
        rows.append(ca.Function("barrier_row", list(y.values()),
                                [ca.vertcat(g1s, g1e, g0s, g0e), gw, gw / y["d_w"], lo]))
    # the coefficients on the inputs: g1 . (S_s, S_e)_k (+ g0 . (S_s, S_e)_{k-1})
    g = ca.SX.sym("g", 4)
    ss1, se1, ss0, se0 = (ca.SX.sym(n, nuv) for n in ("ss1", "se1", "ss0", "se0"))
    coef = [ca.Function("barrier_coef0", [g, ss1, se1], [g[0] * ss1 + g[1] * se1]),
            ca.Function("barrier_coef", [g, ss1, se1, ss0, se0],
                        [g[0] * ss1 + g[1] * se1 + (g[2] * ss0 + g[3] * se0)])]
    names = ["s", "e", "W", "rho2", "r2", "ods", "oey", "oc", "s0", "e0", "Ss", "Se", "on",
             "d_w", "gamma", "zero"]
    shapes = [(N + 1, 1), (N + 1, 1), (M, N), (M, N + 1), (M, N + 1), (N + 1, M), (N + 1, M),
              (N + 1, M), (N + 1, 1), (N + 1, 1), (nuv, N), (nuv, N), (M, 1), (nw, 1), (1, 1),
              (1, 1)]
    a = {n: ca.MX.sym(n, *sh) for n, sh in zip(names, shapes)}

    def row_vector(v, idx):
        """Entries ``idx`` (column-major) of ``v`` as a row (a mapped input)."""
        return ca.reshape(v[idx], 1, len(idx))

    # the points (k, i), k = 0..N, in the order k M + i
    kk = [k for k in range(N + 1) for _ in range(M)]
    ii = [i for _ in range(N + 1) for i in range(M)]
    hv, dhs, dhe = point.map(len(kk))(
        row_vector(a["s"], kk), row_vector(a["e"], kk),
        *(row_vector(a[n], [k + i * (N + 1) for k, i in zip(kk, ii)])
          for n in ("ods", "oey", "oc")),
        *(row_vector(a[n], [i + k * M for k, i in zip(kk, ii)]) for n in ("rho2", "r2")))
    D4, D5 = a["s"] - a["s0"], a["e"] - a["e0"]
    outs = [[], [], [], []]
    for first, ks in ((True, [0]), (False, list(range(1, N)))):
        if not ks:
            continue
        r = [k * M + i for k in ks for i in range(M)]           # the rows
        rk = [k for k in ks for _ in range(M)]
        ri = [i for _ in ks for i in range(M)]
        n = len(r)
        at = (lambda v, sh: ca.reshape(v[:, [p + sh * M for p in r]], 1, n))
        G, gw, gwd, lo = rows[0 if first else 1].map(n)(
            ca.repmat(a["gamma"], 1, n), row_vector(a["W"], [i + k * M for k, i in zip(rk, ri)]),
            at(hv, 0), at(hv, 1), at(dhs, 0), at(dhe, 0), at(dhs, 1), at(dhe, 1),
            row_vector(a["on"], ri), row_vector(D4, rk), row_vector(D5, rk),
            row_vector(D4, [k + 1 for k in rk]), row_vector(D5, [k + 1 for k in rk]),
            row_vector(a["d_w"], r), ca.repmat(a["zero"], 1, n))
        cargs = [G, a["Ss"][:, rk], a["Se"][:, rk]]
        if not first:
            cargs += [a["Ss"][:, [k - 1 for k in rk]], a["Se"][:, [k - 1 for k in rk]]]
        for lst, v in zip(outs, (coef[0 if first else 1].map(n)(*cargs), gw, gwd, lo)):
            lst.append(v)
    cu, gw, gwd, lo = (ca.horzcat(*v) for v in outs)
    return ca.Function(f"barrier_rows_{N}_{M}", [a[n] for n in names],
                       [cu, gw.T, gwd.T, lo.T], names, ["cu", "gw", "gwd", "lo"])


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
