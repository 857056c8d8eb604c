"""Figures of the convergence study (matplotlib, imported on use; no pyplot global state).

:func:`convergence_figure` draws one log-log panel per case: the normalised error of each of the
four quantities against ``N_E`` (one line per quantity, markers at the sweep points, hollow
markers near the floor), the fitted power laws as dashed lines with their slopes in the
legend, the shaded fit range, the reference's error estimate as a horizontal floor, and the
smoothing-bias floor where it matters. :func:`save_figure` writes it in the format given by the
file's suffix.

Every artist a test may look for carries a ``gid``: ``error:<quantity>``, ``fit:<quantity>``,
``floor:reference`` and ``floor:smoothing``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError
from ..io.outputs import Transaction, atomic_file
from ..physics.models import QUANTITIES
from ..studies.convergence import Convergence

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: Output formats by file suffix.
FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}

LABELS = {
    "total": "total drag D",
    "upper": "upper node F_u",
    "lower": "lower node F_l",
    "moment": "moment tau",
}
_STYLE = {
    "total": ("#1f77b4", "o"),
    "upper": ("#d62728", "s"),
    "lower": ("#2ca02c", "^"),
    "moment": ("#9467bd", "D"),
}


def plot_format(path: str | Path) -> str:
    """The format of ``path`` by its suffix: 'png', 'svg' or 'pdf'.

    Raises
    ------
    InputError
        For any other suffix.

    Examples
    --------
    >>> plot_format("conv.PNG")
    'png'
    """
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise InputError(
            str(path), "", f"unknown plot format {suffix or '(no suffix)'!r}; use .png, .svg or .pdf"
        )
    return FORMATS[suffix]


def _panel(ax: Axes, key: Axes, result: Convergence, title: str) -> None:
    from matplotlib.lines import Line2D
    from matplotlib.ticker import FuncFormatter, NullFormatter

    sweep, fit = result.sweep, result.fit
    n = sweep.n_elements.astype(float)
    if fit.fit_range is not None:
        ax.axvspan(*fit.fit_range, color="0.93", zorder=0, lw=0)
    near = np.isin(sweep.status, ("near floor", "at floor"))
    data, fits = [], []
    for q in QUANTITIES:
        colour, marker = _STYLE[q]
        e = np.where(np.isfinite(sweep.error[q]) & (sweep.error[q] > 0.0), sweep.error[q], np.nan)
        # The measured errors: markers joined by a faint line, so that the dashed fit stays visible.
        (line,) = ax.plot(
            n,
            e,
            color=colour,
            marker=marker,
            ms=4.5,
            lw=0.8,
            alpha=0.9,
            label=LABELS[q],
            gid=f"error:{q}",
            zorder=3,
        )
        data.append(line)
        if near.any():
            ax.plot(n[near], e[near], ls="none", marker=marker, ms=4.5, mfc="white", mec=colour, zorder=4)
        p, c = fit.order[q], fit.coefficient[q]
        if math.isfinite(p):
            (dashed,) = ax.plot(
                n,
                c * n**-p,
                color=colour,
                ls=(0, (4, 2.5)),
                lw=1.6,
                alpha=0.75,
                label=f"slope -{p:.2f}",
                gid=f"fit:{q}",
                zorder=2,
            )
            fits.append(dashed)
    floors = []
    estimate = result.reference.error_estimate
    if estimate > 0.0 and math.isfinite(estimate):
        floors.append(
            ax.axhline(
                estimate,
                color="0.35",
                ls=":",
                lw=1.4,
                label="reference error estimate",
                gid="floor:reference",
            )
        )
    bias = np.max(np.stack([sweep.smoothing_bias[q] for q in QUANTITIES]), axis=0)
    if np.any(bias > max(estimate, 1e-14)):
        (line,) = ax.plot(
            n,
            np.where(bias > 0.0, bias, np.nan),
            color="0.35",
            ls="-.",
            lw=1.1,
            label="smoothing bias of epsilon",
            gid="floor:smoothing",
        )
        floors.append(line)
    if near.any():
        floors.append(
            Line2D(
                [],
                [],
                ls="none",
                marker="o",
                ms=4.5,
                mfc="white",
                mec="0.3",
                label="near or at the floor: not fitted",
            )
        )
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlim(n[0] / 1.4, n[-1] * 1.4)
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:.0f}"))
    ax.xaxis.set_minor_formatter(NullFormatter())
    if len(n) > 1 and n[-1] / n[0] > 2**12:  # keep the integer tick labels apart
        ax.xaxis.set_major_locator(_power_of_two_locator(n[0], n[-1]))
    finite = np.concatenate(
        [sweep.error[q][np.isfinite(sweep.error[q]) & (sweep.error[q] > 0)] for q in QUANTITIES]
    )
    if finite.size:
        low = min(float(finite.min()), estimate if estimate > 0 else float(finite.min()))
        ax.set_ylim(low / 10.0, float(finite.max()) * 10.0)
    ax.set_xlabel("number of elements N_E")
    ax.set_ylabel("normalised error [-]")
    ax.set_title(title, fontsize=10, loc="left")
    ax.grid(True, which="major", color="0.85", lw=0.6)
    # In the panel's own legend column: quantity | fitted slope side by side, then the floors.
    key.axis("off")
    if fit.fit_range is None:
        heading = "no order fitted"
    else:
        heading = f"least-squares fit over N_E {fit.fit_range[0]}..{fit.fit_range[1]} (shaded)"
        if not fit.stable:
            heading += "\nuncertain: the local slopes do not settle"
    legend = key.legend(
        handles=data + fits,
        ncol=2 if len(fits) == len(data) else 1,
        fontsize=8,
        loc="upper left",
        borderaxespad=0.0,
        frameon=False,
        title=heading,
        title_fontsize=8,
        alignment="left",
        columnspacing=1.2,
    )
    if floors:
        key.add_artist(legend)
        key.legend(
            handles=floors,
            fontsize=8,
            loc="lower left",
            borderaxespad=0.0,
            frameon=False,
            title="floor",
            title_fontsize=8,
            alignment="left",
        )


def _power_of_two_locator(first: float, last: float) -> Any:
    from matplotlib.ticker import FixedLocator

    k0, k1 = math.floor(math.log2(first)), math.ceil(math.log2(last))
    step = 2 if k1 - k0 <= 16 else 4
    return FixedLocator([2.0**k for k in range(k0, k1 + 1, step)])


def convergence_figure(results: Sequence[tuple[str, Convergence]], columns: int = 2) -> Figure:
    """A figure with one convergence panel per case.

    Parameters
    ----------
    results : sequence of (str, Convergence)
        Case name (the panel's title) and its study.
    columns : int
        Panels per row when there are several.

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot; save it with :func:`save_figure`.

    Examples
    --------
    >>> from tetherdrag_cli.io.case import load_case
    >>> from tetherdrag_cli.studies.convergence import convergence_case
    >>> fig = convergence_figure([("example", convergence_case(load_case("cases/note-worked-example.toml")))])
    >>> sorted(l.get_gid() for l in fig.axes[0].get_lines() if str(l.get_gid()).startswith("error:"))
    ['error:lower', 'error:moment', 'error:total', 'error:upper']
    """
    from matplotlib.figure import Figure

    if not results:
        raise ValueError("no results to plot")
    cols = min(columns, len(results))
    rows = math.ceil(len(results) / cols)
    fig = Figure(figsize=(9.0 * cols, 4.4 * rows), layout="constrained")
    grid = fig.add_gridspec(rows, 2 * cols, width_ratios=[1.0, 0.5] * cols)
    for k, (name, result) in enumerate(results):
        r, c = divmod(k, cols)
        ax = fig.add_subplot(grid[r, 2 * c])
        key = fig.add_subplot(grid[r, 2 * c + 1])
        title = f"{name}\nrule '{result.rule}', epsilon = {result.epsilon:g}, L = {result.length:.4g} m"
        _panel(ax, key, result, title)
    return fig


def save_figure(
    fig: Figure, path: str | Path, transaction: Transaction | None = None, option: str = "--plot"
) -> None:
    """Write ``fig`` to ``path`` as PNG, SVG or PDF, by the suffix, atomically
    (:mod:`tetherdrag_cli.io.outputs`): with ``transaction``, renamed into place when it commits.

    Raises
    ------
    InputError
        For an unknown suffix, or when the file cannot be written (a full disk included).
    """
    fmt = plot_format(path)
    if transaction is None:
        with atomic_file(path, "wb", option) as handle:
            fig.savefig(handle, format=fmt, dpi=150)
    else:
        with transaction.file(path, "wb", option) as handle:
            fig.savefig(handle, format=fmt, dpi=150)
