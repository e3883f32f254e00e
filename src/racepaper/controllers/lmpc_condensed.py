"""The LMPC's default QP form (``LMPCParams.qp_solver = "daqp"``): the QP of
:class:`racepaper.controllers.lmpc.LMPC` with the states eliminated through the LTV model,
scaled so that DAQP's Hessian is the identity, and solved by DAQP hot-started from its last
working set (:class:`CondensedLMPCQP`).  The sparse form on PIQP or OSQP stays in
:mod:`racepaper.controllers.lmpc` (``qp_solver = "piqp"`` / ``"osqp"``).

The problem is that of the sparse form with two differences, both measured against PIQP on
the LMPC's QPs of closed-loop races (``docs/history.md``, "The LMPC's QP on DAQP"):

- the safe-set multipliers ``lambda`` get the quadratic weight
  :attr:`racepaper.params.LMPCParams.lambda_reg` instead of the sparse form's ``1e-8``: DAQP is
  a dual method and needs a positive definite Hessian, and its primal tolerance (1e-6) acts on
  the scaled variables ``sqrt(reg) lambda``; at ``1e-8`` a multiplier could come out at -0.01;
- the sparse form's ``1e-8`` weight on the states (there only to make its Hessian strictly
  convex) is dropped.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.linalg import lapack as _lapack

from ..params import NU, NX
from ..qp import DAQPWorkspace
from .base import condense

__all__ = ["CondensedLMPCQP"]

_INF = 1e30          # DAQP's infinity
_EQUALITY = 5        # DAQP's sense flags: active (1) + immutable (4)


class CondensedLMPCQP:
    """The LMPC's QP in the inputs, multipliers and slacks, on DAQP; built once, re-solved.

    Variables ``w = [U (2N), lambda (M), sigma (6), eps (N)]``; the states are
    ``X = X0 + S U`` (:func:`racepaper.controllers.base.condense`, once per solve).  Their
    Hessian is constant (the inputs' block holds only input and rate weights), so DAQP is given
    the QP in the scaled variables ``v = [L^T U, d w_rest]`` with ``L L^T`` the inputs' block and
    ``d^2`` the diagonal of the rest: its Hessian is the identity at every solve and DAQP never
    factors it.  Simple bounds stay on ``lambda >= 0`` and ``eps >= 0``; the input bounds (with
    the trust region) become ``2N`` general rows, then come the terminal equalities
    ``x_N - SS lambda - sigma = 0`` (6), the speed rows (N), the lateral rows below and above
    (N each) and ``sum lambda = 1``.

    DAQP starts each solve from the last one's working set.  The safe set's points move along
    the laps from step to step, so each multiplier is given the slot of its point's index
    modulo ``n_points`` (``order`` of :meth:`solve`): a point keeps its slot, and its bound's
    place in the working set, while it stays in the window.

    Parameters
    ----------
    P : scipy.sparse matrix
        The sparse form's Hessian (:meth:`racepaper.controllers.lmpc.LMPC._build_qp`), from
        which the inputs', slacks' and margins' blocks are taken.
    layout : tuple of int
        ``(N, M, iu, il, isg, ie)``: horizon, multipliers, and where the inputs, ``lambda``,
        ``sigma`` and ``eps`` start in the sparse variables (the states ``x_1..x_N`` first).
    q_eps : numpy.ndarray
        The linear weight on ``eps``, shape (N,).
    limits : racepaper.params.Limits
        The speed bounds.
    lambda_reg : float
        The quadratic weight on ``lambda`` (:attr:`racepaper.params.LMPCParams.lambda_reg`).
    max_iter : int
        DAQP's iteration cap (:attr:`racepaper.params.LMPCParams.daqp_max_iter`).
    """

    def __init__(self, P, layout, q_eps, limits, lambda_reg: float, max_iter: int = 1000):
        N, M, iu, il, isg, ie = (int(v) for v in layout)
        if iu != NX * N or il != iu + NU * N or isg != il + M or ie != isg + NX:
            raise ValueError(f"CondensedLMPCQP: the layout {layout} is not [x | u | lambda | "
                             f"sigma | eps]")
        if not lambda_reg > 0:
            raise ValueError(f"LMPCParams.lambda_reg must be > 0 (DAQP needs a positive "
                             f"definite Hessian), got {lambda_reg!r}")
        self.N, self.M = N, M
        nuv = NU * N
        self.n = n = nuv + M + NX + N
        Pd = P.toarray()
        if not np.array_equal(Pd, Pd.T):
            raise ValueError("CondensedLMPCQP needs the full (symmetric) Hessian P")
        Pw = Pd[iu:, iu:]                               # [u | lambda | sigma | eps]
        H_uu = Pw[:nuv, :nuv]
        rest = np.diag(Pw)[nuv:].copy()
        off = Pw.copy()
        off[:nuv, :nuv] = 0.0
        off[np.diag_indices(n)] = 0.0
        if np.count_nonzero(off) or np.count_nonzero(Pd[:iu, iu:]):
            raise ValueError("CondensedLMPCQP needs the multipliers and slacks uncoupled, "
                             "with a diagonal weight, and no state-input cross terms")
        rest[:M] = lambda_reg
        if np.any(rest <= 0):
            raise ValueError("CondensedLMPCQP needs a positive weight on sigma and eps")
        Lc, info_c = _lapack.dpotrf(H_uu, lower=1)
        Linv, info_i = _lapack.dtrtri(Lc, lower=1)
        if info_c or info_i:
            raise np.linalg.LinAlgError("the LMPC's input Hessian is not positive definite")
        self._T = np.ascontiguousarray(Linv.T)          # U = T v_U, T^T H_uu T = I
        self._d = d = np.sqrt(rest)
        # the general rows: inputs, terminal, speed, lateral below, lateral above, sum
        self._r_t = nuv
        self._r_v = nuv + NX
        self._r_lo = self._r_v + N
        self._r_hi = self._r_lo + N
        self._r_s = self._r_hi + N
        self.m_gen = self._r_s + 1
        Av = np.zeros((self.m_gen, n))
        Av[:nuv, :nuv] = self._T
        jl, js, je = nuv, nuv + M, nuv + M + NX         # lambda, sigma, eps in v
        Av[self._r_t:self._r_v, js:je] = -np.eye(NX) / d[M:M + NX]
        Av[self._r_lo:self._r_hi, je:] = np.eye(N) / d[M + NX:]
        Av[self._r_hi:self._r_s, je:] = -np.eye(N) / d[M + NX:]
        Av[self._r_s, jl:js] = 1.0 / d[:M]
        self._Av = Av
        self._S_rows = np.empty((NX + 3 * N, nuv))       # the rows' input part before T
        self._bl = np.empty(n + self.m_gen)
        self._bu = np.empty(n + self.m_gen)
        bl, bu = self._bl, self._bu
        bl[:n], bu[:n] = -_INF, _INF
        bl[jl:js] = 0.0                                  # lambda >= 0
        bl[je:n] = 0.0                                   # eps >= 0
        g = n                                            # the general rows' bounds
        bu[g + self._r_lo:g + self._r_hi] = _INF          # lateral below: e_y ... >= (per solve)
        bl[g + self._r_hi:g + self._r_s] = -_INF         # lateral above: e_y ... <= (per solve)
        bl[g + self._r_s] = bu[g + self._r_s] = 1.0      # sum lambda = 1
        self._sense = np.zeros(n + self.m_gen, dtype=np.int32)
        self._sense[g + self._r_t:g + self._r_v] = _EQUALITY
        self._sense[g + self._r_s] = _EQUALITY
        self._f = np.zeros(n)
        self._f[je:] = np.asarray(q_eps, float) / d[M + NX:]
        self._vx = (float(limits.vx_min), float(limits.vx_max))
        if int(max_iter) < 1:
            raise ValueError(f"LMPCParams.daqp_max_iter must be >= 1, got {max_iter!r}")
        self._ws = DAQPWorkspace(iter_limit=int(max_iter))

    def reset(self) -> None:
        """Forget DAQP's working set: the next solves are those of a new instance."""
        self._ws.reset()

    def solve(self, A, B, C, x0, SS, Q, q_weight, q_u0, u_lo, u_hi, c, lateral, order=None):
        """Solve from ``x0`` with the LTV model ``(A, B, C)`` and the safe set ``(SS, Q)``.

        Parameters
        ----------
        A, B, C : numpy.ndarray
            The LTV model, shapes (N, 6, 6), (N, 6, 2), (N, 6).
        x0 : numpy.ndarray
            The state (lap-relative ``s``), shape (6,).
        SS, Q : numpy.ndarray
            Safe-set points (M, 6) and their cost-to-go (M,).
        q_weight : float
            Weight of the cost-to-go.
        q_u0 : numpy.ndarray
            Linear cost on the first input (its rate term against the last applied input).
        u_lo, u_hi : numpy.ndarray
            Input bounds (2N,), the trust region included.
        c : numpy.ndarray or None
            The lateral rows' ``e_psi`` coefficients (N,) (the footprint), None: 0.
        lateral : float or numpy.ndarray
            The lateral bound on ``e_y -/+ c e_psi`` (scalar or (N,)).
        order : numpy.ndarray, optional
            The multipliers' slots: slot ``i`` holds the point ``order[i]`` of ``SS``.

        Returns
        -------
        z : numpy.ndarray or None
            The solution in the sparse form's variables ``[x_1..x_N, U, lambda, sigma,
            eps]`` (None if DAQP failed).
        info : dict
            ``success``, ``status``, ``solve_time`` (this whole call), ``nit``, ``cost``.
        """
        t0 = time.perf_counter()
        N, M, n = self.N, self.M, self.n
        nuv = NU * N
        if order is not None:
            SS, Q = SS[order], Q[order]
        X0, S = condense(A, B, C, x0)
        T, d, Av, bl, bu = self._T, self._d, self._Av, self._bl, self._bu
        Sv, Sp, Se = S[0::NX], S[3::NX], S[5::NX]
        if c is None:
            c = np.zeros(N)
        Sr = self._S_rows
        Sr[:NX] = S[-NX:]
        Sr[NX:NX + N] = Sv
        Sr[NX + N:NX + 2 * N] = Se - c[:, None] * Sp
        Sr[NX + 2 * N:] = Se + c[:, None] * Sp
        Av[self._r_t:self._r_s, :nuv] = Sr @ T
        Av[self._r_t:self._r_v, nuv:nuv + M] = -SS.T / d[:M]
        g = n
        bl[g:g + nuv] = u_lo
        bu[g:g + nuv] = u_hi
        bl[g + self._r_t:g + self._r_v] = bu[g + self._r_t:g + self._r_v] = -X0[-1]
        bl[g + self._r_v:g + self._r_lo] = self._vx[0] - X0[:, 0]
        bu[g + self._r_v:g + self._r_lo] = self._vx[1] - X0[:, 0]
        bl[g + self._r_lo:g + self._r_hi] = -lateral - (X0[:, 5] - c * X0[:, 3])
        bu[g + self._r_hi:g + self._r_s] = lateral - (X0[:, 5] + c * X0[:, 3])
        f = self._f
        f[:nuv] = T[:NU].T @ q_u0                       # T^T f_U, f_U nonzero on u_0 only
        f[nuv:nuv + M] = q_weight * Q / d[:M]
        v, info = self._ws.solve(lambda: (np.eye(n), f, Av, bu, bl, self._sense),
                                 f=f, A=Av, bupper=bu, blower=bl)
        if v is None:
            info["solve_time"] = time.perf_counter() - t0
            return None, info
        U = T @ v[:nuv]
        z = np.empty(NX * N + n)
        z[:NX * N] = X0.reshape(-1) + S @ U
        z[NX * N:NX * N + nuv] = U
        rest = v[nuv:] / d
        if order is not None:
            z[NX * N + nuv + order] = rest[:M]
        else:
            z[NX * N + nuv:NX * N + nuv + M] = rest[:M]
        z[NX * N + nuv + M:] = rest[M:]
        info["solve_time"] = time.perf_counter() - t0
        return z, info
