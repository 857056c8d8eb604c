"""Figures of the convergence study (matplotlib, imported on use; no pyplot global state).

:func:`convergence_figure` draws one log-log panel per case: the normalised error of each of the
four quantities against ``N_E`` (one line per quantity, markers at the sweep points, hollow
markers near the floor), the fitted power laws as dashed lines with their slopes in the
legend, the shaded fit range, the reference's error estimate as a horizontal floor, and the
smoothing-bias floor where it matters. :func:`save_figure` writes it in the format given by the
file's suffix.

Every artist a test may look for carries a ``gid``: ``error:<quantity>``, ``fit:<quantity>``,
``floor:reference``, ``floor:smoothing``, ``tolerance:<tol>`` and ``needed:<tol>``; with a
flexible tether (``Convergence.straight``), ``floor:straight:<quantity>``, the straight segment's
error against it as a horizontal line in the quantity's colour.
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
from . import as_plain_text, matplotlib_defaults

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
SHORT = {"total": "total D", "upper": "upper F_u", "lower": "lower F_l", "moment": "moment tau"}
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


#: Line styles of the measured errors, so that coinciding curves stay apart in grey print too.
_LINES = {"total": "-", "upper": (0, (5, 2)), "lower": (0, (3, 1.5, 1, 1.5)), "moment": (0, (1, 1.2))}
#: Horizontal offsets of the four quantities' markers (factors of N_E), so that coinciding
#: points stay visible side by side.
_OFFSET = {"total": 0.955, "upper": 0.985, "lower": 1.015, "moment": 1.045}
#: The y range shows at most this many decades below the smallest error, so that a floor far
#: under the data (the reference estimate, often 1e-14) does not leave the panel empty.
FLOOR_DECADES = 1.0


def _panel(ax: Axes, key: Axes, result: Convergence, title: str, subtitle: str, small: bool) -> None:
    from matplotlib.lines import Line2D

    fs = 7 if small else 8
    sweep, fit = result.sweep, result.fit
    n = sweep.n_elements.astype(float)
    if fit.fit_range is not None:
        ax.axvspan(*fit.fit_range, color="0.94", zorder=0, lw=0)
    near = np.isin(sweep.status, ("near floor", "at floor"))
    data, fits = _draw_errors(ax, result, n, near, small)
    # Tolerances, and a marker at each answer on its line.
    answers = [float(e.n_elements) for e in result.needed if e.n_elements is not None]
    extra = _draw_error_models(ax, result, n, answers)
    _draw_tolerances(ax, result, fs)
    floors = [extra] if extra is not None else []
    if fits:
        floors.insert(
            0,
            Line2D([], [], color="0.4", ls=(0, (4, 2.5)), lw=1.2, alpha=0.6, label="least-squares power law"),
        )
    low, high = _error_range(result)
    floor_handles, bottom = _draw_floors(ax, result, n, near, low / 10.0**FLOOR_DECADES)
    floor_handles += _draw_straight_floors(ax, result)
    _format_axes(ax, n, answers, bottom, high, subtitle, small)
    _draw_key(key, result, data + floors + floor_handles, fs)


def _draw_errors(
    ax: Axes, result: Convergence, n: Any, near: Any, small: bool
) -> tuple[list[Any], list[Any]]:
    """The measured error of each quantity against ``N_E`` (hollow markers ``near`` the floor) and
    its least-squares power law over the fit range: the lines of both."""
    sweep, fit = result.sweep, result.fit
    data, fits = [], []
    for q in QUANTITIES:
        colour, marker = _STYLE[q]
        e = np.where(np.isfinite(sweep.error[q]) & (sweep.error[q] > 0.0), sweep.error[q], np.nan)
        x = n * _OFFSET[q]
        (line,) = ax.plot(
            x,
            e,
            color=colour,
            marker=marker,
            ms=3.2 if small else 4.0,
            ls=_LINES[q],
            lw=0.9,
            alpha=0.95,
            label=f"{SHORT[q]}: slope {_slope(fit.order[q])} fitted, -{result.predicted.value[q]:.3g} predicted",
            gid=f"error:{q}",
            zorder=3,
        )
        data.append(line)
        if near.any():
            ax.plot(
                x[near],
                e[near],
                ls="none",
                marker=marker,
                ms=3.2 if small else 4.0,
                mfc="white",
                mec=colour,
                zorder=4,
            )
        p, c = fit.order[q], fit.coefficient[q]
        if math.isfinite(p) and fit.fit_range is not None:
            inside = (n >= fit.fit_range[0]) & (n <= fit.fit_range[1])
            (dashed,) = ax.plot(
                n[inside],
                c * n[inside] ** -p,
                color=colour,
                ls=(0, (4, 2.5)),
                lw=1.2,
                alpha=0.45,
                gid=f"fit:{q}",
                zorder=2,
            )
            fits.append(dashed)
    return data, fits


def _draw_error_models(ax: Axes, result: Convergence, n: Any, answers: list[float]) -> Any:
    """The error models beyond the sweep, up to the largest answer; their legend handle (``None``
    when every answer is in the sweep)."""
    from matplotlib.lines import Line2D

    beyond = max([n[-1], *answers])
    if beyond > n[-1]:
        x = np.geomspace(n[-1], beyond * 1.3, 40)
        for q in QUANTITIES:
            solver = getattr(result.models[q], "_solver", None)
            if solver is None or not solver.candidates:
                continue
            model = solver.candidates[solver.best]
            ax.plot(
                x,
                [model(float(v)) for v in x],
                color=_STYLE[q][0],
                ls=(0, (2, 2)),
                lw=0.9,
                alpha=0.8,
                gid=f"model:{q}",
            )
        kinds = sorted({m.kind for m in result.models.values() if m.kind != "none"})
        extra = Line2D(
            [],
            [],
            color="0.4",
            ls=(0, (2, 2)),
            lw=0.9,
            label=f"error model beyond the sweep ({', '.join(kinds)})",
        )
    else:
        extra = None
    return extra


def _draw_tolerances(ax: Axes, result: Convergence, fs: int) -> None:
    """A horizontal line at each tolerance and a marker (open: beyond the sweep) at its answer."""
    for need in result.needed:
        ax.axhline(
            need.tolerance, color="0.5", lw=0.7, ls=(0, (1, 2)), zorder=1, gid=f"tolerance:{need.tolerance:g}"
        )
        if need.n_elements is not None:
            colour, marker = _STYLE.get(need.quantity, ("0.15", "*"))
            ax.plot(
                [need.n_elements],
                [need.tolerance],
                ls="none",
                marker=marker if need.quantity != "all" else "*",
                ms=8 if need.quantity == "all" else 6,
                mfc=colour if not need.extrapolated else "white",
                mec=colour,
                mew=1.0,
                zorder=6,
                gid=f"needed:{need.tolerance:g}",
            )
            ax.annotate(
                f"{need.n_elements}",
                (need.n_elements, need.tolerance),
                xytext=(4, 3),
                textcoords="offset points",
                fontsize=fs - 1,
                color="0.2",
                zorder=7,
            )


def _error_range(result: Convergence) -> tuple[float, float]:
    """The smallest and largest positive error of the sweep and the tolerances [-]."""
    sweep = result.sweep
    finite = np.concatenate(
        [sweep.error[q][np.isfinite(sweep.error[q]) & (sweep.error[q] > 0)] for q in QUANTITIES]
    )
    tols = [e.tolerance for e in result.needed] + _straight_floor_values(result)
    low = float(min(finite.min(), *tols)) if finite.size else 1e-16
    high = float(max(finite.max(), *tols)) if finite.size else 1.0
    return low, high


def _straight_floor_values(result: Convergence) -> list[float]:
    """The straight segment's floor of each quantity that has one (finite, > 0) [-]."""
    if result.straight is None:
        return []
    return [f for q in QUANTITIES if math.isfinite(f := result.straight.floor[q]) and f > 0.0]


