"""Writers of the tables: CSV (the data), Markdown (for reading) and LaTeX, with stable bytes.

Every float is rounded to a fixed number of decimals (:data:`DECIMALS`) before it is written,
so equal tables give identical files.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["DECIMALS", "markdown_table", "latex_table", "write_table"]

#: Decimals of every float written by :func:`write_table` (stable bytes).
DECIMALS = 4


def _rounded(df: pd.DataFrame, decimals: int) -> pd.DataFrame:
    out = df.copy()
    for c in out.columns:
        if pd.api.types.is_float_dtype(out[c]):
            out[c] = out[c].round(decimals) + 0.0       # + 0.0: no "-0.0000"
    return out


def _cell(v, decimals: int) -> str:
    if v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (float, np.floating)):
        return f"{float(v) + 0.0:.{decimals}f}"
    return str(v)


def _shown(df: pd.DataFrame, decimals: int) -> pd.DataFrame:
    """The cells as text (:func:`_cell`), the column names as strings."""
    shown = pd.DataFrame({str(c): [_cell(v, decimals) for v in df[c]] for c in df.columns},
                         columns=[str(c) for c in df.columns])
    return shown


def _numeric(df: pd.DataFrame) -> list[bool]:
    return [pd.api.types.is_numeric_dtype(df[c]) and not pd.api.types.is_bool_dtype(df[c])
            for c in df.columns]


def markdown_table(df: pd.DataFrame, decimals: int = DECIMALS, caption: str | None = None) -> str:
    """A GitHub/pandoc pipe table of ``df``, written by :meth:`pandas.DataFrame.to_markdown`
    (``tabulate``), numeric columns right-aligned.

    Parameters
    ----------
    df : pandas.DataFrame
        The table (its index is not written).
    decimals : int
        Decimals of every float; NaN/NA is an empty cell, booleans are ``yes``/``no``.
    caption : str, optional
        Written before the table as ``Table: <caption>`` (pandoc's caption syntax).

    Returns
    -------
    str
        The Markdown text, ending with a newline.
    """
    def esc(s):
        return str(s).replace("|", r"\|").replace("\n", " ")

    shown = _shown(df, decimals).map(esc)
    shown.columns = [esc(c) for c in shown.columns]
    align = ["right" if num else "left" for num in _numeric(df)]
    text = shown.to_markdown(index=False, tablefmt="pipe", colalign=align, disable_numparse=True)
    text = text.rstrip("\n") + "\n"
    if caption:
        text = f"Table: {esc(caption)}\n\n" + text
    return text


_LATEX_SPECIAL = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#",
                  "_": r"\_", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}",
                  "^": r"\textasciicircum{}", "<": r"\textless{}", ">": r"\textgreater{}"}


def _latex_escape(s: str) -> str:
    return "".join(_LATEX_SPECIAL.get(ch, ch) for ch in str(s))


def latex_table(df: pd.DataFrame, caption: str, label: str, decimals: int = DECIMALS) -> str:
    """A LaTeX ``table`` (booktabs) of ``df`` with ``caption`` and ``label``, written by
    :meth:`pandas.DataFrame.to_latex` (its ``Styler``, jinja2).

    Parameters
    ----------
    df : pandas.DataFrame
        The table (its index is not written).
    caption : str
        Caption (plain text; LaTeX's special characters are escaped).
    label : str
        LaTeX label, e.g. ``"tab:table3"``.
    decimals : int
        Decimals of every float; the cells read as in the Markdown table.

    Returns
    -------
    str
        The LaTeX text.
    """
    shown = _shown(df, decimals)                 # the same cell text as the Markdown table
    align = "".join("r" if num else "l" for num in _numeric(df))
    # cells are strings (already formatted); escape them and the header ourselves
    esc = shown.map(_latex_escape)
    esc.columns = [_latex_escape(c) for c in shown.columns]
    return esc.to_latex(index=False, escape=False, caption=_latex_escape(caption), label=label,
                        column_format=align)


def write_table(df: pd.DataFrame, stem, caption: str, decimals: int = DECIMALS) -> dict[str, Path]:
    """Write ``stem.csv`` (the data), ``stem.md`` and ``stem.tex``; the folder is created.

    Parameters
    ----------
    df : pandas.DataFrame
        The table (its index is not written).
    stem : str or os.PathLike
        Target path without suffix, e.g. ``"../tables/table3"``; its name is also the LaTeX
        label (``tab:<name>``).
    caption : str
        Caption of the Markdown and LaTeX tables (state the definitions in it; see
        :data:`CAPTIONS`).
    decimals : int
        Every float is rounded to this many decimals and written with exactly as many, so
        equal inputs give identical bytes (default :data:`DECIMALS`).

    Returns
    -------
    dict of str to pathlib.Path
        ``{"csv": ..., "md": ..., "tex": ...}``.

    Raises
    ------
    ValueError
        For an empty table, a table without columns or an empty caption.
    """
    if not isinstance(df, pd.DataFrame) or df.shape[1] == 0 or len(df) == 0:
        raise ValueError("write_table: expected a non-empty DataFrame")
    if not isinstance(caption, str) or not caption.strip():
        raise ValueError("write_table: the caption must be a non-empty string")
    decimals = int(decimals)
    base = Path(stem)
    if base.suffix.lower() in (".csv", ".md", ".tex"):
        base = base.with_suffix("")
    base.parent.mkdir(parents=True, exist_ok=True)
    data = _rounded(df.reset_index(drop=True), decimals)
    paths = {"csv": base.parent / f"{base.name}.csv", "md": base.parent / f"{base.name}.md",
             "tex": base.parent / f"{base.name}.tex"}
    csv = data.to_csv(index=False, float_format=f"%.{decimals}f", lineterminator="\n")
    paths["csv"].write_bytes(csv.encode("utf-8"))
    paths["md"].write_bytes(markdown_table(data, decimals, caption).encode("utf-8"))
    paths["tex"].write_bytes(latex_table(data, caption, f"tab:{base.name}", decimals)
                             .encode("utf-8"))
    return paths
