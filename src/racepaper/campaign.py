"""Monte Carlo campaigns (the paper's Sec. IV): cases, a parallel engine, an on-disk cache.

**Cases** are drawn by :mod:`racepaper.cases` (:func:`table2_cases`, :func:`table3_cases`,
:func:`table4_cases`, :func:`campaign_cases`; imported here too).

**Engine.**  :func:`run_campaign` runs the cases on local processes (default: as many as there
are cores), or, given a Dask scheduler address (argument or the environment variable
``RACEPAPER_DASK_SCHEDULER``), on that Dask cluster unchanged.  Each worker builds the racing
stack once per (track, variant) and reuses it (resetting it between cases, which cold-starts
every solver).

**Cache.**  Every finished case is written at once to ``cache_dir/<key>.json`` (write to a
temporary file, then an atomic rename), keyed by the case (campaign, index, seed, scenario,
variant, stop rule) and a fingerprint of the racing code (its parameters and the sources a race
imports, :mod:`racepaper.sources`: an edit of a figure or a table keeps the cache) and of the
LMPC data.  A
campaign killed at any moment (even ``kill -9``) resumes where it stopped: finished cases are
read back, never recomputed; the others run.  A progress bar shows cases done, rate and time
left.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import time
from collections import Counter
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor
from concurrent.futures import wait as wait_futures
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from .cases import (SPEED_BINS, TABLE4_BINS, Case, campaign_cases, table2_cases,
                    table3_cases, table4_cases)
from .params import HORIZON_LAPS

__all__ = ["SPEED_BINS", "TABLE4_BINS", "Case", "table2_cases", "table3_cases",
           "table4_cases", "campaign_cases",
           "run_campaign", "run_case", "CampaignResult", "code_fingerprint", "wilson_interval",
           "deterministic_columns",
           "SCHEDULER_ENV", "HORIZON_LAPS"]

#: Environment variable naming a Dask scheduler (e.g. ``tcp://10.0.0.1:8786``).
SCHEDULER_ENV = "RACEPAPER_DASK_SCHEDULER"


def code_fingerprint(data_dir, track: str, package_dir=None) -> str:
    """Hash of what decides a case: every default parameter, the sources of the racing code
    (the package files a case's race imports, :data:`racepaper.sources.RACING`; not the
    figures, tables, benchmark or notebooks, whose edits keep every cached case) and the LMPC
    data the races use.  ``package_dir``: the package folder to hash (default: this one)."""
    from . import params as P
    from .sources import NOT_RACING, PACKAGE_DIR, RACING, closure
    pkg = Path(package_dir).resolve() if package_dir is not None else PACKAGE_DIR
    parts = [repr(cls()) for cls in (P.Config, P.LMPCParams, P.PlannerParams, P.MPCCBFParams,
                                     P.StrategyParams)]
    for f in closure(RACING, pkg, exclude=NOT_RACING):
        digest = hashlib.sha256(f.read_bytes()).hexdigest()
        parts.append(f"{f.relative_to(pkg).as_posix()}:{digest}")
    folder = Path(data_dir) / track
    for name in ("laps.csv", "time_optimal.csv", "ocp.csv"):
        f = folder / name
        parts.append(hashlib.sha256(f.read_bytes()).hexdigest() if f.is_file() else "missing")
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:16]


# --------------------------------------------------------------------------- workers
_WORKER: dict = {}


def _racer(track: str, variant: str, data_dir: str):
    key = (track, variant, str(data_dir))
    if key not in _WORKER:
        from .offline import load_offline
        from .strategy import make_racer
        from .track import Track
        tr = Track.from_name(track)
        data = load_offline(data_dir, track, require_ocp=True)
        _WORKER[key] = (make_racer(tr, data, variant=variant), data)
    return _WORKER[key]


def _opponent_racer(case: Case, i: int, data_dir: str):
    """Opponent ``i``'s own racer for the ``race`` behaviour (built once per worker and
    reused, as the ego's; the full strategy whatever the case's variant)."""
    key = (case.track, "full", str(data_dir), "opponent", int(i))
    if key not in _WORKER:
        from .strategy import make_racer
        racer, data = _racer(case.track, case.variant, data_dir)
        _WORKER[key] = make_racer(racer.track, data, model=racer.lmpc.model)
    return _WORKER[key]


def run_case(case: Case, data_dir: str, cache_dir: str | None = None,
             fingerprint: str | None = None) -> dict:
    """Race one case (in whatever process calls it) and return its result row.

    With ``cache_dir`` the row is also written there at once (atomic rename), so it survives
    a kill of the campaign.
    """
    from .experiments import run_scenario
    from .passing import UnobstructedEgo, bound_outcome
    racer, data = _racer(case.track, case.variant, data_dir)
    t0 = time.perf_counter()
    scenario = case.scenario()
    faults = {}
    if case.behaviour is None:
        res, m = run_scenario(racer, scenario, data, t_max=case.t_max, case=case.index,
                              stop=case.stop)
    else:
        from .traffic import race_traffic
        _, m, faults = race_traffic(racer, scenario, data, case.behaviour, t_max=case.t_max,
                                    case=case.index, opponent_racers=[
                                        _opponent_racer(case, i, data_dir)
                                        for i in range(len(case.opponents))]
                                    if case.behaviour == "race" else None)
        faults = {"behaviour": case.behaviour, **faults}
    # the bound: the unobstructed ego against the opponents as drawn, at constant speed
    bound = bound_outcome(UnobstructedEgo(data.ocp, racer.track.lap_length),
                          scenario.opponents, racer.track, racer.planner.vehicle.length,
                          racer.planner.params, stop=case.stop, t_max=case.t_max)
    row = {"campaign": case.campaign, "case": case.index, "variant": case.variant,
           "track": case.track, "stop": case.stop, "speed_lo": case.speed_bin[0],
           "speed_hi": case.speed_bin[1],
           **{f"opp{i}_{k}": v for i, o in enumerate(case.opponents)
              for k, v in zip(("s0", "ey", "vx"), o)},
           **{k: v for k, v in m.as_row().items() if k not in ("label", "pass_times")},
           **faults, **{f"bound_{k}": v for k, v in bound.items()},
           "wall_s": time.perf_counter() - t0}
    row["seed"] = case.seed
    # the variants whose races would have been this one (a full-strategy case only): an
    # ablation takes this row for theirs (run_campaign's reference)
    row["identical_variants"] = ";".join(racer.identical_variants()) \
        if case.variant == "full" else ""
    row["reused_from"] = ""
    if cache_dir is not None:
        _write_cache(Path(cache_dir), case.key(fingerprint), row)
    return row


def _write_cache(folder: Path, key: str, row: dict) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / f".{key}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(row, default=_json_default))
    os.replace(tmp, folder / f"{key}.json")


def _json_default(v):
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, (np.bool_,)):
        return bool(v)
    raise TypeError(f"not JSON serializable: {type(v)}")


def _read_cache(folder: Path, key: str):
    f = folder / f"{key}.json"
    if not f.is_file():
        return None
    try:
        return json.loads(f.read_text())
    except (json.JSONDecodeError, OSError):
        return None          # a torn file cannot exist (atomic rename); be safe anyway


@dataclass
class CampaignResult:
    """Outcome of :func:`run_campaign`."""

    table: pd.DataFrame
    """One row per case, sorted by case index."""
    n_cached: int
    """Cases read back from the cache."""
    n_computed: int
    """Cases raced in this call."""
    wall_time: float
    """Wall time of the call [s]."""
    engine: str = "local"
    """``"local"`` (processes), ``"serial"`` or ``"dask"``."""
    computed: list = field(default_factory=list)
    """Indices of the cases raced in this call."""
    steps: pd.DataFrame | None = None
    """Per overtaking step of every case: ``case, n_in_range, planner_ms, controller_ms``
    (wall times: not reproducible bit for bit, unlike :attr:`table`)."""
    tables: dict = field(default_factory=dict)
    """``(track, campaign) ->`` that campaign's rows alone, built as :attr:`table` is from
    them (the same bytes as a run of that campaign alone), for a run of several campaigns."""
    step_tables: dict = field(default_factory=dict)
    """``(track, campaign) ->`` that campaign's rows of :attr:`steps`."""
    run_counts: dict = field(default_factory=dict)
    """``(track, campaign) -> (raced, cached)``: that campaign's cases raced in this call and
    read from the cache."""
    n_reused: int = 0
    """Cases whose row was taken from the full strategy's identical race
    (:func:`run_campaign`'s ``reference``; neither raced nor cached)."""
    reused_counts: dict = field(default_factory=dict)
    """``(track, campaign) ->`` that campaign's cases taken so."""


