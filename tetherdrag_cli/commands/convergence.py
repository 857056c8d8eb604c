"""``tetherdrag convergence``: how many elements does a case need? Errors, orders, plots."""

from __future__ import annotations

import csv
import math
import re
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from .options import (
    InputFailure,
    emit_json,
    handle_input_errors,
    json_option,
    plot_dir_option,
    plot_option,
    quadrature_option,
    rule_option,
)

if TYPE_CHECKING:
    from ..io.case import Case
    from ..studies.convergence import Convergence

#: Largest N_E accepted on the command line (as ``[models] elements``).
MAX_ELEMENTS = 1_000_000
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


def parse_elements(text: str | None) -> list[int]:
    """``1,2,4,...`` or ``A..B`` (A, 2A, 4A, ... up to B); raise :class:`InputFailure` on bad input."""
    from ..studies.convergence import DEFAULT_ELEMENTS

    if text is None:
        return list(DEFAULT_ELEMENTS)
    out: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        m = re.fullmatch(r"(\d+)\s*\.\.\s*(\d+)", part)
        try:
            if m:
                first, last = int(m.group(1)), int(m.group(2))
                if first < 1 or last < first:
                    raise ValueError
                values = [first * 2**k for k in range(64) if first * 2**k <= last]
            else:
                values = [int(part)]
        except ValueError:
            raise InputFailure(
                f"--elements: {part!r} is not a positive integer or a range A..B (A <= B)"
            ) from None
        for v in values:
            if not 1 <= v <= MAX_ELEMENTS:
                raise InputFailure(f"--elements: {v} is out of range 1..{MAX_ELEMENTS}")
        out.extend(values)
    return sorted(set(out))


def parse_tolerances(texts: Sequence[str]) -> list[float]:
    """Repeated and/or comma-separated tolerances, each finite and > 0; default 1e-2,1e-3,1e-4."""
    from ..studies.convergence import DEFAULT_TOLERANCES

    if not texts:
        return list(DEFAULT_TOLERANCES)
    out: list[float] = []
    for text in texts:
        for part in (p.strip() for p in text.split(",")):
            try:
                value = float(part)
            except ValueError:
                raise InputFailure(f"--tolerance: {part!r} is not a number") from None
            if not (math.isfinite(value) and value > 0.0):
                raise InputFailure(f"--tolerance: must be a finite number > 0, got {part!r}")
            if value not in out:
                out.append(value)
    return out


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
            "extrapolated": e.extrapolated,
            "exceeded_again_at": e.exceeded_again_at,
            "note": e.note,
        }
        for e in c.needed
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
        "observed_order": {q: _num(c.fit.order[q]) for q in QUANTITIES},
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


