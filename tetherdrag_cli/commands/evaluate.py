"""``tetherdrag evaluate``: the three models and the reference on case files."""

from __future__ import annotations

import click

from .interrupts import interruptible
from .options import (
    INPUT_FILE,
    elements_option,
    emit_json,
    exit_if_strict,
    handle_input_errors,
    json_option,
    print_warnings,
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

    \b
    Example:
      tetherdrag evaluate cases/note-worked-example.toml
      tetherdrag evaluate cases/*.toml --elements 40 --json > results.json
      tetherdrag evaluate cases/crosswind-main-tether.toml -q graded -n 8
    """
    from ..api import evaluate_case, evaluation_warnings
    from ..io.case import load_cases
    from .console import make_console
    from .report import evaluation_json, evaluation_table

    loaded = load_cases(list(cases))
    quad = quadrature[0] if quadrature else None
    results = [evaluate_case(c, elements, rule, reference_tolerance, quad) for c in loaded]
    err = make_console(stderr=True)
    n_warnings = 0
    for case, ev in zip(loaded, results, strict=True):
        assert ev.reference is not None
        if not ev.reference.converged[0]:
            err.print(
                f"warning: {case.path}: the reference did not reach its tolerance "
                f"{reference_tolerance:g} (estimate {ev.reference.error_estimate[0]:.2e})"
            )
        # wind table, troposphere, implausible input, Reynolds range
        messages = evaluation_warnings(case, ev)
        print_warnings(case.path, messages)
        n_warnings += len(messages)
    if as_json:
        payload = [evaluation_json(c, ev) for c, ev in zip(loaded, results, strict=True)]
        emit_json(payload[0] if len(payload) == 1 else payload)
    else:
        out = make_console()
        for case, ev in zip(loaded, results, strict=True):
            out.print(evaluation_table(case, ev))
            out.print()
    exit_if_strict(strict, n_warnings)