def _deterministic(df: pd.DataFrame) -> pd.DataFrame:
    return df.sort_values(["track", "campaign", "case"], kind="stable").reset_index(drop=True)


def run_campaign(cases, data_dir, cache_dir=None, workers: int | None = None,
                 scheduler: str | None = None, progress: bool = True,
                 reference=None) -> CampaignResult:
    """Run every case (or read it from the cache) and return the per-case table.

    Parameters
    ----------
    cases : list of Case
        The campaign (:func:`campaign_cases`).
    data_dir : path
        Folder of the LMPC data (``make data``); checked before anything runs.
    cache_dir : path, optional
        Per-case cache (resume after a kill); None: no cache.
    workers : int, optional
        Local processes (default: the number of cores; 1 runs in this process).
    scheduler : str, optional
        A Dask scheduler address; default: the environment variable ``RACEPAPER_DASK_SCHEDULER``
        if set.  The cases then run on that cluster (which must see ``data_dir``).
    progress : bool
        Show a progress bar (cases done, rate, time left) in the terminal, also when called
        from a notebook run by papermill (:mod:`racepaper.progress`).
    reference : (list of Case, path), optional
        Races of the full strategy already run, and the cache folder their run wrote (the
        ablations take Table III's).  A case of a variant of
        :data:`racepaper.strategy.WITNESSES` whose scenario is among them is not raced if
        the full strategy's row there (cached by the same code and data) lists the variant
        among its ``identical_variants``: the full race witnessed that the variant would
        have made every decision of it the same
        (:meth:`racepaper.strategy.RacingStrategy.divergences`), so its row is that row,
        with the case's own campaign, index and variant and ``reused_from`` naming the
        race (``<campaign>:<index>``; no per-step times).  A reference not in its cache is
        no shortcut: the case is raced.
    """
    from .offline import load_offline
    cases = list(cases)
    t0 = time.perf_counter()
    if not cases:
        raise ValueError("the campaign has no cases")
    ident = [(c.track, c.campaign, c.index) for c in cases]
    if len(set(ident)) != len(ident):
        dup = next(k for k in ident if ident.count(k) > 1)
        raise ValueError(f"the campaign lists case {dup} (track, campaign, index) more than once")
    tracks = sorted({c.track for c in cases})
    for tr in tracks:
        load_offline(data_dir, tr, require_ocp=True)   # FileNotFoundError naming `make data`
    data_dir = str(Path(data_dir).resolve())
    fp = {tr: code_fingerprint(data_dir, tr) for tr in tracks}
    cache = None if cache_dir is None else Path(cache_dir)
    rows, todo = {}, []
    for c in cases:
        hit = _read_cache(cache, c.key(fp[c.track])) if cache is not None else None
        if hit is not None:
            rows[(c.track, c.campaign, c.index)] = hit
        else:
            todo.append(c)
    n_cached = len(rows)
    if reference is not None:
        todo, reused = _reuse(todo, reference, fp)
        rows.update(reused)
    n_reused = len(rows) - n_cached
    scheduler = scheduler if scheduler is not None else os.environ.get(SCHEDULER_ENV) or None
    workers = os.cpu_count() or 1 if workers is None else int(workers)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    bar = None
    if progress:
        from .progress import bar as progress_bar
        names = sorted({f"{c.track}/{c.campaign}" for c in cases})
        bar = progress_bar(len(cases), names[0] if len(names) == 1 else f"{len(names)} campaigns",
                           "case", initial=n_cached + n_reused)
    engine = "dask" if scheduler else ("serial" if workers == 1 or len(todo) <= 1 else "local")
    cdir = None if cache is None else str(cache)

    def done(row):
        rows[(row["track"], row["campaign"], row["case"])] = row
        if bar is not None:
            bar.update(1)

    try:
        if engine == "serial":
            for c in todo:
                done(run_case(c, data_dir, cdir, fp[c.track]))
        elif engine == "local":
            import multiprocessing as mp
            with _single_threaded_blas():
                ex = ProcessPoolExecutor(
                    max_workers=min(workers, len(todo)), mp_context=mp.get_context("spawn"),
                    initializer=_die_with_parent, initargs=(os.getpid(),))
            try:
                pending = {ex.submit(run_case, c, data_dir, cdir, fp[c.track]) for c in todo}
                with _interrupt_at_safe_points() as interrupted:
                    while pending:
                        finished, pending = wait_futures(pending, timeout=0.2,
                                                         return_when=FIRST_COMPLETED)
                        for f in finished:
                            done(f.result())
                        if interrupted.is_set():
                            raise KeyboardInterrupt
            except BaseException:
                _stop_pool(ex)                  # Ctrl-C, a failed case: nothing races on
                raise
            ex.shutdown(wait=True)
        else:
            from distributed import Client, as_completed as das_completed
            with Client(scheduler) as client:
                futs = [client.submit(run_case, c, data_dir, None, fp[c.track], pure=False)
                        for c in todo]
                for f in das_completed(futs):
                    row = f.result()
                    if cache is not None:      # the driver persists what the cluster returns
                        case = next(c for c in todo if (c.track, c.campaign, c.index)
                                    == (row["track"], row["campaign"], row["case"]))
                        _write_cache(cache, case.key(fp[case.track]), row)
                    done(row)
    finally:
        if bar is not None:
            bar.close()
    ordered = [rows[k] for k in ident]
    by_run: dict = {}
    for r in ordered:
        by_run.setdefault((r["track"], r["campaign"]), []).append(r)
    table, steps = _tables(ordered)
    parts = {k: (table, steps) if len(by_run) == 1 else _tables(v) for k, v in by_run.items()}
    raced = Counter((c.track, c.campaign) for c in todo)
    taken = Counter((r["track"], r["campaign"]) for r in ordered if r.get("reused_from"))
    return CampaignResult(table, n_cached, len(todo), time.perf_counter() - t0, engine,
                          sorted(c.index for c in todo), steps,
                          {k: t for k, (t, _) in parts.items()},
                          {k: st for k, (_, st) in parts.items()},
                          {k: (raced[k], len(v) - raced[k] - taken[k])
                           for k, v in by_run.items()},
                          n_reused, {k: taken[k] for k in by_run})


