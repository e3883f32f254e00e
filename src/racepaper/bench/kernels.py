"""Benchmarks of single solver calls in closed loop: the simulator period, the tracking MPC and
the LMPC on ``l_shape``."""

from __future__ import annotations

import time

import numpy as np

from .settings import _SEED, _TRACK, _V_TARGET, reps

__all__ = ["bench_sim_period", "bench_mpc_tracking", "bench_lmpc", "bench_lmpc_piqp"]


def bench_sim_period(profile: str = "full") -> list[float]:
    """Wall time of one :meth:`racepaper.sim.Simulator.step` call (0.1 s of simulated time).

    Ego only, process noise on, on ``l_shape``.  The inputs come from a PID tracking the centre
    line at 0.8 m/s, so the states are those of real laps (curvature changes included); the PID
    and the bookkeeping run outside the timed region.

    Parameters
    ----------
    profile : str
        ``"full"`` (2000 timed calls) or ``"smoke"`` (200).

    Returns
    -------
    list of float
        Seconds per call, warm-up calls excluded.
    """
    from ..controllers.tracking import PIDController
    from ..params import PIDParams
    from ..sim import RaceState, Simulator
    from ..track import Track

    n = reps("sim_period_ms", profile)
    track = Track.from_name(_TRACK)
    sim = Simulator(track, rng=np.random.default_rng(_SEED))
    pid = PIDController(PIDParams(v_target=_V_TARGET))
    xg = sim.initial_state()
    times: list[float] = []
    step, clock = sim.step, time.perf_counter
    for k in range(n["warmup"] + n["calls"]):
        u = pid.control(RaceState(t=k * sim.dt, x=xg[:6], track=track, dt=sim.dt)).u
        t0 = clock()
        xg = step(xg, u)
        t1 = clock()
        if k >= n["warmup"]:
            times.append(t1 - t0)
    return times


def bench_mpc_tracking(profile: str = "full") -> list[float]:
    """Wall time of :meth:`racepaper.controllers.tracking.TrackingMPC.solve` in closed loop.

    The MPC drives laps on ``l_shape`` at 0.8 m/s with the noise on (through
    :func:`racepaper.sim.run_closed_loop`, so the states, warm starts and curvature previews are
    those of a real lap); every ``solve(x)`` call is timed from outside (QP vector updates, the
    curvature lookup and the OSQP solve, i.e. everything but the controller's bookkeeping).

    Parameters
    ----------
    profile : str
        ``"full"`` (3 laps, about 730 solves) or ``"smoke"`` (1 lap, about 240).

    Returns
    -------
    list of float
        Seconds per solve, the first warm-up solves excluded.

    Raises
    ------
    RuntimeError
        If the laps do not complete: a timing of a broken run would mean nothing.
    """
    from ..controllers.tracking import TrackingMPC
    from ..params import TrackingMPCParams
    from ..sim import Simulator, run_closed_loop
    from ..track import Track

    n = reps("mpc_tracking_ms", profile)
    track = Track.from_name(_TRACK)
    sim = Simulator(track, rng=np.random.default_rng(_SEED))
    mpc = TrackingMPC(track, TrackingMPCParams(v_target=_V_TARGET))
    times: list[float] = []
    solve, clock = mpc.solve, time.perf_counter

    def timed_solve(x):
        t0 = clock()
        res = solve(x)
        times.append(clock() - t0)
        return res

    mpc.solve = timed_solve  # instance attribute: control() calls self.solve
    res = run_closed_loop(sim, mpc, np.zeros(6), n_laps=n["laps"])
    if res.status != "ok":
        raise RuntimeError(f"MPC benchmark run did not complete: {res.status} {res.message}")
    return times[n["warmup"]:]


def bench_lmpc(profile: str = "full", qp_solver: str | None = None) -> list[float]:
    """Wall time of :meth:`racepaper.controllers.lmpc.LMPC.solve` in closed loop.

    Two tracking laps then LMPC laps on ``l_shape`` with the noise on
    (:func:`racepaper.offline.collect_laps`); each ``solve(x)`` call is timed from outside: the
    LTV linearization along the previous plan, the safe-set selection, the matrix updates and
    the QP's solve.

    Parameters
    ----------
    profile : str
        ``"full"`` or ``"smoke"``.
    qp_solver : str, optional
        :attr:`racepaper.params.LMPCParams.qp_solver` (default: the default's).

    Returns
    -------
    list of float
        Seconds per solve, the first warm-up solves excluded.
    """
    from ..controllers import lmpc as lmpc_mod
    from ..offline import collect_laps
    from ..params import LMPCParams
    from ..track import Track

    n = reps("lmpc_ms", profile)
    times: list[float] = []
    clock = time.perf_counter
    orig = lmpc_mod.LMPC.solve

    def timed_solve(self, x):
        t0 = clock()
        res = orig(self, x)
        times.append(clock() - t0)
        return res

    lmpc_mod.LMPC.solve = timed_solve
    try:
        params = None if qp_solver is None else LMPCParams(qp_solver=qp_solver)
        collect_laps(Track.from_name(_TRACK), n["laps"], np.random.default_rng(_SEED),
                     lmpc_params=params, progress=False)
    finally:
        lmpc_mod.LMPC.solve = orig
    return times[n["warmup"]:]


def bench_lmpc_piqp(profile: str = "full") -> list[float]:
    """As :func:`bench_lmpc` with the QP in the sparse form on PIQP (the solver before the
    condensed form on DAQP, ``qp_solver="piqp"``)."""
    return bench_lmpc(profile, qp_solver="piqp")
