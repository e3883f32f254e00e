"""The MPC-CBF's SQP problems (:class:`SQPProblem`: the cost and the variable layout of one
SQP iteration's QP, shared by both QP forms) and the sparse form on OSQP
(``MPCCBFParams.qp_solver = "osqp"``): :class:`SparseSQPBackend`.  The condensed form on DAQP
(the default) is :class:`racepaper.controllers.mpc_cbf_condensed.CondensedSQPBackend`, the
CasADi ``nlpsol`` ones :class:`racepaper.controllers.mpc_cbf_nlp.NLPBackend`; each is built
by :class:`racepaper.controllers.mpc_cbf.MPCCBF` for its ``params`` and reads the controller's
settings and barrier helpers through :class:`Backend`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..params import NU, NX
from ..qp import DAQPWorkspace, SparseQP

__all__ = ["Backend", "SQPProblem", "sqp_problem", "SparseSQPBackend"]


class Backend:
    """What every MPC-CBF backend shares: the controller it solves for, whose settings
    (``params``, ``N``, ``limits``, ``track``, ``vehicle``) and barrier helpers
    (``_barrier_lin``, ``_barrier_shape``, ``_cbf_values``) it reads at each call (so a
    changed ``params`` is seen), and the interface ``build(M) -> problem``,
    ``solve(problem, x0, lin, ref, ods, oey, oc, actv, ur, u_prev, grow) -> (u, omega, X,
    info)`` (``grow``: the barrier's growth for
    predicted opponents, :meth:`racepaper.controllers.mpc_cbf.MPCCBF._shape`, or None)."""

    def __init__(self, ctrl):
        self.ctrl = ctrl

    params = property(lambda self: self.ctrl.params)
    N = property(lambda self: self.ctrl.N)
    limits = property(lambda self: self.ctrl.limits)
    track = property(lambda self: self.ctrl.track)
    vehicle = property(lambda self: self.ctrl.vehicle)

    def _barrier_lin(self, *args):
        return self.ctrl._barrier_lin(*args)

    def _cbf_values(self, *args):
        return self.ctrl._cbf_values(*args)

    def _barrier_shape(self, *args):
        return self.ctrl._barrier_shape(*args)

    def build(self, M: int):
        raise NotImplementedError

    def solve(self, b, x0, lin, ref, ods, oey, oc, actv, ur, u_prev, grow=None, *, epsi_bar):
        """One step's problem ``b`` from ``x0``; ``epsi_bar`` (N,) is the heading the
        footprint bound is linearized at (``MPCCBFParams.footprint_heading``), for the forms
        that bound the footprint.  Returns ``(u, omega, X, info)``."""
        raise NotImplementedError


def sqp_problem(p, N: int, M: int) -> "SQPProblem":
    """The problem record of one SQP iteration's QP for ``M`` opponents: its variable layout
    ``z = [x_1..x_N | u_0..u_{N-1} | omega (N M) | eps (N) | nu (N M)]`` (:attr:`SQPProblem.iu`,
    ``iw``, ``ie``, ``inu``) and its Hessian ``P`` (states, inputs with their rate cost, the
    relaxation ``omega``, the track slack ``eps``, the barrier slack ``nu``)."""
    b = SQPProblem(M=M)
    nxv, nuv, nw = NX * N, NU * N, N * M
    b.iu, b.iw, b.ie = nxv, nxv + nuv, nxv + nuv + nw
    b.inu = b.ie + N       # barrier slack nu_ki >= 0 (always-feasible QP)
    nz = b.inu + nw
    b.nz = nz
    Q = np.diag(p.Q)
    R = np.diag(p.R)
    D = sp.eye(N) - sp.eye(N, k=-1)        # u_k - u_{k-1}, u_{-1} = the last input
    H_u = sp.kron(sp.eye(N), R) + sp.kron(D.T @ D, np.diag(p.R_rate))
    H = sp.block_diag([sp.kron(sp.eye(N), Q), H_u,
                       p.p_omega * sp.eye(nw), p.track_slack_weight * sp.eye(N),
                       p.barrier_slack_weight * sp.eye(nw)],
                      format="csc")
    b.P = 2.0 * H + 1e-6 * sp.eye(nz, format="csc")
    return b


class SparseSQPBackend(Backend):
    """Each SQP iteration's QP in its sparse form (states as variables, the LTV model as
    equality rows), fixed pattern, solved by OSQP."""

    def build(self, M: int) -> "SQPProblem":
        """Sparse QP of one SQP iteration (OSQP) for ``M`` opponents: dynamics and barrier
        rows change values, the pattern is fixed."""
        p, N = self.params, self.N
        b = sqp_problem(p, N, M)
        nxv, nuv, nw, nz = NX * N, NU * N, N * M, b.nz
        rows, cols = [], []
        # dynamics: x_{k+1} - A_k x_k - B_k u_k = C_k
        for k in range(N):
            for i in range(NX):
                rows.append(NX * k + i); cols.append(NX * k + i)
            if k > 0:
                for i in range(NX):
                    for j in range(NX):
                        rows.append(NX * k + i); cols.append(NX * (k - 1) + j)
            for i in range(NX):
                for j in range(NU):
                    rows.append(NX * k + i); cols.append(b.iu + NU * k + j)
        b.n_dyn = len(rows)
        # barrier rows (k, i): d/d(s_{k+1}, ey_{k+1}), d/d(s_k, ey_k) (k > 0), d/d omega_ki
        rc = nxv
        for k in range(N):
            for i in range(M):
                r = rc + k * M + i
                rows += [r, r]; cols += [NX * k + 4, NX * k + 5]
                if k > 0:
                    rows += [r, r]; cols += [NX * (k - 1) + 4, NX * (k - 1) + 5]
                rows.append(r); cols.append(b.iw + k * M + i)
                rows.append(r); cols.append(b.inu + k * M + i)
        b.n_cbf = len(rows) - b.n_dyn
        # soft track bounds, then simple bounds on u, vx, omega, eps
        rt = rc + nw
        for k in range(N):
            rows += [rt + 2 * k, rt + 2 * k, rt + 2 * k + 1, rt + 2 * k + 1]
            cols += [NX * k + 5, b.ie + k, NX * k + 5, b.ie + k]
        rb = rt + 2 * N
        simple = list(range(b.iu, b.iu + nuv)) + [NX * k for k in range(N)] + \
            list(range(b.iw, b.iw + nw)) + list(range(b.ie, b.ie + N)) + \
            list(range(b.inu, b.inu + nw))
        for j, c in enumerate(simple):
            rows.append(rb + j); cols.append(c)
        b.m = rb + len(simple)
        b.rows = {"cbf": rc, "track": rt, "bounds": rb}
        nnz = len(rows)
        coo = sp.coo_matrix((np.arange(1, nnz + 1, dtype=float), (rows, cols)), shape=(b.m, nz))
        csc = coo.tocsc()
        csc.sort_indices()
        b.perm = csc.data.astype(int) - 1
        v = np.zeros(nnz)
        idx = 0
        for k in range(N):
            v[idx:idx + NX] = 1.0
            idx += NX + (NX * NX if k > 0 else 0) + NX * NU
        b.vals = v
        tb = b.n_dyn + b.n_cbf
        v[tb:tb + 4 * N] = np.tile([1.0, 1.0, 1.0, -1.0], N)
        v[tb + 4 * N:] = 1.0
        A0 = csc.copy()
        A0.data = v[b.perm]
        lim = self.limits
        ey_lim = self.track.half_width - p.ey_margin
        lo = np.zeros(b.m)
        hi = np.zeros(b.m)
        lo[rc:rt], hi[rc:rt] = -np.inf, np.inf
        lo[rt:rb] = np.tile([-ey_lim, -np.inf], N)
        hi[rt:rb] = np.tile([np.inf, ey_lim], N)
        lo[rb:] = np.concatenate([np.tile(lim.u_min, N), np.full(N, lim.vx_min), np.zeros(nw),
                                  np.zeros(N), np.zeros(nw)])
        hi[rb:] = np.concatenate([np.tile(lim.u_max, N), np.full(N, lim.vx_max), np.ones(nw),
                                  np.full(N, np.inf), np.full(nw, np.inf)])
        b.lo0, b.hi0 = lo, hi
        q = np.zeros(nz)
        b.qp = SparseQP(b.P, q, A0, lo, hi, eps_abs=p.qp_eps, eps_rel=p.qp_eps,
                            max_iter=4000, polishing=p.polish)
        return b

    def solve(self, b, x0, lin, ref, ods, oey, oc, actv, ur, u_prev, grow=None, *, epsi_bar):
        """SQP on OSQP (problem ``b``): the barrier linearized at the iterate, the exact-cost
        Hessian (convex); the centre bounded (``epsi_bar`` not used).

        Iterates until the step is below ``tol`` or ``max_iter``; returns (u, omega, X, info).
        """
        p, N, M = self.params, self.N, b.M
        v = b.vals
        idx = 0
        for k in range(N):
            idx += NX
            if k > 0:
                v[idx:idx + NX * NX] = -lin.A[k].ravel()
                idx += NX * NX
            v[idx:idx + NX * NU] = -lin.B[k].ravel()
            idx += NX * NU
        beq = lin.C.reshape(-1).copy()
        beq[:NX] += lin.A[0] @ x0
        lo, hi = b.lo0.copy(), b.hi0.copy()
        lo[:NX * N] = hi[:NX * N] = beq
        Q = np.asarray(p.Q)
        q = np.zeros(b.nz)
        q[:NX * N] = -2.0 * (ref * Q).ravel()
        q[b.iu:b.iu + NU] = -2.0 * np.asarray(p.R_rate) * u_prev
        q[b.iw:b.ie] = -2.0 * p.p_omega
        q[b.ie:b.inu] = 10.0 * p.track_slack_weight
        q[b.inu:] = 10.0 * p.barrier_slack_weight
        # iterate: states from the reference, omega = 1
        Xb = ref.copy()
        Wb = np.ones((N, M))
        rc = b.rows["cbf"]
        on = actv > 0
        act_rows = np.flatnonzero(np.tile(on, N))
        Xp = np.empty((N + 1, NX))                      # x_0 .. x_N at the iterate
        Xp[0] = x0
        t_total, nit, info = 0.0, 0, {"success": False, "status": "not solved", "nit": 0}
        z = None
        cb = b.n_dyn
        for it in range(max(1, int(p.max_iter))):
            Xp[1:] = Xb
            g1s, g1e, g0s, g0e, gw, gval = self._barrier_lin(Xp, Wb, ods, oey, oc, on, grow)
            # the row is g . (vars) + nu >= rhs; x_0 (no variable) has zero gradients
            lin_lo = (g1s * Xp[1:, 4:5] + g1e * Xp[1:, 5:6] + gw * Wb - gval
                      + g0s * Xp[:-1, 4:5] + g0e * Xp[:-1, 5:6]).ravel()
            ones = np.ones_like(g1s)                                     # barrier slack
            first = np.column_stack([g1s[0], g1e[0], gw[0], ones[0]])    # (M, 4)
            rest = np.stack([g1s[1:], g1e[1:], g0s[1:], g0e[1:], gw[1:], ones[1:]],
                            axis=-1)                                     # (N-1, M, 6)
            vals = np.concatenate([first.ravel(), rest.ravel()])
            v[cb:cb + b.n_cbf] = vals
            lo_i = lo.copy()
            lo_i[rc + act_rows] = lin_lo[act_rows]
            zn, info = b.qp.solve(q=q, l=lo_i, u=hi, Ax=v[b.perm], accept_inaccurate=True)
            t_total += info["solve_time"]
            nit += 1
            if zn is None:
                z = None
                break
            Xn = zn[:NX * N].reshape(N, NX)
            Wn = zn[b.iw:b.ie].reshape(N, M)
            step = max(np.max(np.abs(Xn[:, [4, 5]] - Xb[:, [4, 5]])), np.max(np.abs(Wn - Wb)))
            z, Xb, Wb = zn, Xn, Wn
            if step < p.tol:
                break
        info = dict(info)
        info["solve_time"] = t_total
        info["nit"] = nit
        if z is None:
            return None, None, None, info
        u = z[b.iu:b.iw].reshape(N, NU)
        return u, Wb, Xb, info



@dataclass
class SQPProblem:
    """The QP of one SQP iteration, built for ``M`` opponents: the sparse form for OSQP
    (fixed pattern, values updated) or the condensed form for DAQP (its workspace)."""

    M: int
    nz: int = 0
    iu: int = 0
    iw: int = 0
    ie: int = 0
    inu: int = 0
    m: int = 0
    n_dyn: int = 0
    n_cbf: int = 0
    P: object = None
    rows: dict | None = None
    perm: np.ndarray | None = None
    vals: np.ndarray | None = None
    lo0: np.ndarray | None = None
    hi0: np.ndarray | None = None
    qp: SparseQP | None = None
    # the condensed form (qp_solver="daqp")
    n_w: int = 0
    n_gen: int = 0
    P_dense: np.ndarray | None = None
    w_lo: np.ndarray | None = None
    w_hi: np.ndarray | None = None
    A_c: np.ndarray | None = None
    bl: np.ndarray | None = None
    bu: np.ndarray | None = None
    model: DAQPWorkspace | None = None

    def reset(self) -> None:
        """Cold start (the next solve sets a new workspace up)."""
        if self.qp is not None:
            self.qp.reset()
        if self.model is not None:
            self.model.reset()