def _scenario_key(c: Case) -> Case:
    """What makes two cases the same race but for the strategy: all but the campaign, the
    index and the variant."""
    return replace(c, campaign="", index=-1, variant="full")


def _reuse(todo, reference, fp):
    """Split ``todo`` into the cases still to race and the rows taken from the full
    strategy's races of ``reference`` (:func:`run_campaign`)."""
    from .strategy import WITNESSES
    try:
        ref_cases, folder = reference
        ref_cases = list(ref_cases)
    except (TypeError, ValueError):
        raise ValueError("reference: expected (list of Case, cache folder), got "
                         f"{type(reference).__name__}") from None
    bad = [c for c in ref_cases if not isinstance(c, Case) or c.variant != "full"]
    if bad:
        raise ValueError(f"reference: {len(bad)} of its cases are not full-strategy Cases "
                         f"(first: {bad[0]!r:.120})")
    folder = Path(folder)
    by_scenario = {_scenario_key(c): c for c in ref_cases}
    left, rows = [], {}
    for c in todo:
        ref = by_scenario.get(_scenario_key(c)) if c.variant in WITNESSES else None
        row = _read_cache(folder, ref.key(fp[c.track])) \
            if ref is not None and c.track in fp else None
        if row is None or c.variant not in str(row.get("identical_variants", "")).split(";"):
            left.append(c)
            continue
        row = {**row, "campaign": c.campaign, "case": c.index, "variant": c.variant,
               "identical_variants": "", "reused_from": f"{ref.campaign}:{ref.index}",
               "steps": []}
        rows[(c.track, c.campaign, c.index)] = row
    return left, rows


