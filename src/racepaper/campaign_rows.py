"""Checked reads of the campaigns' per-case rows, shared by the tables
(:mod:`racepaper.tables`) and their figures (:mod:`racepaper.figures.campaigns`).

Each reader names the table (``what``) and the column in its error: a missing or duplicated
row, a non-numeric or negative count, a flag that is not boolean, a case in no speed bin, a
track without cases.  Nothing is dropped silently.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from .campaign import wilson_interval
from .track import PAPER_TRACK

__all__ = ["bin_label"]

_BASE_COLS = ("case", "n_opponents", "speed_lo", "speed_hi", "complete", "success",
              "collisions", "departures", "deadlock")


def _require(df, cols: Sequence[str], what: str, unique: Sequence[str] | None = None
             ) -> pd.DataFrame:
    if not isinstance(df, pd.DataFrame):
        raise TypeError(f"{what}: expected a pandas DataFrame, got {type(df).__name__}")
    if len(df) == 0:
        raise ValueError(f"{what}: the table is empty (no cases)")
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise ValueError(f"{what}: missing column(s) {', '.join(missing)}")
    key = [c for c in (("campaign", "case") if unique is None else unique) if c in df.columns]
    dup = df.duplicated(key) if key else np.zeros(len(df), dtype=bool)
    if dup.any():
        first = df.loc[dup, key].iloc[0].to_dict()
        raise ValueError(f"{what}: {int(dup.sum())} duplicated row(s) of {key}, first {first}")
    return df


def _numeric(df, col: str, what: str) -> np.ndarray:
    try:
        return pd.to_numeric(df[col], errors="raise").to_numpy(float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what}: column {col} is not numeric ({exc})") from None


def _count(df, col: str, what: str) -> np.ndarray:
    v = _numeric(df, col, what)
    if not np.all(np.isfinite(v)) or np.any(v < 0) or np.any(v != np.round(v)):
        raise ValueError(f"{what}: column {col} must hold non-negative integers")
    return v.astype(np.int64)


_TRUE = {"true", "1", "yes", "1.0"}
_FALSE = {"false", "0", "no", "0.0"}


def _flag(df, col: str, what: str) -> np.ndarray:
    s = df[col]
    if s.dtype == bool:
        return s.to_numpy(bool)
    out = []
    for v in s.tolist():
        if isinstance(v, (bool, np.bool_)):
            out.append(bool(v))
            continue
        t = str(v).strip().lower()
        if t in _TRUE:
            out.append(True)
        elif t in _FALSE:
            out.append(False)
        else:
            raise ValueError(f"{what}: column {col} must be boolean, got {v!r}")
    return np.asarray(out, dtype=bool)


def _tracks(df, tracks, what: str) -> list[str]:
    """The tracks of ``df`` in table order (``tracks`` or the paper's first, then by name)."""
    have = [str(v) for v in pd.unique(df["track"])] if "track" in df.columns else [PAPER_TRACK]
    if tracks is None:
        return sorted(have, key=lambda t: (t != PAPER_TRACK, t))
    tracks = [str(t) for t in tracks]
    missing = [t for t in tracks if t not in have]
    if missing:
        raise ValueError(f"{what}: no case on track(s) {', '.join(missing)} (have "
                         f"{', '.join(have)})")
    extra = [t for t in have if t not in tracks]
    if extra:
        raise ValueError(f"{what}: cases on track(s) {', '.join(extra)} not among {tracks}")
    return tracks


def _per_track(df, tracks, what: str, build) -> pd.DataFrame:
    """``build(sub_df)`` for every track's cases, stacked, a ``track`` column first."""
    out = []
    for tr in _tracks(df, tracks, what):
        sub = df[df["track"].astype(str) == tr] if "track" in df.columns else df
        block = build(sub.reset_index(drop=True), tr)
        block.insert(0, "track", tr)
        out.append(block)
    return pd.concat(out, ignore_index=True)


def bin_label(b: tuple[float, float]) -> str:
    """Label of a speed bin ``(low, high)`` [m/s], e.g. ``"0.0-0.4"``.

    Parameters
    ----------
    b : (float, float)
        The bin's bounds.

    Returns
    -------
    str
    """
    return f"{float(b[0]):.1f}-{float(b[1]):.1f}"


def _bin_index(df, bins, what: str) -> np.ndarray:
    bins = tuple((float(a), float(b)) for a, b in bins)
    if not bins:
        raise ValueError(f"{what}: at least one speed bin is needed")
    lo, hi = _numeric(df, "speed_lo", what), _numeric(df, "speed_hi", what)
    idx = np.full(len(df), -1)
    for k, (a, b) in enumerate(bins):
        idx[np.isclose(lo, a, rtol=0, atol=1e-9) & np.isclose(hi, b, rtol=0, atol=1e-9)] = k
    if np.any(idx < 0):
        j = int(np.flatnonzero(idx < 0)[0])
        raise ValueError(f"{what}: {int(np.sum(idx < 0))} case(s) in no speed bin of "
                         f"{[bin_label(b) for b in bins]}, first speed_lo={lo[j]}, "
                         f"speed_hi={hi[j]}")
    return idx


def _wilson(k: int, n: int) -> tuple[float, float]:
    lo, hi = wilson_interval(k, n)
    return float(lo), float(hi)


def _rate(k: int, n: int) -> float:
    return k / n if n > 0 else math.nan


def _outcomes(df, what):
    return {"complete": _flag(df, "complete", what), "success": _flag(df, "success", what),
            "deadlock": _flag(df, "deadlock", what),
            "collisions": _count(df, "collisions", what),
            "departures": _count(df, "departures", what)}


def _success_block(o, m) -> dict:
    """The outcome columns of the cases selected by ``m`` (``o``: :func:`_outcomes`): counts,
    the success rate with its Wilson interval, and the failure kinds."""
    n = int(m.sum())
    k = int((m & o["success"]).sum())
    lo, hi = _wilson(k, n)
    return {"cases": n, "successes": k, "success_rate": _rate(k, n), "ci_low": lo,
            "ci_high": hi, "collision_cases": int((m & (o["collisions"] > 0)).sum()),
            "departure_cases": int((m & (o["departures"] > 0)).sum()),
            "deadlocks": int((m & o["deadlock"]).sum()),
            "incomplete_cases": int((m & ~o["complete"]).sum())}
