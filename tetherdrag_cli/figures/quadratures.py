"""The quadrature comparison: error against drag evaluations per segment, one line per rule.

matplotlib, imported on use; no pyplot global state. Saving: :func:`tetherdrag_cli.figures.
convergence.save_figure`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..studies.quadratures import QuadratureComparison
from . import matplotlib_defaults

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Line colour and marker of each rule.
STYLE = {
    "midpoint": ("#1f77b4", "o", "midpoint (the note's 'multi')"),
    "trapezoid": ("#ff7f0e", "v", "trapezoid (MoorDyn)"),
    "gauss": ("#2ca02c", "s", "Gauss-Legendre"),
    "graded": ("#d62728", "D", "graded Gauss-Legendre"),
}


def quadrature_figure(results: Sequence[tuple[str, QuadratureComparison]], columns: int = 2) -> Figure:
    """One panel per case: the largest normalised error against drag evaluations, per rule.

    The largest of the errors of the total, the node forces and the moment (what the tolerances
    are checked against), rows the convergence study marks 'at floor' drawn hollow, and each
    tolerance a dotted line with the cheapest rule named.
    """
    matplotlib_defaults()
    from matplotlib.figure import Figure

    count = len(results)
    cols = min(columns, count)
    rows = (count + cols - 1) // cols
    fig = Figure(figsize=(6.2 * cols, 4.4 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    for k, (title, comparison) in enumerate(results):
        ax = axes[k // cols][k % cols]
        for name in comparison.studies:
            colour, marker, label = STYLE.get(name, ("#7f7f7f", "x", name))
            x = comparison.evaluations(name)
            y = comparison.worst_error(name)
            status = comparison.studies[name].sweep.status
            ok = np.isfinite(y) & (y > 0)
            ax.loglog(x[ok], y[ok], color=colour, lw=1.4, label=label)
            solid = ok & (status != "at floor")
            ax.scatter(x[solid], y[solid], color=colour, marker=marker, s=16, zorder=3)
            hollow = ok & (status == "at floor")
            ax.scatter(
                x[hollow], y[hollow], facecolors="none", edgecolors=colour, marker=marker, s=16, zorder=3
            )
        for cheap in comparison.cheapest:
            ax.axhline(cheap.tolerance, color="0.5", ls=":", lw=0.8)
            if cheap.quadrature is not None:
                text = f"{cheap.tolerance:g}: {cheap.quadrature}, {cheap.evaluations} evaluations"
                ax.annotate(
                    text,
                    (1.0, cheap.tolerance),
                    xycoords=("axes fraction", "data"),
                    ha="right",
                    va="bottom",
                    fontsize=7,
                    color="0.3",
                )
        ax.set_xlabel("drag evaluations per segment")
        ax.set_ylabel("largest error / |D_ref| (total, nodes, moment)")
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=8, loc="lower left")
    for k in range(count, rows * cols):
        axes[k // cols][k % cols].set_visible(False)
    return fig