def _tables(rows):
    """The per-case table and the per-step table of ``rows`` (in case order)."""
    steps = pd.DataFrame(
        [(r["case"], *st) for r in rows for st in r.get("steps", [])],
        columns=["case", "n_in_range", "planner_ms", "controller_ms"])
    table = _deterministic(pd.DataFrame([{k: v for k, v in r.items() if k != "steps"}
                                         for r in rows]))
    return table, steps


@contextlib.contextmanager
def _interrupt_at_safe_points():
    """While the local pool runs, a Ctrl-C (SIGINT: a terminal's, or a Jupyter kernel's
    interrupt) only sets the event yielded, and the loop raises ``KeyboardInterrupt`` itself
    between two waits.  Raised wherever the signal lands, it could land inside
    ``concurrent.futures``' waiting code between taking a lock and the ``try`` that releases
    it; the pool's manager thread then waited on that lock for ever, and the process never
    exited (seen once in CI: the campaign's process outlived SIGINT).  Outside the main
    thread (where Python delivers signals) nothing changes."""
    import signal
    import threading
    event = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield event
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: event.set())
    try:
        yield event
    finally:
        signal.signal(signal.SIGINT, signal.SIG_DFL if previous is None else previous)


def _stop_pool(ex: ProcessPoolExecutor) -> None:
    """Stop a pool now: queued cases are cancelled and the running workers killed (their
    finished cases are already in the cache), instead of ``shutdown(wait=True)`` racing every
    queued case after a Ctrl-C."""
    procs = list((getattr(ex, "_processes", None) or {}).values())
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.kill()
    for p in procs:
        p.join(timeout=5.0)