#: Line style of the straight segment's floor.
_STRAIGHT_LINE = (0, (7, 2, 1.5, 2))


def _draw_straight_floors(ax: Axes, result: Convergence) -> list[Any]:
    """The straight segment's error against the flexible tether, one horizontal line per quantity
    in its colour; the legend's handle, only when a line is drawn."""
    from matplotlib.lines import Line2D

    if result.straight is None:
        return []
    drawn = False
    for q in QUANTITIES:
        floor = result.straight.floor[q]
        if math.isfinite(floor) and floor > 0.0:
            ax.axhline(
                floor,
                color=_STYLE[q][0],
                ls=_STRAIGHT_LINE,
                lw=1.3,
                alpha=0.8,
                zorder=2,
                gid=f"floor:straight:{q}",
            )
            drawn = True
    if not drawn:
        return []
    # the quantity the answers are for (the one asked for), else the largest of all
    asked = result.needed[0].quantity if result.needed else "all"
    useful = result.straight.elements_useful(asked)
    past = f": N_E past {useful} buys nothing" if useful is not None else ""
    if useful is not None and asked != "all":
        past += f" ({SHORT.get(asked, asked)})"
    return [Line2D([], [], color="0.3", ls=_STRAIGHT_LINE, lw=1.3, label=f"straight segment{past}")]


