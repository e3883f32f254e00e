"""Progress bars that reach the terminal, also from inside a papermill kernel.

A kernel's ``sys.stderr`` goes into the notebook only, so a bar written there is invisible in
the terminal that runs ``make figures``.  :func:`bar` writes to a duplicate of the process's
file descriptor 2 instead: in a terminal that is the terminal; in a kernel ipykernel forwards
what reaches the descriptor to the notebook *and* echoes it to the terminal that launched the
kernel, so one updating line (``\\r``) shows done / total, rate and time left there.  Plain
text (``tqdm.std``), so no ``ipywidgets`` is needed and none is asked for.
"""

from __future__ import annotations

import os

__all__ = ["bar", "terminal_stream"]

_STREAM = None


def terminal_stream():
    """A text stream on a duplicate of file descriptor 2 (opened once per process)."""
    global _STREAM
    if _STREAM is None or _STREAM.closed:
        _STREAM = open(os.dup(2), "w", encoding="utf-8", errors="replace")
    return _STREAM


def bar(total: int, desc: str, unit: str, initial: int = 0, enabled: bool = True):
    """A ``tqdm`` bar on :func:`terminal_stream`: ``desc``, done / ``total`` ``unit``, rate,
    elapsed and time left, redrawn at most twice a second; disabled (no output) unless
    ``enabled``."""
    from tqdm.std import tqdm
    return tqdm(total=total, initial=initial, desc=desc, unit=unit, file=terminal_stream(),
                mininterval=0.5, smoothing=0.1, ncols=100, disable=not enabled)