def _die_with_parent(parent_pid: int) -> None:
    """Worker initializer: the worker ends when the campaign's process does, however that
    ends (``kill -9`` included), so that no orphan goes on racing and writing to the cache.

    On Linux the kernel sends the worker SIGKILL when its parent exits (``PR_SET_PDEATHSIG``);
    elsewhere, or if that call fails, a daemon thread checks the parent's pid once a second."""
    import signal
    import sys
    import threading
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(1, int(signal.SIGKILL), 0, 0, 0) == 0:     # PR_SET_PDEATHSIG = 1
                if os.getppid() != parent_pid:                        # it died before the call
                    os._exit(1)
                return
        except (OSError, AttributeError):
            pass

    def watch():
        while os.getppid() == parent_pid:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


#: Thread-count variables of the BLAS libraries numpy and scipy may load.
_BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def _single_threaded_blas():
    """Spawned workers start with one BLAS thread each (variables the user set are kept): the
    workers already fill the cores, and a BLAS thread pool per worker only contends for them
    on these small matrices.  Measured (120 Table III cases on 2 workers): 15.0-16.1 s with
    the default threads, 13.1-13.9 s with one, the same rows."""
    saved = {k: os.environ.get(k) for k in _BLAS_THREAD_VARS}
    for k, v in saved.items():
        if v is None:
            os.environ[k] = "1"
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)


def deterministic_columns(df: pd.DataFrame) -> list[str]:
    """The columns of a per-case table that the seed alone decides: all but the wall times
    and ``reused_from`` (whether a row was raced or taken from an identical race depends on
    which caches exist, not on the seed; the row is the same either way)."""
    return [c for c in df.columns if not (c.endswith("_ms_mean") or c.endswith("_ms_median")
                                          or c.endswith("_ms_max")
                                          or c in ("wall_s", "reused_from"))]


def wilson_interval(k, n, confidence_level: float = 0.95):
    """Wilson score interval of a binomial proportion ``k / n`` (95 % by default), from
    ``scipy.stats.binomtest(k, n).proportion_ci(method="wilson")``; ``k`` and ``n`` may be
    arrays of the same shape.

    Returns ``(low, high)`` (floats, or arrays shaped like ``k``); ``(nan, nan)`` where
    ``n = 0``.
    """
    from scipy.stats import binomtest
    k_arr, n_arr = np.broadcast_arrays(np.asarray(k), np.asarray(n))
    lo = np.full(k_arr.shape, np.nan)
    hi = np.full(k_arr.shape, np.nan)
    for idx in np.ndindex(k_arr.shape):
        ki, ni = k_arr[idx], n_arr[idx]
        if float(ki) != int(ki) or float(ni) != int(ni) or not 0 <= int(ki) <= int(ni):
            raise ValueError(f"wilson_interval needs integers 0 <= k <= n, got k={ki}, n={ni}")
        if int(ni) > 0:
            ci = binomtest(int(ki), int(ni)).proportion_ci(confidence_level, method="wilson")
            lo[idx], hi[idx] = ci.low, ci.high
    if lo.ndim == 0:
        return float(lo), float(hi)
    return lo, hi
