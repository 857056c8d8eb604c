"""``tetherdrag shape``: is the straight segment itself right? The flexible tether of a case."""

from __future__ import annotations

import math
import re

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
    parse_tolerances,
    plot_option,
    print_warnings,
    strict_option,
    tolerances_option,
)

#: The largest tension ``--tension`` takes [N]: that of ``[tether] tension`` (``io.case.RANGES``).
MAX_TENSION = 1e9
#: The most tensions a sweep takes.
MAX_POINTS = 1000


def parse_tension(text: str | None) -> tuple[float | None, tuple[float, float] | None]:
    """``--tension``: one tension ``T`` [N] (the shape at it) or a range ``LOW..HIGH`` (a sweep).

    Returns ``(T, None)``, ``(None, (LOW, HIGH))`` or ``(None, None)`` without the option.

    Raises :class:`InputFailure` (one line, exit code 2) for anything else: a value that is not a
    number, not finite, not in (0, 1e9] N, or a range whose LOW is not below HIGH.

    Examples
    --------
    >>> parse_tension("100..1e4")
    (None, (100.0, 10000.0))
    >>> parse_tension("800")
    (800.0, None)
    """
    if text is None:
        return None, None
    parts = re.split(r"\s*\.\.\s*", text.strip()) if ".." in text else [text.strip()]
    if len(parts) > 2:
        raise InputFailure(f"--tension: {text!r} is not a tension T or a range LOW..HIGH (N)")
    values = []
    for part in parts:
        try:
            value = float(part)
        except ValueError:
            raise InputFailure(f"--tension: {text!r} is not a tension T or a range LOW..HIGH (N)") from None
        if not (math.isfinite(value) and 0.0 < value <= MAX_TENSION):
            raise InputFailure(f"--tension: {text!r}: a tension must be > 0 and at most {MAX_TENSION:g} N")
        values.append(value)
    if len(values) == 1:
        return values[0], None
    if not values[0] < values[1]:
        raise InputFailure(f"--tension: {text!r}: LOW must be below HIGH")
    return None, (values[0], values[1])


@click.command()
@click.argument("cases", nargs=-1, required=True, type=INPUT_FILE)
@click.option(
    "--tension",
    metavar="T|LOW..HIGH",
    default=None,
    help="A tension at the upper node [N]: the shape at it, in place of the case's [tether] tension "
    "or length; or a range LOW..HIGH: the straight-segment error swept over it, and the tension "
    "above which it is within each --tolerance.",
)
@click.option(
    "--points",
    metavar="N",
    type=click.IntRange(2, MAX_POINTS),
    default=None,
    help="Tensions of the sweep, log-spaced over --tension LOW..HIGH (default 25).",
)
@tolerances_option(
    "Tolerance(s) of the straight-segment error for the tension answers, repeatable or "
    "comma-separated (default 1e-2,1e-3); with --tension LOW..HIGH."
)
@json_option()
@plot_option(
    "Write the figure (.png, .svg, .pdf): the shape and both force pairs; with a sweep, the error against the tension."
)
@click.option(
    "--plot-width",
    metavar="IN",
    type=FiniteFloatRange(*PLOT_WIDTH_RANGE),
    default=None,
    help="Figure width in inches; a sweep's two panels stand side by side when each gets 3.5 or "
    "more (a journal column), else one above the other; under 5.5 a panel, smaller type. "
    "Default 7 per panel.",
)
@strict_option()
@interruptible
@handle_input_errors
def shape(
    cases: tuple[str, ...],
    tension: str | None,
    points: int | None,
    tolerances: tuple[str, ...],
    as_json: bool,
    plot_path: str | None,
    plot_width: float | None,
    strict: bool,
) -> None:
    """Is the straight segment right? The flexible tether of a case beside its straight segment.

    Solves the quasi-static, inextensible tether between the two nodes of a case with a [tether]
    table (drag, weight and centrifugal load; its tension at the upper node or its length given)
    and compares its node forces with those of the straight segment under the same loads: the
    straight-segment error |P (F_flexible - F_straight)| / |D_ref| of each node, P normal to the
    chord. First the answer in one line, then the shape's figures and both nodes' forces. With
    --tension LOW..HIGH, the error over a sweep of the tension and, for each --tolerance, the
    tension above which the straight segment is within it (the larger node's error, located to
    1 % in tension). A shape that does not converge is said, never shown as a result; exit code 1
    when the case's shape or a tolerance's answer is missing for it (tensions of a sweep without a
    shape are only said). Bad input: exit code 2.

    \b
    Example:
      tetherdrag shape cases/flexible-main-tether.toml
      tetherdrag shape cases/flexible-main-tether.toml --tension 800
      tetherdrag shape cases/flexible-main-tether.toml --tension 100..10000 -t 1e-2,5e-3 --plot shape.png
      tetherdrag shape cases/flexible-main-tether.toml --tension 100..1e4 --points 40 --json
    """
    from ..api import case_warnings
    from ..io.case import load_cases
    from ..io.outputs import Transaction, check_output, refuse_aliases
    from ..studies.flexible import DEFAULT_POINTS, DEFAULT_TOLERANCES, shape_study
    from .console import make_console, say
    from .shape_report import convergence_warnings, missing_results, present

    at, sweep = parse_tension(tension)
    if sweep is None and (tolerances or points is not None):
        given = "--tolerance" if tolerances else "--points"
        raise InputFailure(f"{given}: only with a sweep, --tension LOW..HIGH")
    tols = parse_tolerances(tolerances, DEFAULT_TOLERANCES)
    if plot_path is not None:
        check_output(plot_path, "--plot", figure=True)  # before anything is read or computed
        if len(cases) > 1:
            raise InputFailure(f"--plot: the figure shows one case, got {len(cases)}")
    loaded = load_cases(list(cases))
    refuse_aliases([("--plot", plot_path)], case_inputs("CASE", loaded))
    studies = [shape_study(c, at, sweep, points or DEFAULT_POINTS, tols) for c in loaded]
    warnings = [case_warnings(c, models=("split", "multi")) for c in loaded]
    failures = [convergence_warnings(s) for s in studies]
    for case, messages, failed in zip(loaded, warnings, failures, strict=True):
        print_warnings(case.path, failed + messages)
    with Transaction() as tx:
        if plot_path is not None:
            from ..figures.shape import save_shape_figure

            save_shape_figure(loaded[0], studies[0], plot_path, plot_width, tx)
        present(loaded, studies, [f + w for f, w in zip(failures, warnings, strict=True)], as_json)
    if plot_path is not None:
        say(make_console(stderr=True), f"wrote {plot_path}")
    exit_if_strict(strict, sum(map(len, warnings)), 1 if any(map(missing_results, studies)) else 0)
