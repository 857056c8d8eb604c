"""``tetherdrag evaluate``: the three models and the reference on case files."""

from __future__ import annotations

import click

from .interrupts import interruptible
from .options import (
    INPUT_FILE,
    elements_option,
    exit_if_strict,
    handle_input_errors,
    json_option,
    quadrature_option,
    reference_tolerance_option,
    rule_option,
    strict_option,
)


@click.command()
@click.argument("cases", nargs=-1, required=True, type=INPUT_FILE)
@elements_option("N_E of 'multi', overriding [models] elements of every case.")
@rule_option("Split rule of 'single' and 'multi', overriding [models] rule (default: equivalent).")
@quadrature_option("Quadrature rule of 'multi', overriding [models] quadrature (default: midpoint).")
@reference_tolerance_option()
@json_option()
@strict_option()
@interruptible
@handle_input_errors
def evaluate(
    cases: tuple[str, ...],
    elements: int | None,
    rule: str | None,
    quadrature: tuple[str, ...] | None,
    reference_tolerance: float,
    as_json: bool,
    strict: bool,
) -> None:
    """Evaluate the three drag models and the reference on CASE files.

    For every case: the force at the upper and the lower node, the total drag, the moment
    about the segment midpoint, and each model's error against the reference (normalised by
    |D_ref|, and by |D_ref| L for the moment). All cases are validated before any is computed.
    A case with a [tether] table adds its flexible tether: the node forces of the quasi-static
    shape, the tensions, length and sag, and the straight segment's error against it.

    \b
    Example:
      tetherdrag evaluate cases/note-worked-example.toml
      tetherdrag evaluate cases/*.toml --elements 40 --json > results.json
      tetherdrag evaluate cases/crosswind-main-tether.toml -q graded -n 8
    """
    from ..api import evaluate_case, flexible_shape
    from ..io.case import load_cases
    from .flexible_report import flexible_addition
    from .report import present_evaluations, warn_evaluations

    loaded = load_cases(list(cases))
    quad = quadrature[0] if quadrature else None
    results = [evaluate_case(c, elements, rule, reference_tolerance, quad) for c in loaded]
    # A case with [tether]: its flexible tether, one shape per case, after the models.
    additions = [flexible_addition(c, flexible_shape(c)) if c.tether is not None else None for c in loaded]
    n_warnings = warn_evaluations(loaded, results, reference_tolerance, additions)
    present_evaluations(loaded, results, as_json, additions)
    exit_if_strict(strict, n_warnings)
