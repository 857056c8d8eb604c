"""``tetherdrag export``: a case's model as a function an optimiser loads (CasADi)."""

from __future__ import annotations

import click

from .interrupts import interruptible, raise_if_interrupted
from .options import (
    InputFailure,
    case_inputs,
    elements_option,
    handle_input_errors,
    quadrature_option,
    rule_option,
)


@click.command()
@click.argument("case", type=click.Path(dir_okay=False))
@click.option(
    "--format",
    "fmt",
    metavar="FMT",
    default="casadi",
    show_default=True,
    help="Export format: casadi (a casadi.Function, loaded with casadi.Function.load).",
)
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="File to write.")
@quadrature_option("Quadrature rule of the model, overriding [models] quadrature.")
@elements_option("N of the quadrature rule, overriding [models] elements.")
@rule_option("Split rule of the node forces, overriding [models] rule (equivalent, lever or half).")
@interruptible
@handle_input_errors
def export(
    case: str, fmt: str, out: str, quadrature: tuple[str, ...] | None, elements: int | None, rule: str | None
) -> None:
    """Write the model of CASE as a function of the node states, for an optimal control problem.

    The function takes q_upper, q_lower [m], dq_upper, dq_lower [m/s] (3-vectors) and returns
    the node forces F_upper, F_lower [N] of 'multi', with the case's wind, air, drag law, C_D,
    tether diameter and smooth norm (epsilon) baked in. The file grows as N (5 to 17 kB a node):
    an N whose function would exceed 16 MiB is refused before it is built. CasADi is optional:
    pip install 'tetherdrag[casadi]'. See docs/export.md for plugging it into an awebox-style
    model.

    \b
    Example:
      tetherdrag export cases/crosswind-main-tether.toml --out drag.casadi
      tetherdrag export cases/crosswind-main-tether.toml --out drag.casadi -q graded -n 8 --rule lever
    """
    from ..io.case import load_case_file
    from ..io.outputs import check_output, refuse_aliases
    from ..studies.export import MissingDependency, export_case
    from .console import make_console, say

    refuse_aliases([("--out", out)], [("CASE", case)])
    check_output(out, "--out")
    loaded = load_case_file(case)
    refuse_aliases([("--out", out)], case_inputs("CASE", [loaded]))  # and its wind file
    try:
        summary = export_case(
            loaded, out, fmt, quadrature[0] if quadrature else None, elements, rule, raise_if_interrupted
        )
    except MissingDependency as exc:
        raise InputFailure(str(exc)) from None
    say(make_console(stderr=True), f"wrote {out}: {summary.describe()}")
