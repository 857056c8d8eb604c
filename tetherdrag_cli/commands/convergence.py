"""``tetherdrag convergence``: how many elements does a case need? Errors, orders, plots."""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from .interrupts import interruptible
from .options import (
    INPUT_FILE,
    PLOT_WIDTH_RANGE,
    FiniteFloatRange,
    InputFailure,
    case_inputs,
    exit_if_strict,
    handle_input_errors,
    json_option,
    parse_sweep,
    parse_tolerances,
    plot_dir_option,
    plot_option,
    print_warnings,
    quadrature_option,
    quantity_option,
    rule_option,
    strict_option,
    sweep_option,
    tolerances_option,
)

if TYPE_CHECKING:
    from ..io.case import Case
    from ..studies.convergence import Convergence

PLOT_FORMATS = ("png", "svg", "pdf")


def parse_elements(text: str | None, option: str = "--sweep") -> list[int]:
    """The sweep of ``--sweep`` (default ``1..1024``); see :func:`options.parse_sweep`."""
    from ..studies.convergence import DEFAULT_ELEMENTS

    if text is None:
        return list(DEFAULT_ELEMENTS)
    return parse_sweep(text, option)


def _safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "case"


def _figure_files(cases: Sequence[Case], directory: str, fmt: str) -> list[Path]:
    """The --plot-dir files, one per case, named after it (a repeated name gets its position),
    each checked as an output; a long name is cut to fit the file system's limit on a name."""
    from ..io.outputs import check_output
    from ..system.files import name_max

    room = name_max(directory) - len(f"-{len(cases)}.{fmt}")
    used: set[str] = set()
    files = []
    for k, case in enumerate(cases):
        stem = _safe_name(case.name)[:room]  # ASCII: one byte a character
        if stem in used:
            stem = f"{stem}-{k + 1}"
        used.add(stem)
        files.append(check_output(Path(directory) / f"{stem}.{fmt}", "--plot-dir", figure=True))
    return files


@click.command()
@click.argument("cases", nargs=-1, required=True, type=INPUT_FILE)
@sweep_option(
    "N_E values to sweep: 1,2,4,... or A..B for A, 2A, 4A, ... up to B (default 1..1024). "
    "N_E = 1, the row of 'split' and 'single', is always included."
)
@click.option("--elements", "-n", "elements", metavar="LIST", default=None, hidden=True)
@tolerances_option(
    "Tolerance(s) for 'elements needed', repeatable or comma-separated (default 1e-2,1e-3,1e-4)."
)
@quantity_option("The error the tolerances apply to; 'all' is the largest of the four.")
@rule_option("Split rule of 'multi' and the reference (default: the case's).")
@quadrature_option(
    "Quadrature rule of 'multi' (default: the case's); several: sweep every rule and compare "
    "them at each --tolerance by drag evaluations.",
    many=True,
)
@json_option()
@click.option("--csv", "csv_path", metavar="FILE", default=None, help="Write the sweep as CSV to FILE.")
@plot_option()
@plot_dir_option("Write one figure per case into DIR, named after the case.")
@click.option(
    "--plot-width",
    metavar="IN",
    type=FiniteFloatRange(*PLOT_WIDTH_RANGE),
    default=None,
    help="Figure width in inches; 3.5 or less lays a panel out for a journal column "
    "(legend below, smaller type), as does any width under 5.5 per panel. Default 10 per panel.",
)
@click.option(
    "--plot-format",
    metavar="FMT",
    default="png",
    show_default=True,
    help="Format of the --plot-dir figures: png, svg or pdf.",
)
@strict_option()
@interruptible
@handle_input_errors
def convergence(
    cases: tuple[str, ...],
    sweep: str | None,
    elements: str | None,
    tolerances: tuple[str, ...],
    quantity: str,
    rule: str | None,
    quadrature: tuple[str, ...] | None,
    as_json: bool,
    csv_path: str | None,
    plot_path: str | None,
    plot_dir: str | None,
    plot_width: float | None,
    plot_format: str,
    strict: bool,
) -> None:
    """How many elements does a case need? Sweep N_E of 'multi' and analyse the errors.

    For every case: the errors of the total drag, the node forces and the moment against the
    reference for each N_E (N_E = 1 is also 'split' and 'single'); the observed order of
    convergence, fitted over the asymptotic range read from the data; Richardson-extrapolated
    values as a second opinion on the reference; the order predicted from the case; for each
    tolerance the smallest N_E whose error (--quantity; default the largest of the four) is
    below it, found by evaluating between the sweep points, or beyond the sweep from an error
    model with the predicted terms; and the floor (smoothing bias of epsilon, reference error)
    below which errors stop measuring the discretisation. With [tether], the straight segment's
    error against the flexible tether is a floor too, with the N_E past which refining buys
    nothing. See docs/convergence.md.

    \b
    Example:
      tetherdrag convergence cases/crosswind-main-tether.toml --plot conv.png
      tetherdrag convergence cases/ground-power-main-tether.toml -t 1e-2 -t 1e-7 --quantity upper
      tetherdrag convergence cases/*.toml --sweep 1..4096 -t 1e-5 --json > conv.json
      tetherdrag convergence cases/*.toml --plot-dir figures --csv conv.csv
    """
    from ..api import case_warnings
    from ..io.case import load_cases
    from ..io.outputs import Transaction, refuse_aliases
    from ..io.tables import write_convergence_csv
    from ..studies.convergence import DEFAULT_TOLERANCES
    from ..studies.runs import convergence_cases
    from .console import make_console, stderr_is_terminal
    from .convergence_report import LazyProgress, convergence_json, present, reference_warnings
    from .flexible_report import flexible_warnings
    from .quadrature_report import run_comparison

    if elements is not None and sweep is not None:
        raise InputFailure("--elements: give the sweep once, with --sweep (--elements LIST is deprecated)")
    ns = parse_elements(
        sweep if sweep is not None else elements, "--sweep" if sweep is not None else "--elements"
    )
    tols = parse_tolerances(tolerances, DEFAULT_TOLERANCES)
    _check_outputs(plot_format, csv_path, plot_path, plot_dir)  # before anything is read or computed
    loaded = load_cases(list(cases))
    figure_files = _figure_files(loaded, plot_dir, plot_format) if plot_dir is not None else []
    refuse_aliases(
        [("--csv", csv_path), ("--plot", plot_path), *(("--plot-dir", f) for f in figure_files)],
        [("CASE", c) for c in cases] + case_inputs("CASE", loaded),
    )
    if elements is not None:  # after every check: bad input stays one line
        click.echo("note: --elements/-n LIST is deprecated in convergence; use --sweep/-s LIST", err=True)
    if quadrature and len(quadrature) > 1:  # several rules: compare them by drag evaluations
        if csv_path is not None or plot_dir is not None:
            raise InputFailure(
                "--csv and --plot-dir: not with several --quadrature rules (use --plot, --json)"
            )
        given = ns if (sweep is not None or elements is not None) else None
        run_comparison(loaded, quadrature, given, rule, tols, as_json, plot_path, convergence_json)
        return
    quad = quadrature[0] if quadrature else None
    with LazyProgress.shown(len(ns) * len(loaded), stderr_is_terminal() and not as_json) as progress:
        results = convergence_cases(loaded, ns, rule, tols, quantity, quad, progress)
    if plot_path is not None or plot_dir is not None:
        _require_plottable(results)
    reference_warnings(results, make_console(stderr=True))
    # Implausible input; Reynolds numbers of N_E = 1 ('split'), the largest N_E and the reference.
    # A flexible tether's shape that did not converge ([tether]): no floor, a warning.
    warnings = [
        case_warnings(case, max(ns), models=("split", "multi"))
        + (flexible_warnings(c.straight.shape) if c.straight is not None else [])
        for case, c in results
    ]
    for (case, _), messages in zip(results, warnings, strict=True):
        print_warnings(case.path, messages)
    # Every file goes to a temporary file first; all are renamed into place after the output
    # is printed, so an interrupt or a failure leaves none of them.
    with Transaction() as tx:
        if csv_path is not None:
            write_convergence_csv(csv_path, results, tx, "--csv")
        _save_figures(results, plot_path, figure_files, plot_width, tx)
        present(results, warnings, as_json)
    _say_written(csv_path, plot_path, plot_dir, len(figure_files))
    exit_if_strict(strict, sum(map(len, warnings)))