def _draw_floors(ax: Axes, result: Convergence, n: Any, near: Any, bottom: float) -> tuple[list[Any], float]:
    """The reference's estimate and the smoothing bias as floors, and the legend entries of the
    hollow markers and the tolerances; the handles and the y axis' bottom (lowered to show the
    estimate)."""
    from matplotlib.lines import Line2D

    sweep = result.sweep
    floors: list[Any] = []
    estimate = result.reference.error_estimate
    if estimate > 0.0 and math.isfinite(estimate):
        if estimate >= bottom:
            floors.append(
                ax.axhline(
                    estimate,
                    color="0.35",
                    ls=":",
                    lw=1.2,
                    label="reference error estimate",
                    gid="floor:reference",
                )
            )
            bottom = min(bottom, estimate / 3.0)
        else:
            floors.append(
                Line2D(
                    [],
                    [],
                    color="0.35",
                    ls=":",
                    lw=1.2,
                    label=f"reference estimate {estimate:.0e} (below the axis)",
                )
            )
    bias = np.max(np.stack([sweep.smoothing_bias[q] for q in QUANTITIES]), axis=0)
    if np.any(bias > max(estimate, 1e-14)) and np.count_nonzero(bias >= bottom) >= 2:  # a visible line
        (line,) = ax.plot(
            n,
            np.where(bias >= bottom, bias, np.nan),
            color="0.35",
            ls="-.",
            lw=1.0,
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
                ms=4,
                mfc="white",
                mec="0.3",
                label="near or at the floor: not fitted",
            )
        )
    if result.needed:
        floors.append(
            Line2D(
                [],
                [],
                color="0.5",
                lw=0.7,
                ls=(0, (1, 2)),
                marker="*",
                ms=7,
                mfc="0.15",
                mec="0.15",
                label="tolerance, N_E needed (open: beyond the sweep)",
            )
        )
    return floors, bottom


