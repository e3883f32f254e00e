"""Fig. 2 of the paper, the racing strategy, drawn by code: each block named after the module
that implements it (:data:`BLOCKS`), so that the diagram cannot drift from the code (a test
imports every name it shows)."""

from __future__ import annotations

from dataclasses import dataclass

from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

__all__ = ["Block", "BLOCKS", "ARROWS", "plot_strategy_diagram"]


@dataclass(frozen=True)
class Block:
    """One box of the diagram."""

    key: str
    """Short name the arrows use."""
    title: str
    """What the block does (the paper's words)."""
    implementation: str
    """The ``racepaper`` object that does it (``module.Name``), printed under the title."""
    xy: tuple[float, float]
    """Centre of the box in the diagram's unit square."""
    colour: str = "#dbe9f6"
    """Face colour."""


#: The blocks of Fig. 2: the sensing, the mode decision, the two branches, the plant.
BLOCKS: tuple[Block, ...] = (
    Block("sim", "vehicles: dynamic bicycle model, 1 kHz, noise",
          "sim.Simulator / dynamics.VehicleModel", (0.50, 0.07), "#eeeeee"),
    Block("range", "opponents in the overtaking range? (eq. (5))",
          "planning.geometry.in_overtaking_range", (0.50, 0.92), "#fff2cc"),
    Block("strategy", "mode: LMPC alone, or overtake / follow",
          "strategy.RacingStrategy", (0.50, 0.77), "#fff2cc"),
    Block("lmpc", "Learning MPC on the stored laps",
          "controllers.lmpc.LMPC", (0.22, 0.47), "#d9ead3"),
    Block("bezier", "n+1 homotopic Bezier references",
          "planning.geometry.region_references", (0.78, 0.60)),
    Block("qps", "n+1 trajectory QPs (in parallel) + selection",
          "planning.trajectory.TrajectoryPlanner", (0.78, 0.44)),
    Block("mpccbf", "MPC with discrete-time CBFs (eq. (8))",
          "controllers.mpc_cbf.MPCCBF", (0.78, 0.28), "#f4cccc"),
)

#: Arrows between blocks: ``(from, to, label)``.
ARROWS: tuple[tuple[str, str, str], ...] = (
    ("sim", "range", "states of every car"),
    ("range", "strategy", ""),
    ("strategy", "lmpc", "none in range"),
    ("strategy", "bezier", "n in range"),
    ("bezier", "qps", ""),
    ("qps", "mpccbf", "selected trajectory"),
    ("lmpc", "sim", "u"),
    ("mpccbf", "sim", "u"),
)

_W, _H = 0.50, 0.10


def _edge(a: Block, b: Block) -> tuple[tuple[float, float], tuple[float, float]]:
    """Start and end points of an arrow from box ``a`` to box ``b`` (on their edges)."""
    (xa, ya), (xb, yb) = a.xy, b.xy
    if abs(yb - ya) * _W >= abs(xb - xa) * _H:          # mostly vertical
        sa, sb = (1 if yb > ya else -1), (1 if ya > yb else -1)
        return (xa, ya + sa * _H / 2), (xb, yb + sb * _H / 2)
    sa, sb = (1 if xb > xa else -1), (1 if xa > xb else -1)
    return (xa + sa * _W / 2, ya), (xb + sb * _W / 2, yb)


def plot_strategy_diagram(blocks=BLOCKS, arrows=ARROWS) -> Figure:
    """Fig. 2: the racing strategy as boxes and arrows, each box titled by what it does and
    named by the ``racepaper`` object that does it.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt
    by_key = {b.key: b for b in blocks}
    unknown = [k for a in arrows for k in a[:2] if k not in by_key]
    if unknown:
        raise ValueError(f"arrows name unknown blocks: {sorted(set(unknown))}")
    fig, ax = plt.subplots(figsize=(9.0, 6.0))
    ax.set_xlim(-0.12, 1.06)
    ax.set_ylim(0.0, 1.0)
    ax.axis("off")
    for b in blocks:
        x, y = b.xy
        ax.add_patch(FancyBboxPatch((x - _W / 2, y - _H / 2), _W, _H,
                                    boxstyle="round,pad=0.005,rounding_size=0.015",
                                    facecolor=b.colour, edgecolor="0.3", linewidth=1.0))
        ax.text(x, y + 0.017, b.title, ha="center", va="center", fontsize=8)
        ax.text(x, y - 0.022, f"racepaper.{b.implementation}", ha="center", va="center",
                fontsize=7, family="monospace", color="0.25")
    for src, dst, label in arrows:
        a, b = by_key[src], by_key[dst]
        if b.xy[1] > a.xy[1] + 0.5:                    # the feedback: around the left side
            x_side = min(x for x, _ in (bl.xy for bl in blocks)) - _W / 2 - 0.04
            (xa, ya), (xb, yb) = a.xy, b.xy
            ax.plot([xa - _W / 2, x_side, x_side, xb - _W / 2 - 0.01], [ya, ya, yb, yb],
                    color="0.2", linewidth=1.0)
            ax.add_patch(FancyArrowPatch((xb - _W / 2 - 0.02, yb), (xb - _W / 2, yb),
                                         arrowstyle="-|>", mutation_scale=12, color="0.2"))
            if label:
                ax.text(x_side + 0.01, 0.5 * (ya + yb), label, fontsize=7.5, rotation=90,
                        ha="left", va="center", color="0.15", style="italic")
            continue
        (x0, y0), (x1, y1) = _edge(a, b)
        bend = 0.0
        if src in ("lmpc", "mpccbf") and dst == "sim":
            bend = 0.25 if src == "lmpc" else -0.25
        ax.add_patch(FancyArrowPatch((x0, y0), (x1, y1), arrowstyle="-|>", mutation_scale=12,
                                     color="0.2", linewidth=1.0,
                                     connectionstyle=f"arc3,rad={bend}"))
        if label:
            ax.text(0.5 * (x0 + x1) + 0.01, 0.5 * (y0 + y1), label, fontsize=7.5,
                    ha="left", va="center", color="0.15", style="italic")
    ax.set_title("Fig. 2: the racing strategy (each block: what it does, and where)",
                 fontsize=10)
    return fig
