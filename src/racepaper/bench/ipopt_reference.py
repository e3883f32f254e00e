"""The planner step the paper's way, beside the benchmark (and the test) that compare against it:
every region's problem rebuilt per step as a CasADi ``Opti`` problem and solved by IPOPT."""

from __future__ import annotations

import time

import numpy as np

from ..params import NU, NX
from ..planning.geometry import region_references
from ..planning.trajectory import TrajectoryPlanner

__all__ = ["plan_rebuilt_ipopt"]


def plan_rebuilt_ipopt(planner: TrajectoryPlanner, x, opps, ids=None, u_prev=None) -> dict:
    """The same planner step, the paper's way: every region's problem rebuilt and solved by IPOPT.

    Builds eq. (7) for each region as a new CasADi ``Opti`` problem (same model, cost,
    bounds, soft lateral bound and separation rows as :class:`TrajectoryPlanner`) and solves
    it with IPOPT, then selects by the progress term of eq. (6).  Only for measuring what
    building once and a QP solver buy (``make bench``: ``planner_ms_n3_rebuild_ipopt``); not
    used in the loop.

    Returns
    -------
    dict
        ``wall_ms`` (the whole step), ``x`` per region (or None), ``success`` per region and
        ``selected``.
    """
    import casadi as ca

    t0 = time.perf_counter()
    p, N, veh = planner.params, planner.N, planner.vehicle
    x = np.asarray(x, dtype=float)
    o, ids = planner._opponents(x, opps, ids)
    s0 = float(x[4])
    refs = region_references(s0, float(x[5]), float(x[0]), o, planner.time_optimal.ey_at,
                             planner.track, p, width=veh.width)
    hz = planner._horizon(x, o, p.separation_margin_at(float(x[0])))
    ey_T, overlap, sep, c, cap = (hz[key] for key in ("ey_T", "overlap", "sep_k", "c", "vx_cap"))
    A, B = planner.model.A, planner.model.B
    up = np.zeros(NU) if u_prev is None else np.asarray(u_prev, dtype=float)
    xr = x.copy()
    xr[4] = 0.0
    order = np.argsort(-o[:, 1], kind="stable")
    out = {"x": [], "success": [], "J_s": []}
    for j, ref in enumerate(refs):
        opti = ca.Opti()
        X = opti.variable(NX, N + 1)
        U = opti.variable(NU, N)
        e = opti.variable(N)
        sg = opti.variable(N)          # one separation slack per step, as the planner's QPs
        opti.subject_to(X[:, 0] == xr)
        J = -p.K_d * X[4, N]
        for kk in range(N):
            opti.subject_to(X[:, kk + 1] == A @ X[:, kk] + B @ U[:, kk] + c[kk])
            opti.subject_to(opti.bounded(planner.limits.u_min, U[:, kk], planner.limits.u_max))
            opti.subject_to(opti.bounded(planner.limits.vx_min, X[0, kk + 1], cap[kk]))
            opti.subject_to(opti.bounded(-hz["ey_lim"][kk] - e[kk], X[5, kk + 1],
                                         hz["ey_lim"][kk] + e[kk]))
            J += p.Q_ref * (X[5, kk + 1] - ref.ey[kk]) ** 2 + p.Q_opt * (X[5, kk + 1] - ey_T[kk]) ** 2
            dx = X[:, kk + 1] - X[:, kk]
            J += ca.sumsqr(np.sqrt(p.R_state_rate) * dx)
            du = U[:, kk] - (up if kk == 0 else U[:, kk - 1])
            J += ca.sumsqr(np.sqrt(p.R_input_rate) * du) + ca.sumsqr(np.sqrt(p.R_input) * U[:, kk])
            J += p.track_slack_weight * (e[kk] ** 2 + 10 * e[kk])
            for i in range(len(o)):
                if overlap[kk, i]:
                    if i in set(order[:j].tolist()):
                        opti.subject_to(X[5, kk + 1] - sg[kk] <= o[i, 1] - sep[kk])
                    else:
                        opti.subject_to(X[5, kk + 1] + sg[kk] >= o[i, 1] + sep[kk])
        opti.subject_to(e >= 0)
        opti.subject_to(sg >= 0)
        J += p.separation_slack_weight * (ca.sumsqr(sg) + 10 * ca.sum1(sg))
        opti.minimize(J)
        opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
        try:
            sol = opti.solve()
            Xs = np.asarray(sol.value(X)).T
            Xs[:, 4] += s0
            out["x"].append(Xs)
            out["success"].append(True)
            out["J_s"].append(float(-p.K_s * (Xs[-1, 4] - s0)))
        except RuntimeError:
            out["x"].append(None)
            out["success"].append(False)
            out["J_s"].append(np.inf)
    out["selected"] = int(np.argmin(out["J_s"]))
    out["wall_ms"] = 1e3 * (time.perf_counter() - t0)
    return out
