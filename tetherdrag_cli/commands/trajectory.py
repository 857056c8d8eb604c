"""``tetherdrag trajectory``: every segment of an awebox export at every instant."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from .interrupts import interruptible
from .options import (
    INPUT_FILE,
    case_inputs,
    elements_option,
    exit_if_strict,
    handle_input_errors,
    json_option,
    parse_sweep,
    parse_tolerances,
    plot_dir_option,
    print_warnings,
    quadrature_option,
    quantity_option,
    rule_option,
    strict_option,
    sweep_option,
    tolerances_option,
)


@click.command()
@click.argument("export", type=INPUT_FILE)
@click.option(
    "--case",
    "template",
    required=True,
    type=INPUT_FILE,
    help="Template case: wind, air, drag, models ([segment] not needed).",
)
@elements_option("N_E of 'multi' (default: the template's).")
@sweep_option("N_E to sweep for the N_E-needed answer: 1,2,4,... or A..B for A, 2A, 4A, ... up to B.")
@tolerances_option(
    "Tolerance(s) of the N_E-needed answer, repeatable or comma-separated (default 1e-2,1e-3,1e-4)."
)
@quantity_option("The error the tolerances apply to; 'all' shows each quantity and the worst of the four.")
@rule_option("Split rule of 'single' and 'multi' (default: the template's).")
@quadrature_option(
    "Quadrature rule of 'multi' (default: the template's); several: the first is evaluated, and "
    "a table names the fixed rule that is the cheapest for the whole orbit at each --tolerance "
    "(over --sweep, default 1..16 and up to 1024).",
    many=True,
)
@click.option(
    "--awebox-outputs",
    default=None,
    type=INPUT_FILE,
    help="CSV with awebox's tether-drag outputs (default: EXPORT's stem + '-tether-drag.csv' if it exists).",
)
@click.option(
    "--out", metavar="FILE", default=None, type=click.Path(), help="Write per-instant results (HDF5)."
)
@plot_dir_option("Write figures (PNG) into this folder.")
@json_option()
@strict_option()
@interruptible
@handle_input_errors
def trajectory(
    export: str,
    template: str,
    elements: int | None,
    sweep: str | None,
    tolerances: tuple[str, ...],
    quantity: str,
    rule: str | None,
    quadrature: tuple[str, ...] | None,
    awebox_outputs: str | None,
    out: str | None,
    plot_dir: str | None,
    as_json: bool,
    strict: bool,
) -> None:
    """Evaluate every tether segment of an awebox trajectory export at every instant.

    Reads EXPORT, a CSV written by awebox's trial.write_to_csv (any tree of kites), takes wind,
    air and drag from the template case, and reports for every segment the largest and the
    cycle-mean error of each model against the reference, the drag power dissipated by the
    tether, and, when the export (or a companion file) holds awebox's own tether-drag outputs,
    how far they are from the tool's numbers for the same model. --sweep answers which N_E the
    orbit needs for each tolerance and quantity (the smallest N_E whose worst-instant error is
    below it, evaluated), stores the sweep in --out and draws it in --plot-dir. With [tether] in
    the template (density), the flexible main tether at every instant, pulled at the kite with
    the export's tension (z_lambda10 |q_u - q_l|): the straight segment's error against it.

    \b
    Example:
      tetherdrag trajectory tests/data/awebox-single-kite.csv --case cases/awebox-single-kite.toml
      tetherdrag trajectory tests/data/awebox-single-kite.csv --case cases/awebox-single-kite.toml \\
          --sweep 1..32 -t 1e-3 --quantity upper --plot-dir fig/ --out orbit.h5
    """
    from ..io.outputs import Transaction, check_directory, check_output, refuse_aliases
    from ..io.trajectory_file import write_trajectory_results
    from ..studies.convergence import NEEDED_QUANTITIES
    from ..studies.runs import load_trajectory, run_trajectory
    from ..studies.trajectory import DEFAULT_TOLERANCES, main_tether
    from .console import make_console, say
    from .trajectory_report import present, reference_warnings

    ns = parse_sweep(sweep) if sweep is not None else []
    tols = parse_tolerances(tolerances, DEFAULT_TOLERANCES)
    quantities = NEEDED_QUANTITIES if quantity == "all" else (quantity,)
    # Outputs are checked before anything is read or computed.
    if out:
        check_output(out, "--out")
    if plot_dir:
        check_directory(plot_dir, "--plot-dir")
    traj, case, companion = load_trajectory(
        export, template, awebox_outputs, quadrature[0] if quadrature else None
    )
    figures: list[tuple[str, Path]] = []
    if plot_dir:
        from ..figures.trajectory import figure_paths

        figures = [
            ("--plot-dir", check_output(p, "--plot-dir", figure=True))
            for p in figure_paths(
                [s.name for s in traj.segments],
                plot_dir,
                sweep=bool(ns),
                flexible=main_tether(traj).name if case.tether is not None else None,
            )
        ]
    inputs = [("EXPORT", export), ("--case", template), ("--awebox-outputs", companion)]
    refuse_aliases([("--out", out), *figures], [*inputs, *case_inputs("--case", [case])])
    run = run_trajectory(traj, case, elements, rule, ns, tols, quantities, quadrature or ())
    err = make_console(stderr=True)
    reference_warnings(run, err)
    print_warnings(export, run.warnings)
    # Every file goes to a temporary file first; all are renamed into place after the output
    # is printed, so an interrupt or a failure leaves none of them.
    with Transaction() as tx:
        if out:
            write_trajectory_results(
                out, traj, case.path, run.analyses, " ".join(sys.argv), tx, flexible=run.flexible
            )
        if plot_dir:
            from ..figures.trajectory import write_figures

            write_figures(traj, run.analyses, plot_dir, transaction=tx, flexible=run.flexible)
        present(run, companion, as_json)
    if out:
        say(err, f"wrote {out}")
    if plot_dir:
        n = len(figures)
        say(err, f"wrote {n} figure{'' if n == 1 else 's'} to {plot_dir}")
    exit_if_strict(strict, len(run.warnings))