def _format_axes(
    ax: Axes, n: Any, answers: list[float], bottom: float, high: float, subtitle: str, small: bool
) -> None:
    """Log scales (N_E in powers of two, room for the answers beyond the sweep), limits from
    ``bottom`` to above ``high``, labels, the subtitle and the grid."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    fs = 7 if small else 8
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    right = max([n[-1], *answers])
    ax.set_xlim(n[0] / 1.4, right * (2.4 if right > n[-1] else 1.6))  # room for the label
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:.0f}"))
    ax.xaxis.set_minor_formatter(NullFormatter())
    if right / n[0] > 2 ** (8 if small else 12):  # keep the integer tick labels apart
        ax.xaxis.set_major_locator(_power_of_two_locator(n[0], right, 4 if small else 2))
    ax.set_ylim(bottom, high * 3.0)
    ax.yaxis.set_major_locator(LogLocator(numticks=8 if small else 12))
    ax.set_xlabel("number of elements N_E", fontsize=fs + 1)
    ax.set_ylabel("normalised error [-]", fontsize=fs + 1)
    ax.tick_params(labelsize=fs)
    # The conditions in a smaller subtitle over the plot (the title is the panel's suptitle).
    ax.set_title(subtitle, fontsize=fs, loc="left", color="0.25")
    ax.grid(True, which="major", color="0.88", lw=0.5)


def _draw_key(key: Axes, result: Convergence, handles: list[Any], fs: int) -> None:
    """The legend column (or row, at column width): quantity | its slopes, then the floors."""
    fit = result.fit
    key.axis("off")
    if fit.fit_range is None:
        heading = "no order fitted"
    else:
        heading = f"slopes: least-squares over N_E {fit.fit_range[0]}..{fit.fit_range[1]} (shaded)"
        if not fit.stable:
            heading += "\n" + ("the error oscillates" if result.is_oscillating else "the local slopes drift")
    key.legend(
        handles=handles,
        ncol=1,
        fontsize=fs,
        loc="upper left",
        borderaxespad=0.0,
        frameon=False,
        title=heading,
        title_fontsize=fs,
        alignment="left",
        handlelength=2.6,
    )


#: The predicted order's cause in a few words, per feature (the full text is in the table/JSON).
SHORT_CAUSES = {
    "ground-power-rest": "a node at rest on the ground in a power-law wind",
    "ground-power-moving": "a moving node on the ground in a power-law wind",
    "log-z0-node": "a node at the log wind's z0 (order 2 only for N_E >> dz/z0)",
    "log-z0-inside": "the log wind's z0 inside (a kink; order 2 for N_E >> dz/z0)",
    "table-height": "kinks at the wind table's heights",
    "zero-apparent-wind": "the apparent wind passing through zero",
    "parallel": "the tether parallel to the apparent wind (a kink)",
    "measured": "exponent measured from the density",
}


def _short_cause(result: Convergence) -> str:
    features = result.predicted.features
    return "; ".join(SHORT_CAUSES.get(f, f) for f in features) if features else "a smooth drag density"


def _orders(result: Convergence) -> str:
    values = sorted({f"{v:.3g}" for v in result.predicted.value.values()})
    return "/".join(values)


def _slope(p: float) -> str:
    return f"-{p:.2f}" if math.isfinite(p) else "-"


def _power_of_two_locator(first: float, last: float, step: int = 2) -> Any:
    from matplotlib.ticker import FixedLocator

    k0, k1 = math.floor(math.log2(first)), math.ceil(math.log2(last))
    step = step if k1 - k0 <= 16 else 2 * step
    return FixedLocator([2.0**k for k in range(k0, k1 + 1, step)])


#: A journal's column width [in].
COLUMN_WIDTH = 3.5
#: The narrowest panel [in] that holds its legend beside the plot (matplotlib's constrained
#: layout collapses the axes below it, with a warning): a narrower figure gets fewer panels per
#: row, and below it one panel per row with the legend under it, as at ``COLUMN_WIDTH``.
WIDE_PANEL_WIDTH = 5.5
#: The narrowest figure [in] whose panel the layout still fits (``--plot-width``'s lower bound).
MIN_WIDTH = 3.0


def convergence_figure(
    results: Sequence[tuple[str, Convergence]],
    columns: int = 2,
    descriptions: Sequence[str] = (),
    width: float | None = None,
) -> Figure:
    """A figure with one convergence panel per case.

    Parameters
    ----------
    results : sequence of (str, Convergence)
        Case name (the panel's title) and its study.
    columns : int
        Panels per row when there are several.
    descriptions : sequence of str
        The cases' descriptions, added to the titles; the conditions (rule, epsilon, L, the
        predicted order's cause) go in a smaller subtitle.
    width : float, optional
        Width of the figure [in], at least ``MIN_WIDTH``; at ``COLUMN_WIDTH`` or less, one panel
        per row with its legend below it, in smaller type (a journal column); as many panels per
        row (up to ``columns``) as are ``WIDE_PANEL_WIDTH`` wide, the legend beside each, else
        one per row with the legend below. Default: 10 in per panel.

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot; save it with :func:`save_figure`.

    Raises
    ------
    ValueError
        Without results, or when a study has no defined error (zero drag).

    Examples
    --------
    >>> from tetherdrag_cli.io.case import load_case
    >>> from tetherdrag_cli.studies.convergence import convergence_case
    >>> fig = convergence_figure([("example", convergence_case(load_case("cases/note-worked-example.toml")))])
    >>> sorted(l.get_gid() for l in fig.axes[0].get_lines() if str(l.get_gid()).startswith("error:"))
    ['error:lower', 'error:moment', 'error:total', 'error:upper']
    """
    import textwrap

    matplotlib_defaults()
    from matplotlib.figure import Figure

    if not results:
        raise ValueError("no results to plot")
    for name, result in results:
        if not any(np.isfinite(result.sweep.error[q]).any() for q in QUANTITIES):
            raise ValueError(
                f"{name}: the errors are undefined (the reference drag is zero): nothing to plot"
            )
    cols = min(columns, len(results))
    if width is not None:
        cols = max(1, min(cols, math.floor(width / WIDE_PANEL_WIDTH + 1e-9)))
    small = width is not None and (width <= COLUMN_WIDTH + 1e-9 or width / cols < WIDE_PANEL_WIDTH - 1e-9)
    rows = math.ceil(len(results) / cols)
    w = width if width is not None else 10.0 * cols
    fig = Figure(figsize=(w, (5.6 if small else 5.0) * rows), layout="constrained")
    panels = fig.subfigures(rows, cols, squeeze=False)
    wrap = 40 if small else 100
    for k, (name, result) in enumerate(results):
        r, c = divmod(k, cols)
        sub = panels[r][c]
        if small:
            grid = sub.add_gridspec(2, 1, height_ratios=[1.0, 0.5])
            ax, key = sub.add_subplot(grid[0, 0]), sub.add_subplot(grid[1, 0])
        else:
            grid = sub.add_gridspec(1, 2, width_ratios=[1.0, 0.62])
            ax, key = sub.add_subplot(grid[0, 0]), sub.add_subplot(grid[0, 1])
        description = descriptions[k] if k < len(descriptions) else ""
        title = textwrap.fill(f"{name}: {description}" if description else name, wrap)
        sub.suptitle(title, x=0.01, ha="left", fontsize=(7 if small else 8) + 1.5, fontweight="bold")
        conditions = (
            f"rule '{result.rule}', epsilon = {result.epsilon:g}, L = {result.length:.4g} m; "
            f"predicted order {_orders(result)}: {_short_cause(result)}"
        )
        subtitle = textwrap.fill(conditions, 56 if small else 90)
        _panel(ax, key, result, title, subtitle, small)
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
    as_plain_text(fig)
    if transaction is None:
        with atomic_file(path, "wb", option) as handle:
            fig.savefig(handle, format=fmt, dpi=150)
    else:
        with transaction.file(path, "wb", option) as handle:
            fig.savefig(handle, format=fmt, dpi=150)
