"""``tetherdrag convergence``: how many elements does a case need? Errors, orders, plots."""

from __future__ import annotations

import csv
import math
import re
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import click

from .interrupts import interruptible
from .options import (
    INPUT_FILE,
    InputFailure,
    case_inputs,
    emit_json,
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

#: The sweep must take longer than this before a progress bar appears [s].
PROGRESS_DELAY = 0.5
PLOT_FORMATS = ("png", "svg", "pdf")

QUANTITY_LABELS = {
    "total": "total D",
    "upper": "upper F_u",
    "lower": "lower F_l",
    "moment": "moment tau",
}
STATUS_TEXT = {
    "fit": "in fit",
    "outside fit": "",
    "near floor": "near floor, not fitted",
    "at floor": "AT FLOOR",
    "undefined": "undefined (|D_ref| = 0)",
}


def parse_elements(text: str | None, option: str = "--sweep") -> list[int]:
    """The sweep of ``--sweep`` (default ``1..1024``); see :func:`options.parse_sweep`."""
    from ..studies.convergence import DEFAULT_ELEMENTS

    if text is None:
        return list(DEFAULT_ELEMENTS)
    return parse_sweep(text, option)


def _num(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _vec(v: Any) -> list[float | None]:
    return [_num(x) for x in v]


def convergence_json(case: Case, c: Convergence) -> dict[str, Any]:
    """The JSON object of ``convergence --json`` (the contract of the issue, plus extra keys)."""
    from ..physics.models import QUANTITIES
    from ..studies.convergence import tolerance_key

    s = c.sweep
    rows = []
    for i, n in enumerate(s.n_elements):
        rows.append(
            {
                "n_elements": int(n),
                "model": "split = single" if n == 1 else "multi",
                "error": {q: _num(s.error[q][i]) for q in QUANTITIES},
                "floor": {q: _num(s.floor[q][i]) for q in QUANTITIES},
                "smoothing_bias": {q: _num(s.smoothing_bias[q][i]) for q in QUANTITIES},
                "status": str(s.status[i]),
            }
        )
    needed = {
        tolerance_key(e.tolerance): {
            "n_elements": e.n_elements,
            "exact": e.exact,
            "extrapolated": e.extrapolated,
            "quantity": e.quantity,
            "predicted": e.predicted,
            "predicted_range": list(e.predicted_range) if e.predicted_range is not None else None,
            "error": _num(e.error) if e.error is not None else None,
            "exceeded_again_at": e.exceeded_again_at,
            "stays_below_from": e.stays_below_from,
            "checked": e.checked,
            "note": e.note,
        }
        for e in c.needed
    }
    p = c.predicted
    predicted = {
        "value": {q: p.value[q] for q in QUANTITIES},
        "cause": p.cause,
        "singular_exponent": p.singular,
        "oscillating": p.oscillating,
        "preasymptotic": p.preasymptotic,
        "asymptotic_from": p.asymptotic_from,
        "features": list(p.features),
    }
    models = {
        q: {
            "kind": m.kind,
            "exponents": list(m.exponents),
            "fit_range": list(m.fit_range) if m.fit_range is not None else None,
            "note": m.note,
        }
        for q, m in c.models.items()
    }
    richardson = None
    if c.richardson is not None:
        richardson = {
            "n_elements": list(c.richardson.n_elements),
            "difference_from_reference": {q: _num(c.richardson.difference[q]) for q in QUANTITIES},
            **{q: _vec(c.richardson.values[q]) for q in QUANTITIES},
        }
    ref = c.reference
    return {
        "case": case.name,
        "path": case.path,
        "rule": c.rule,
        "quadrature": c.quadrature,
        "epsilon": c.epsilon,
        "length": c.length,
        "rows": rows,
        "description": case.description,
        "observed_order": {q: _num(c.fit.order[q]) for q in QUANTITIES},
        "predicted_order": predicted,
        "oscillating": c.is_oscillating,
        "oscillation_count": dict(c.oscillating),
        "error_model": models,
        "quantity": c.quantity,
        "fit_range": list(c.fit.fit_range) if c.fit.fit_range is not None else None,
        "fit": {
            "stable": c.fit.stable,
            "reason": c.fit.reason,
            "coefficient": {q: _num(c.fit.coefficient[q]) for q in QUANTITIES},
            "slope_spread": {q: _num(c.fit.slope_spread[q]) for q in QUANTITIES},
        },
        "elements_needed": needed,
        "richardson": richardson,
        "reference": {
            "error_estimate": _num(ref.error_estimate),
            "tolerance": ref.tolerance,
            "converged": ref.converged,
            "n_intervals": ref.n_intervals,
            "tightened": ref.tightened,
            **{q: _vec(ref.values[q]) for q in QUANTITIES},
        },
    }


CSV_HEADER = [
    "case",
    "n_elements",
    "model",
    *(f"error_{q}" for q in QUANTITY_LABELS),
    *(f"floor_{q}" for q in QUANTITY_LABELS),
    "status",
]


def _csv_number(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else ""


def write_csv(handle: IO[str], results: Sequence[tuple[Case, Convergence]]) -> None:
    """One row per case and N_E into the text file ``handle``; floats in full precision
    (``repr``), empty where undefined."""
    from ..physics.models import QUANTITIES

    w = csv.writer(handle)
    w.writerow(CSV_HEADER)
    for case, c in results:
        s = c.sweep
        for i, n in enumerate(s.n_elements):
            w.writerow(
                [
                    case.name,
                    int(n),
                    "split = single" if n == 1 else "multi",
                    *(_csv_number(s.error[q][i]) for q in QUANTITIES),
                    *(_csv_number(s.floor[q][i]) for q in QUANTITIES),
                    str(s.status[i]),
                ]
            )


def _e(x: float) -> str:
    return "undefined" if not math.isfinite(x) else f"{x:.2e}"


def convergence_tables(case: Case, c: Convergence) -> list[Any]:
    """Rich renderables: the sweep, the observed orders, and the elements needed, each a table
    followed by its notes (printed at the console's width, not the table's)."""
    from rich.table import Table
    from rich.text import Text

    from ..physics.models import QUANTITIES
    from ..studies.convergence import AT_FLOOR, NEAR_FLOOR, ROUNDOFF, SLOPE_SPREAD

    s, fit, ref = c.sweep, c.fit, c.reference
    sweep = Table(
        title=(
            f"{case.name}: error of 'multi' against the reference, by number of elements N_E "
            f"(rule '{c.rule}', epsilon = {c.epsilon:g}, L = {c.length:.6g} m)"
        ),
        title_justify="left",
    )
    for col in ("N_E", "model", *QUANTITY_LABELS.values(), "floor", "note"):
        sweep.add_column(col, justify="left" if col in ("model", "note") else "right")
    for i, n in enumerate(s.n_elements):
        floor = max(float(s.floor[q][i]) for q in QUANTITIES)
        sweep.add_row(
            str(int(n)),
            "split = single" if n == 1 else "multi",
            *(_e(float(s.error[q][i])) for q in QUANTITIES),
            f"{floor:.1e}",
            STATUS_TEXT[str(s.status[i])],
        )
    sweep_notes = "\n".join(
        [
            "errors: |x - x_ref| / |D_ref| for the forces, |tau - tau_ref| / (|D_ref| L) for the moment",
            f"floor: smoothing bias of epsilon at that N_E + reference error estimate + round-off "
            f"({ROUNDOFF:g}); below it an error no longer measures the discretisation",
            f"near floor: an error < {NEAR_FLOOR:g} x its floor (excluded from the fit); "
            f"AT FLOOR: an error < {AT_FLOOR:g} x its floor",
        ]
    )

    title = f"{case.name}: order of convergence, observed (error ~ C N_E^-p) and predicted"
    orders = Table(title=title, title_justify="left", min_width=len(title))
    for col in ("quantity", "observed p", "predicted", "spread of local slopes", "Richardson - reference"):
        orders.add_column(col, justify="left" if col == "quantity" else "right")
    for q in QUANTITIES:
        p = fit.order[q]
        rich_diff = c.richardson.difference[q] if c.richardson is not None else math.nan
        orders.add_row(
            QUANTITY_LABELS[q],
            f"{p:.3f}" if math.isfinite(p) else "-",
            f"{c.predicted.value[q]:.3g}",
            f"{fit.slope_spread[q]:.3f}" if math.isfinite(fit.slope_spread[q]) else "-",
            _e(rich_diff) if c.richardson is not None else "-",
        )
    notes = [f"predicted: {c.predicted.cause}", f"fit range: {fit.reason}"]
    if not fit.stable and fit.fit_range is not None:
        if c.is_oscillating:
            notes.append("OSCILLATING: the local slopes go up and down; the order is uncertain")
        else:
            notes.append(
                f"the local slopes vary by more than {SLOPE_SPREAD:g}: one power law does not fit the "
                "whole range; compare the predicted order"
            )
    if c.richardson is not None:
        a, b = c.richardson.n_elements
        finest = max(float(s.error[q][int(list(s.n_elements).index(b))]) for q in QUANTITIES)
        worst = max(c.richardson.difference.values())
        notes.append(
            f"Richardson: extrapolated from N_E = {a} and {b} with each quantity's order; it differs "
            f"from the reference by at most {worst:.1e}, against an error of {finest:.1e} at N_E = {b}"
            + (" (a second opinion that confirms the reference)" if worst < 0.1 * finest else "")
        )
    else:
        notes.append("Richardson: not computed (no stable fit range)")
    order_notes = "\n".join(notes)

    which = "every error" if c.quantity == "all" else f"the error of {QUANTITY_LABELS[c.quantity]}"
    title = f"{case.name}: smallest N_E with {which} below the tolerance"
    needed = Table(title=title, title_justify="left", min_width=len(title))
    for col in ("tolerance", "N_E", "predicted (range)", "how"):
        needed.add_column(col, justify="left" if col == "how" else "right")
    for e in c.needed:
        answer = "-" if e.n_elements is None else (str(e.n_elements) if e.exact else f"~{e.n_elements}")
        pred = "-"
        if e.predicted is not None:
            pred = f"{e.predicted}"
            if e.predicted_range is not None:
                pred += f" ({e.predicted_range[0]}..{e.predicted_range[1]})"
        needed.add_row(f"{e.tolerance:g}", answer, pred, e.note)
    state = "converged" if ref.converged else "NOT CONVERGED"
    needed_notes = (
        f"reference: adaptive Gauss-Kronrod, error estimate {_e(ref.error_estimate)} (tolerance "
        f"{ref.tolerance:g}{', tightened for this sweep' if ref.tightened else ''}, {state}, "
        f"{ref.n_intervals} interval(s))"
    )
    needed_notes += (
        "\nN_E: evaluated, the smallest of its bracket; 'predicted': the error model's answer where the "
        "sweep does not reach the tolerance (then evaluated up to N_E = 262144)"
    )
    if any(not e.exact and e.n_elements is not None for e in c.needed):
        needed_notes += "\n'~': from the error model only, not evaluated"
    return [sweep, Text(sweep_notes), orders, Text(order_notes), needed, Text(needed_notes)]


class _LazyProgress:
    """A rich progress bar on stderr that appears only once the sweep takes more than a moment."""

    def __init__(self, total: int) -> None:
        self.total = total
        self.start = time.monotonic()
        self.done_before = 0
        self.bar: Any = None
        self.task: Any = None

    def callback(self, label: str) -> Any:
        def step(done: int, total: int) -> None:
            if self.bar is None and time.monotonic() - self.start > PROGRESS_DELAY:
                from rich.progress import Progress

                from .console import make_console

                self.bar = Progress(console=make_console(stderr=True), transient=True)
                self.bar.start()
                self.task = self.bar.add_task("sweep", total=self.total)
            if self.bar is not None:
                self.bar.update(self.task, completed=self.done_before + done, description=label)
            if done == total:
                self.done_before += total

        return step

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def _safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "case"


def _figure_files(cases: Sequence[Case], directory: str, fmt: str) -> list[Path]:
    """The --plot-dir files, one per case, named after it (a repeated name gets its position)."""
    used: set[str] = set()
    files = []
    for k, case in enumerate(cases):
        stem = _safe_name(case.name)
        if stem in used:
            stem = f"{stem}-{k + 1}"
        used.add(stem)
        files.append(Path(directory) / f"{stem}.{fmt}")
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
    type=click.FloatRange(2.0, 40.0),
    default=None,
    help="Figure width in inches; 3.5 or less lays a panel out for a journal column "
    "(legend below, smaller type). Default 10 per panel.",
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
    below which errors stop measuring the discretisation. See docs/convergence.md.

    \b
    Example:
      tetherdrag convergence cases/crosswind-main-tether.toml --plot conv.png
      tetherdrag convergence cases/ground-power-main-tether.toml -t 1e-2 -t 1e-7 --quantity upper
      tetherdrag convergence cases/*.toml --sweep 1..4096 -t 1e-5 --json > conv.json
      tetherdrag convergence cases/*.toml --plot-dir figures --csv conv.csv
    """
    from ..api import case_warnings
    from ..io.case import load_cases
    from ..io.outputs import Transaction, check_directory, check_output, refuse_aliases
    from ..studies.convergence import DEFAULT_TOLERANCES, convergence_case
    from .console import make_console, stderr_is_terminal

    if elements is not None and sweep is not None:
        raise InputFailure("--elements: give the sweep once, with --sweep (--elements LIST is deprecated)")
    ns = parse_elements(
        sweep if sweep is not None else elements, "--sweep" if sweep is not None else "--elements"
    )
    tols = parse_tolerances(tolerances, DEFAULT_TOLERANCES)
    if plot_format not in PLOT_FORMATS:
        from ..errors import did_you_mean

        raise InputFailure(
            f"--plot-format: unknown format {plot_format!r}; expected png, svg or pdf"
            + did_you_mean(plot_format, PLOT_FORMATS)
        )
    # Outputs are checked before anything is read or computed.
    if csv_path is not None:
        check_output(csv_path, "--csv")
    if plot_path is not None:
        check_output(plot_path, "--plot", figure=True)
    if plot_dir is not None:
        check_directory(plot_dir, "--plot-dir")

    loaded = load_cases(list(cases))
    figure_files = _figure_files(loaded, plot_dir, plot_format) if plot_dir is not None else []
    refuse_aliases(
        [("--csv", csv_path), ("--plot", plot_path), *(("--plot-dir", f) for f in figure_files)],
        [("CASE", c) for c in cases] + case_inputs("CASE", loaded),
    )
    if elements is not None:  # after every check: bad input stays one line
        click.echo("note: --elements/-n LIST is deprecated in convergence; use --sweep/-s LIST", err=True)
    if quadrature and len(quadrature) > 1:  # several rules: compare them by drag evaluations
        from .quadrature_report import run_comparison

        if csv_path is not None or plot_dir is not None:
            raise InputFailure(
                "--csv and --plot-dir: not with several --quadrature rules (use --plot, --json)"
            )

        run_comparison(
            loaded,
            quadrature,
            ns if (sweep is not None or elements is not None) else None,
            rule,
            tols,
            as_json,
            plot_path,
            convergence_json,
        )
        return
    progress = _LazyProgress(len(ns) * len(loaded)) if (stderr_is_terminal() and not as_json) else None
    results: list[tuple[Case, Convergence]] = []
    try:
        for case in loaded:
            step = progress.callback(case.name) if progress is not None else None
            quad = quadrature[0] if quadrature else None
            results.append(
                (
                    case,
                    convergence_case(case, ns, rule, tols, progress=step, quantity=quantity, quadrature=quad),
                )
            )
    finally:
        if progress is not None:
            progress.close()

    if plot_path is not None or plot_dir is not None:
        from ..physics.models import QUANTITIES

        for case, c in results:
            if not any(math.isfinite(float(x)) for q in QUANTITIES for x in c.sweep.error[q]):
                raise InputFailure(
                    f"{case.path}: the reference drag is zero, so the errors are undefined: nothing to plot"
                )
    err = make_console(stderr=True)
    for case, c in results:
        if not c.reference.converged:
            err.print(
                f"warning: {case.path}: the reference did not reach its tolerance "
                f"{c.reference.tolerance:g} (estimate {c.reference.error_estimate:.2e})"
            )
    # Implausible input; Reynolds numbers of N_E = 1 ('split'), the largest N_E and the reference.
    warnings = [case_warnings(case, max(ns), models=("split", "multi")) for case, _ in results]
    for (case, _), messages in zip(results, warnings, strict=True):
        print_warnings(case.path, messages)
    # Every file goes to a temporary file first; all are renamed into place after the output
    # is printed, so an interrupt or a failure leaves none of them.
    with Transaction() as tx:
        if csv_path is not None:
            with tx.file(csv_path, "w", "--csv", encoding="utf-8", newline="") as handle:
                write_csv(handle, results)
        if plot_path is not None or plot_dir is not None:
            from ..figures.convergence import convergence_figure, save_figure

            if plot_path is not None:
                save_figure(
                    convergence_figure(
                        [(case.name, c) for case, c in results],
                        descriptions=[case.description for case, _ in results],
                        width=plot_width,
                    ),
                    plot_path,
                    tx,
                )
            for path, (case, c) in zip(figure_files, results, strict=False):
                save_figure(
                    convergence_figure([(case.name, c)], descriptions=[case.description], width=plot_width),
                    path,
                    tx,
                    "--plot-dir",
                )
        if as_json:
            payload = [
                {**convergence_json(case, c), "warnings": w}
                for (case, c), w in zip(results, warnings, strict=True)
            ]
            emit_json(payload[0] if len(payload) == 1 else payload)
        else:
            out = make_console()
            for case, c in results:
                for k, part in enumerate(convergence_tables(case, c)):
                    out.print(part)
                    if k % 2:
                        out.print()
    plain: dict[str, Any] = {"markup": False, "highlight": False}
    for written in (csv_path, plot_path):
        if written is not None:
            err.print(f"wrote {written}", **plain)
    if plot_dir is not None:
        n = len(figure_files)
        err.print(f"wrote {n} figure{'' if n == 1 else 's'} to {plot_dir}", **plain)
    exit_if_strict(strict, sum(map(len, warnings)))
