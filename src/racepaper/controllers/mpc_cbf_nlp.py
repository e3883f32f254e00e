"""The MPC-CBF's CasADi ``nlpsol`` backends (``MPCCBFParams.solver`` = ``"sqpmethod"`` or
``"ipopt"``): eq. (8) written symbolically once per opponent count and solved as an NLP,
warm-started from the previous solution shifted.  The reference our own SQP
(:mod:`racepaper.controllers.mpc_cbf`) is checked against: :class:`NLPBackend`, one of the
backends of :class:`racepaper.controllers.mpc_cbf.MPCCBF`."""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..params import NU, NX
from .mpc_cbf_sparse import Backend

__all__ = ["NLPBackend", "NLPProblem"]


class NLPBackend(Backend):
    """Eq. (8) as one CasADi ``nlpsol`` per opponent count (``sqpmethod`` or ``ipopt``)."""

    def build(self, M: int) -> "NLPProblem":
        """The CasADi ``nlpsol`` (``sqpmethod`` or ``ipopt``) for ``M`` opponents."""
        p, N = self.params, self.N
        # parameters; the barrier's (rho^2, r^2) too (its clearance follows the ego's speed,
        # MPCCBFParams.margin_at)
        shape = ca.SX.sym("shape", 2)
        rho2, r2 = shape[0], shape[1]
        x0 = ca.SX.sym("x0", NX)
        Ap = ca.SX.sym("A", NX * NX, N)
        Bp = ca.SX.sym("B", NX * NU, N)
        Cp = ca.SX.sym("C", NX, N)
        xref = ca.SX.sym("xref", NX, N)
        ods = ca.SX.sym("ods", M, N + 1)      # opponents' s relative to the ego's s_0
        oey = ca.SX.sym("oey", M, N + 1)
        oc = ca.SX.sym("oc", M, N + 1)
        act = ca.SX.sym("act", M)
        uprev = ca.SX.sym("uprev", NU)
        # variables, stage-wise: u_k, omega_k (M), eps_k, x_{k+1}
        U, W, E, X = [], [], [], []
        w = []
        for k in range(N):
            U.append(ca.SX.sym(f"u{k}", NU))
            W.append(ca.SX.sym(f"w{k}", M))
            E.append(ca.SX.sym(f"e{k}"))
            X.append(ca.SX.sym(f"x{k + 1}", NX))
            w += [U[k], W[k], E[k], X[k]]
        Q = ca.diag(ca.DM(p.Q))
        R = ca.diag(ca.DM(p.R))
        J = 0
        g, lbg, ubg = [], [], []
        xk = x0
        ey_lim = self.track.half_width - p.ey_margin

        def h(xs, k):
            return rho2 * (oc[:, k] * (ods[:, k] - xs[4])) ** 2 + (oey[:, k] - xs[5]) ** 2 - r2

        for k in range(N):
            Ak = ca.reshape(Ap[:, k], NX, NX)
            Bk = ca.reshape(Bp[:, k], NX, NU)
            g.append(X[k] - (Ak @ xk + Bk @ U[k] + Cp[:, k]))
            lbg += [0.0] * NX
            ubg += [0.0] * NX
            # CBF: h(x_{k+1}) - gamma omega h(x_k) >= 0, times the on/off flag
            g.append(act * (h(X[k], k + 1) - p.gamma * W[k] * h(xk, k)))
            lbg += [0.0] * M
            ubg += [ca.inf] * M
            # soft track bound
            g.append(ca.vertcat(X[k][5] + E[k], X[k][5] - E[k]))
            lbg += [-ey_lim, -ca.inf]
            ubg += [ca.inf, ey_lim]
            dx = X[k] - xref[:, k]
            J += ca.bilin(Q, dx, dx) + ca.bilin(R, U[k], U[k])
            du = U[k] - (uprev if k == 0 else U[k - 1])
            J += ca.bilin(ca.diag(ca.DM(p.R_rate)), du, du)
            J += p.p_omega * ca.sumsqr(1 - W[k])
            J += p.track_slack_weight * (E[k] ** 2 + 10.0 * E[k])
            xk = X[k]
        wv = ca.vertcat(*w)
        P = ca.vertcat(x0, ca.vec(Ap), ca.vec(Bp), ca.vec(Cp), ca.vec(xref), ca.vec(ods),
                       ca.vec(oey), ca.vec(oc), act, uprev, shape)
        nlp = {"x": wv, "p": P, "f": J, "g": ca.vertcat(*g)}
        opts = {"print_time": False}
        if p.solver == "sqpmethod":
            qp_opts = {"error_on_fail": False}
            if p.qpsol == "osqp":
                qp_opts["osqp"] = {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6,
                                   "max_iter": 4000, "polish": True}
            elif p.qpsol == "qrqp":
                qp_opts["print_iter"] = False
                qp_opts["print_header"] = False
                qp_opts["print_info"] = False
            else:
                raise ValueError(f"MPCCBFParams.qpsol must be osqp or qrqp, got {p.qpsol!r}")
            opts.update({"qpsol": p.qpsol, "qpsol_options": qp_opts, "print_header": False,
                         "print_iteration": False, "print_status": False,
                         "max_iter": int(p.max_iter), "tol_pr": p.tol, "tol_du": p.tol,
                         "convexify_strategy": "regularize", "error_on_fail": False,
                         "hessian_approximation": "exact"})
        else:
            opts.update({"ipopt": {"print_level": 0, "max_iter": 100 * int(p.max_iter),
                                   "tol": p.tol, "sb": "yes", "warm_start_init_point": "yes"},
                         "error_on_fail": False})
        nb = NLPProblem(M=M, solver=ca.nlpsol(f"mpc_cbf_{M}", p.solver, nlp, opts))
        nb.lbg = np.array(lbg, dtype=float)
        nb.ubg = np.array(ubg, dtype=float)
        nb.stage = NU + M + 1 + NX
        lbw, ubw = [], []
        lim = self.limits
        for _ in range(N):
            lbw += list(lim.u_min) + [0.0] * M + [0.0] + [lim.vx_min] + [-np.inf] * (NX - 1)
            ubw += list(lim.u_max) + [1.0] * M + [np.inf] + [lim.vx_max] + [np.inf] * (NX - 1)
        nb.lbw = np.array(lbw)
        nb.ubw = np.array(ubw)
        return nb

    # ------------------------------------------------------------------ online

    def solve(self, b, x0, lin, ref, ods, oey, oc, actv, ur, up, grow=None, *, epsi_bar):
        """Solve ``nlpsol`` problem ``b`` warm-started from its previous solution shifted (the
        centre bounded: ``epsi_bar`` not used);
        returns ``(u, omega, X, info)`` as every backend does.  Its barrier's shape is built
        in; a grown barrier (predicted opponents) is refused: ``ValueError``."""
        if grow is not None:
            raise ValueError("the nlpsol MPC-CBF backends keep the barrier's shape fixed; "
                             "opponents that are only predicted need MPCCBFParams.solver="
                             "'sqp' (or prediction_growth = (0, 0))")
        N, M = self.N, b.M
        P = np.concatenate([x0, lin.A.transpose(0, 2, 1).reshape(N, -1).T.ravel(order="F"),
                            lin.B.transpose(0, 2, 1).reshape(N, -1).T.ravel(order="F"),
                            lin.C.T.ravel(order="F"), ref.T.ravel(order="F"),
                            ods.ravel(order="F"), oey.ravel(order="F"),
                            oc.ravel(order="F"), actv, up,
                            self.params.barrier_constants(self.vehicle,
                                                          margin=self.ctrl._margin_now)])
        args = dict(x0=self._warm(b, ref, ur), p=P, lbx=b.lbw, ubx=b.ubw, lbg=b.lbg, ubg=b.ubg)
        if b.lam_g is not None:
            args["lam_g0"] = b.lam_g
        t0 = time.perf_counter()
        sol = b.solver(**args)
        dt = time.perf_counter() - t0
        stats = b.solver.stats()
        wv = np.asarray(sol["x"]).ravel()
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(wv)))
        st = wv.reshape(N, b.stage)
        b.w0 = wv if ok else None
        b.lam_g = np.asarray(sol["lam_g"]).ravel() if ok else None
        info = {"success": ok, "status": str(stats.get("return_status", "")), "solve_time": dt,
                "nit": int(stats.get("iter_count", -1)), "cost": float(sol["f"])}
        return st[:, :NU], st[:, NU:NU + M], st[:, NU + M + 1:], info

    def _warm(self, b, ref, ur):
        """Initial guess of ``nlpsol`` problem ``b``: its previous solution's inputs and
        ratios shifted by one stage (its states were in the last step's ``s`` frame, so the
        states come from the reference), else the planned inputs."""
        N, M = self.N, b.M
        st = np.zeros((N, b.stage))
        if b.w0 is not None:
            prev = b.w0.reshape(N, b.stage)
            st[:-1, :NU + M + 1] = prev[1:, :NU + M + 1]
            st[-1, :NU + M + 1] = prev[-1, :NU + M + 1]
        else:
            st[:, :NU] = ur
            st[:, NU:NU + M] = 1.0
        st[:, NU + M + 1:] = ref
        return st.ravel()


@dataclass
class NLPProblem:
    """A CasADi ``nlpsol`` built for ``M`` opponents, with its warm start."""

    M: int
    solver: object = None
    lbg: np.ndarray | None = None
    ubg: np.ndarray | None = None
    lbw: np.ndarray | None = None
    ubw: np.ndarray | None = None
    stage: int = 0
    w0: np.ndarray | None = None
    lam_g: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the warm start."""
        self.w0 = None
        self.lam_g = None