def _check_outputs(
    plot_format: str, csv_path: str | None, plot_path: str | None, plot_dir: str | None
) -> None:
    """The plot format and every output, checked before anything is read or computed."""
    from ..io.outputs import check_directory, check_output

    if plot_format not in PLOT_FORMATS:
        from ..errors import did_you_mean

        raise InputFailure(
            f"--plot-format: unknown format {plot_format!r}; expected png, svg or pdf"
            + did_you_mean(plot_format, PLOT_FORMATS)
        )
    if csv_path is not None:
        check_output(csv_path, "--csv")
    if plot_path is not None:
        check_output(plot_path, "--plot", figure=True)
    if plot_dir is not None:
        check_directory(plot_dir, "--plot-dir")


def _require_plottable(results: Sequence[tuple[Case, Convergence]]) -> None:
    """A figure needs some finite error: refuse a case whose reference drag is zero."""
    from ..physics.models import QUANTITIES

    for case, c in results:
        if not any(math.isfinite(float(x)) for q in QUANTITIES for x in c.sweep.error[q]):
            raise InputFailure(
                f"{case.path}: the reference drag is zero, so the errors are undefined: nothing to plot"
            )


def _save_figures(
    results: Sequence[tuple[Case, Convergence]],
    plot_path: str | None,
    figure_files: Sequence[Path],
    width: float | None,
    tx: Any,
) -> None:
    """The figure of every case to ``plot_path``, and one per case into ``figure_files``."""
    if plot_path is None and not figure_files:
        return
    from ..figures.convergence import convergence_figure, save_figure

    if plot_path is not None:
        save_figure(
            convergence_figure(
                [(case.name, c) for case, c in results],
                descriptions=[case.description for case, _ in results],
                width=width,
            ),
            plot_path,
            tx,
        )
    for path, (case, c) in zip(figure_files, results, strict=False):
        save_figure(
            convergence_figure([(case.name, c)], descriptions=[case.description], width=width),
            path,
            tx,
            "--plot-dir",
        )


def _say_written(csv_path: str | None, plot_path: str | None, plot_dir: str | None, n_figures: int) -> None:
    """``wrote FILE`` on stderr for every file written, once they are all in place."""
    from .console import make_console, say

    err = make_console(stderr=True)
    for written in (csv_path, plot_path):
        if written is not None:
            say(err, f"wrote {written}")
    if plot_dir is not None:
        say(err, f"wrote {n_figures} figure{'' if n_figures == 1 else 's'} to {plot_dir}")
