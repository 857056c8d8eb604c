"""``tetherdrag cd``: the drag-coefficient correlations against the Reynolds number."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from .interrupts import interruptible
from .options import (
    INPUT_FILE,
    REYNOLDS_RANGE,
    SMOOTHING_RANGE,
    FiniteFloatRange,
    LazyChoice,
    case_inputs,
    emit_json,
    handle_input_errors,
    json_option,
    plot_option,
)

#: Points of the curves in a plot.
PLOT_POINTS = 600


def correlation_names() -> tuple[str, ...]:
    """The names of ``CORRELATIONS``, looked up when asked (numpy is imported only then)."""
    from ..physics.drag_coefficient import CORRELATIONS

    return tuple(CORRELATIONS)


def _models(names: tuple[str, ...], smoothing: float, show_default: bool) -> list[tuple[str, Any]]:
    """``(label, model)`` of the named correlations (by default those with an example)."""
    from ..physics.drag_coefficient import CORRELATIONS

    for name in names:
        if CORRELATIONS[name].example is None:
            raise click.UsageError(
                f"the {name!r} correlation has no built-in {CORRELATIONS[name].user_data or 'values'}: "
                f"give a case with [drag] correlation = {name!r} via --case"
            )
    if not names and show_default:
        names = tuple(name for name, entry in CORRELATIONS.items() if entry.example is not None)
    options = {"smoothing": smoothing}
    return [example(options) for example in (CORRELATIONS[name].example for name in names) if example]


def _document(table_re: Any, table: list[Any]) -> dict[str, Any]:
    """The JSON document of ``tetherdrag cd --json``."""
    from ..physics.drag_coefficient import EXPERIMENTAL_DATA
    from .report import finite_or_none

    return {
        "reynolds": [float(r) for r in table_re],
        "correlations": [
            {
                "label": c.label,
                "source": c.source,
                "valid": list(c.valid) if c.valid is not None else None,
                "cd": [finite_or_none(v) for v in c.cd],
                "in_range": [bool(v) for v in c.in_range],
                "data": list(c.data),
            }
            for c in table
        ],
        "data": {
            key: {
                "label": EXPERIMENTAL_DATA[key].label,
                "citation": EXPERIMENTAL_DATA[key].citation,
                "reynolds": list(EXPERIMENTAL_DATA[key].reynolds),
                "cd": list(EXPERIMENTAL_DATA[key].cd),
            }
            for key in sorted({k for c in table for k in c.data})
        },
    }


def _print_table(table_re: Any, table: list[Any]) -> None:
    """The table of ``tetherdrag cd`` on stdout, then each curve's range and source."""
    from rich.table import Table

    from .console import make_console, say, shown

    out = make_console()
    grid = Table(title="Drag coefficient C_D against Re", title_justify="left")
    grid.add_column("Re", justify="right")
    for c in table:
        grid.add_column(shown(c.label), justify="right")
    for k, re in enumerate(table_re):
        cells = [f"{v:.4g}" + ("" if ok else " *") for v, ok in ((c.cd[k], c.in_range[k]) for c in table)]
        grid.add_row(f"{re:.3g}", *cells)
    notes = ["* outside the correlation's range of validity (evaluated all the same, never clamped)"]
    for c in table:
        valid = f"valid {c.valid[0]:g} <= Re <= {c.valid[1]:g}; " if c.valid else ""
        notes.append(f"{c.label}: {valid}{c.source}")
    out.print(grid)
    for note in notes:
        say(out, note)


@click.command()
@click.option(
    "--correlation",
    "-c",
    "names",
    multiple=True,
    type=LazyChoice(correlation_names),
    help="A correlation to show (repeatable; default: awebox-piecewise and white). "
    "'table' needs points: give a case with --case.",
)
@click.option(
    "--case",
    "cases",
    multiple=True,
    type=INPUT_FILE,
    help="Also show the drag coefficient of this case file's [drag] (repeatable), e.g. its table.",
)
@click.option(
    "--smoothing",
    type=FiniteFloatRange(*SMOOTHING_RANGE),
    default=0.1,
    show_default=True,
    help="Step width in log10(Re) of awebox-piecewise (awebox's reynolds_smoothing).",
)
@click.option(
    "--range",
    "re_range",
    type=(FiniteFloatRange(*REYNOLDS_RANGE), FiniteFloatRange(*REYNOLDS_RANGE)),
    default=(1.0, 1e7),
    show_default=True,
    metavar="LOW HIGH",
    help="Reynolds numbers to tabulate and plot, from 1e-6 to 1e12 (those a C_D table takes).",
)
@plot_option("Write a log-log figure to FILE (.png, .svg, .pdf).")
@json_option()
@interruptible
@handle_input_errors
def cd(
    names: tuple[str, ...],
    cases: tuple[str, ...],
    smoothing: float,
    re_range: tuple[float, float],
    plot_path: str | None,
    as_json: bool,
) -> None:
    """Print and plot the drag coefficient C_D against the Reynolds number Re.

    For each correlation: its source, its range of validity, and C_D at half-decades of Re
    (values outside the range of validity are marked '*'; they are what the correlation's
    formula gives there, and what the element models use, with a warning). The plot draws
    each curve solid inside its range and dotted outside, with the measured points its
    source gives (Achenbach 1968 for awebox-piecewise) marked as data.

    \b
    Example:
      tetherdrag cd --plot cd.png
      tetherdrag cd -c white --range 10 1e6 --json
      tetherdrag cd --case cases/cd-table-main-tether.toml --plot table.png
    """
    import numpy as np

    from ..io.case import load_cases
    from ..io.outputs import Transaction, check_output, refuse_aliases
    from ..physics.drag_coefficient import correlation_curve
    from .console import make_console, say

    low, high = re_range
    if not low < high:
        raise click.BadParameter(f"LOW must be below HIGH, got {low:g} {high:g}", param_hint="--range")
    if plot_path is not None:  # checked before anything is read or computed
        check_output(plot_path, "--plot", figure=True)
    models = _models(names, smoothing, show_default=not cases)
    loaded = load_cases(list(cases), require_segment=False)
    refuse_aliases([("--plot", plot_path)], [("--case", c) for c in cases] + case_inputs("--case", loaded))
    for case in loaded:
        model = case.environment.drag_coefficient
        models.append((f"{case.name}: {getattr(model, 'name', 'constant')}", model))

    decades = np.arange(np.ceil(2 * np.log10(low) - 1e-9), np.floor(2 * np.log10(high) + 1e-9) + 1)
    table_re = 10.0 ** (decades / 2)
    table = [correlation_curve(label, model, table_re) for label, model in models]
    # The figure goes to a temporary file first, renamed into place after the table is
    # printed: a failure to write it (a full disk) is one line before any table.
    with Transaction() as tx:
        if plot_path is not None:
            from ..figures.drag_coefficient import plot_correlations

            fine = np.logspace(np.log10(low), np.log10(high), PLOT_POINTS)
            with tx.file(plot_path, "wb", "--plot") as handle:
                plot_correlations(
                    [correlation_curve(label, model, fine) for label, model in models],
                    handle,
                    fmt=Path(plot_path).suffix.lower().lstrip("."),
                )
        if as_json:
            emit_json(_document(table_re, table))
        else:
            _print_table(table_re, table)
    if plot_path is not None:
        say(make_console(stderr=True), f"wrote {plot_path}")