def write_csv(path: str, results: Sequence[tuple[Case, Convergence]]) -> None:
    """One row per case and N_E; floats in full precision (``repr``), empty where undefined."""
    from ..physics.models import QUANTITIES

    try:
        with open(path, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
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
    except OSError as exc:
        raise InputFailure(f"{path}: cannot write the CSV file ({exc.strerror or exc})") from None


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

    title = f"{case.name}: observed order p (error ~ C N_E^-p)"
    orders = Table(title=title, title_justify="left", min_width=len(title))
    for col in ("quantity", "order p", "spread of local slopes", "Richardson - reference"):
        orders.add_column(col, justify="left" if col == "quantity" else "right")
    for q in QUANTITIES:
        p = fit.order[q]
        rich_diff = c.richardson.difference[q] if c.richardson is not None else math.nan
        orders.add_row(
            QUANTITY_LABELS[q],
            f"{p:.3f}" if math.isfinite(p) else "-",
            f"{fit.slope_spread[q]:.3f}" if math.isfinite(fit.slope_spread[q]) else "-",
            _e(rich_diff) if c.richardson is not None else "-",
        )
    notes = [f"fit range: {fit.reason}"]
    if not fit.stable and fit.fit_range is not None:
        notes.append(f"UNCERTAIN: the local slopes vary by more than {SLOPE_SPREAD:g} in every range")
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

    title = f"{case.name}: smallest N_E with every error below the tolerance"
    needed = Table(title=title, title_justify="left", min_width=len(title))
    for col in ("tolerance", "N_E", "how"):
        needed.add_column(col, justify="left" if col == "how" else "right")
    for e in c.needed:
        answer = (
            "-" if e.n_elements is None else (f"~{e.n_elements}" if e.extrapolated else str(e.n_elements))
        )
        needed.add_row(f"{e.tolerance:g}", answer, e.note)
    state = "converged" if ref.converged else "NOT CONVERGED"
    needed_notes = (
        f"reference: adaptive Gauss-Kronrod, error estimate {_e(ref.error_estimate)} (tolerance "
        f"{ref.tolerance:g}{', tightened for this sweep' if ref.tightened else ''}, {state}, "
        f"{ref.n_intervals} interval(s))"
    )
    if any(e.extrapolated and e.n_elements is not None for e in c.needed):
        needed_notes += "\n'~': extrapolated by the fitted power law, not evaluated"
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


@click.command()
@click.argument("cases", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option(
    "--elements",
    "-n",
    metavar="LIST",
    default=None,
    help="N_E values to sweep: 1,2,4,... or A..B for A, 2A, 4A, ... up to B (default 1..1024). "
    "N_E = 1, the row of 'split' and 'single', is always included.",
)
@click.option(
    "--tolerance",
    "-t",
    "tolerances",
    metavar="TOL",
    multiple=True,
    help="Tolerance(s) for 'elements needed', repeatable or comma-separated (default 1e-2,1e-3,1e-4).",
)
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
    "--plot-format",
    metavar="FMT",
    default="png",
    show_default=True,
    help="Format of the --plot-dir figures: png, svg or pdf.",
)
@handle_input_errors
def convergence(
    cases: tuple[str, ...],
    elements: str | None,
    tolerances: tuple[str, ...],
    rule: str | None,
    quadrature: tuple[str, ...] | None,
    as_json: bool,
    csv_path: str | None,
    plot_path: str | None,
    plot_dir: str | None,
    plot_format: str,
) -> None:
    """How many elements does a case need? Sweep N_E of 'multi' and analyse the errors.

    For every case: the errors of the total drag, the node forces and the moment against the
    reference for each N_E (N_E = 1 is also 'split' and 'single'); the observed order of
    convergence, fitted over the asymptotic range read from the data; Richardson-extrapolated
    values as a second opinion on the reference; the smallest N_E with every error below each
    tolerance; and the floor (smoothing bias of epsilon, reference error) below which errors
    stop measuring the discretisation. See docs/convergence.md.

    \b
    Example:
      tetherdrag convergence cases/crosswind-main-tether.toml --plot conv.png
      tetherdrag convergence cases/*.toml --elements 1..4096 -t 1e-5 --json > conv.json
      tetherdrag convergence cases/*.toml --plot-dir figures --csv conv.csv
    """
    from ..io.case import load_cases
    from ..studies.convergence import convergence_case
    from .console import make_console, stderr_is_terminal

    ns = parse_elements(elements)
    tols = parse_tolerances(tolerances)
    if plot_format not in PLOT_FORMATS:
        raise InputFailure(f"--plot-format: unknown format {plot_format!r}; expected png, svg or pdf")
    if plot_path is not None:
        from ..figures.convergence import plot_format as check_suffix

        check_suffix(plot_path)
    for path, what in ((csv_path, "--csv"), (plot_path, "--plot")):
        if path is not None and not Path(path).resolve().parent.is_dir():
            raise InputFailure(f"{what}: {path}: the directory does not exist")
    if plot_dir is not None and Path(plot_dir).exists() and not Path(plot_dir).is_dir():
        raise InputFailure(f"--plot-dir: {plot_dir}: exists and is not a directory")

    loaded = load_cases(list(cases))
    if quadrature and len(quadrature) > 1:  # several rules: compare them by drag evaluations
        from .quadrature_report import run_comparison

        if csv_path is not None or plot_dir is not None:
            raise InputFailure(
                "--csv and --plot-dir: not with several --quadrature rules (use --plot, --json)"
            )

        run_comparison(
            loaded, quadrature, ns if elements else None, rule, tols, as_json, plot_path, convergence_json
        )
        return
    progress = _LazyProgress(len(ns) * len(loaded)) if (stderr_is_terminal() and not as_json) else None
    results: list[tuple[Case, Convergence]] = []
    try:
        for case in loaded:
            step = progress.callback(case.name) if progress is not None else None
            quad = quadrature[0] if quadrature else None
            results.append((case, convergence_case(case, ns, rule, tols, progress=step, quadrature=quad)))
    finally:
        if progress is not None:
            progress.close()

    err = make_console(stderr=True)
    for case, c in results:
        if not c.reference.converged:
            err.print(
                f"warning: {case.path}: the reference did not reach its tolerance "
                f"{c.reference.tolerance:g} (estimate {c.reference.error_estimate:.2e})"
            )
    if csv_path is not None:
        write_csv(csv_path, results)
    if plot_path is not None or plot_dir is not None:
        from ..figures.convergence import convergence_figure, save_figure

        if plot_path is not None:
            save_figure(convergence_figure([(case.name, c) for case, c in results]), plot_path)
        if plot_dir is not None:
            directory = Path(plot_dir)
            try:
                directory.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise InputFailure(f"--plot-dir: {plot_dir}: cannot create ({exc.strerror or exc})") from None
            used: set[str] = set()
            for k, (case, c) in enumerate(results):
                stem = _safe_name(case.name)
                if stem in used:
                    stem = f"{stem}-{k + 1}"
                used.add(stem)
                save_figure(convergence_figure([(case.name, c)]), directory / f"{stem}.{plot_format}")
    if as_json:
        payload = [convergence_json(case, c) for case, c in results]
        emit_json(payload[0] if len(payload) == 1 else payload)
        return
    out = make_console()
    for case, c in results:
        for k, part in enumerate(convergence_tables(case, c)):
            out.print(part)
            if k % 2:
                out.print()
