"""``tetherdrag check``: every split rule's node forces checked from first principles."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import click

from .console import shown
from .interrupts import interruptible
from .options import (
    INPUT_FILE,
    FiniteFloatRange,
    elements_option,
    emit_json,
    exit_if_strict,
    handle_input_errors,
    json_option,
    print_warnings,
    quadrature_option,
    strict_option,
)

if TYPE_CHECKING:
    from ..io.case import Case
    from ..studies.checks import CheckResult


def _tolerance_option(name: str, text: str) -> Any:
    return click.option(
        f"--{name}-tolerance",
        type=FiniteFloatRange(min=0.0, min_open=True),
        default=1e-9,
        show_default=True,
        help=text,
    )


def _length_rate(result: CheckResult) -> Any:
    """``dL/dt = e . (dq_u - dq_l)`` [m/s], which decides whether 'equivalent' matches the power."""
    import numpy as np

    s = result.states
    unit = s.axis / s.length[:, None]
    return np.einsum("mk,mk->m", unit, s.upper_velocity - s.lower_velocity)


def check_json(
    case: Case, result: CheckResult, i: int = 0, warnings: list[str] | None = None
) -> dict[str, Any]:
    """The JSON object of ``check --json`` for state ``i``; ``warnings``: the lines printed on stderr."""
    from ..studies.checks import POWER_MATCH
    from .report import finite_or_none

    def vec(a: Any) -> list[float | None]:
        return [finite_or_none(x) for x in a]

    d = result.distributed
    rules: dict[str, Any] = {}
    for name, r in result.rules.items():
        rules[name] = {
            "force_residual": finite_or_none(r.force_residual[i]),
            "moment_residual": finite_or_none(r.moment_residual[i]),
            "axial_residual": finite_or_none(r.axial_residual[i]),
            "power_residual": finite_or_none(r.power_residual[i]),
            "passed": bool(r.passed[i]),
            "status": r.status(i),
            "promises": [c for c in ("force", "moment", "axial") if c in r.promises],
            "failed": r.failed(i) if r.status(i) == "fail" else [],
            "power_matched": bool(r.power_matched[i]),
            "power_matches": POWER_MATCH[name],
            "message": r.reason(i) or None,
            "upper": vec(r.upper[i]),
            "lower": vec(r.lower[i]),
            "node_power": finite_or_none(r.node_power[i]),
        }
    tol = result.tolerances
    return {
        "case": case.name,
        "path": case.path,
        "rule": case.rule,
        "passed": bool(result.rules[case.rule].passed[i]),
        "n_elements": result.n_elements,
        "quadrature": result.distributed.quadrature,
        "epsilon": result.epsilon,
        "length": float(result.states.length[i]),
        "length_rate": float(_length_rate(result)[i]),
        "tolerances": {"force": tol.force, "moment": tol.moment, "axial": tol.axial, "power": tol.power},
        "distributed": {
            "total": vec(d.total[i]),
            "moment": vec(d.moment[i]),
            "power": finite_or_none(d.power[i]),
        },
        "rules": rules,
        "warnings": list(warnings or []),
    }


def check_table(case: Case, result: CheckResult, i: int = 0) -> Any:
    """A rich table: one row per rule, one column per residual, and the verdict."""
    from rich.table import Table
    from rich.text import Text

    from ..studies.checks import CRITERIA, POWER_MATCH

    length = float(result.states.length[i])
    title = (
        f"{shown(case.name)}: N_E = {result.n_elements}, L = {length:.6g} m, "
        f"case rule '{case.rule}': {result.rules[case.rule].status(i).upper()}"
    )
    table = Table(title=title, title_justify="left")
    table.add_column("rule")
    table.add_column("promises")
    for c in (*CRITERIA, "power"):
        table.add_column(c, justify="right")
    table.add_column("result")
    notes = []
    for name, r in result.rules.items():
        cells = []
        for c in (*CRITERIA, "power"):
            x = float(r.residual(c)[i])
            text = f"{x:.2e}" if math.isfinite(x) else "n/a"
            if c == "power":
                text += " =" if r.defined[i] and r.power_matched[i] else "  "
            elif c not in r.promises:
                text = f"({text})"
            elif r.defined[i] and not r.within(c)[i]:
                text += " FAIL"
            cells.append(text)
        label = name + (" (case)" if name == case.rule else "")
        promises = ", ".join(c for c in CRITERIA if c in r.promises)
        table.add_row(label, promises, *cells, r.status(i))
        if r.reason(i):
            notes.append(f"{name}: undefined: {r.reason(i)}")
    tol = result.tolerances
    notes += [
        "force   |F_u + F_l - D| / |D|",
        "moment  |perp((q_u - qbar) x F_u + (q_l - qbar) x F_l - sum_e (qbar_e - qbar) x D_e)| / (|D| L)",
        "axial   |F_u.e - F_l.e| / |D|",
        "power   |F_u.v_u + F_l.v_l - sum_e D_e.v_e| / (|D| |v|max)",
        f"tolerances: force {tol.force:g}, moment {tol.moment:g}, axial {tol.axial:g}. FAIL: a promised "
        "criterion above its tolerance; (x): a criterion the rule does not promise.",
        f"No rule promises the power; '=' where it matches within {tol.power:g}. lever: "
        f"{POWER_MATCH['lever']}; equivalent: {POWER_MATCH['equivalent']}. "
        f"Here dL/dt = e.(dq_u - dq_l) = {float(_length_rate(result)[i]):.6g} m/s.",
    ]
    table.caption = Text("\n".join(notes))
    table.caption_justify = "left"
    return table


def _present(cases: list[Case], results: list[CheckResult], warnings: list[list[str]], as_json: bool) -> None:
    """``check``'s output: the JSON (one object, or a list for several cases), else a table per case."""
    from .console import make_console

    if as_json:
        payload = [check_json(c, r, 0, w) for c, r, w in zip(cases, results, warnings, strict=True)]
        emit_json(payload[0] if len(payload) == 1 else payload)
    else:
        out = make_console()
        for case, result in zip(cases, results, strict=True):
            out.print(check_table(case, result))
            out.print()


@click.command()
@click.argument("cases", nargs=-1, required=True, type=INPUT_FILE)
@elements_option("N_E of the drag the rules are applied to, overriding [models] elements.")
@quadrature_option("Quadrature rule of the drag, overriding [models] quadrature (default: midpoint).")
@_tolerance_option("force", "Largest accepted force residual.")
@_tolerance_option("moment", "Largest accepted moment residual.")
@_tolerance_option("axial", "Largest accepted axial-share residual.")
@_tolerance_option("power", "Power residual below which a rule is said to match the power (not pass/fail).")
@json_option()
@strict_option()
@interruptible
@handle_input_errors
def check(
    cases: tuple[str, ...],
    elements: int | None,
    quadrature: tuple[str, ...] | None,
    force_tolerance: float,
    moment_tolerance: float,
    axial_tolerance: float,
    power_tolerance: float,
    as_json: bool,
    strict: bool,
) -> None:
    """Check the node forces of every split rule from first principles.

    Applies each split rule (equivalent, document = the note's eq. 14 verbatim, lever, half)
    to the same N_E-element drag and compares the node forces with the distributed drag:
    force sum, moment about the segment midpoint (perpendicular to the tether), equal axial
    share, and power. A rule passes when every criterion it promises is within tolerance.
    Exit code 0 when the rule each case uses ([models] rule) passes, 1 when it fails, 2 on
    bad input.

    \b
    Example:
      tetherdrag check cases/crosswind-main-tether.toml
      tetherdrag check cases/*.toml --elements 40 --json
    """
    from ..api import case_warnings
    from ..io.case import load_cases
    from ..studies.checks import Tolerances, check_case

    tolerances = Tolerances(force_tolerance, moment_tolerance, axial_tolerance, power_tolerance)
    loaded = load_cases(list(cases))
    quad = quadrature[0] if quadrature else None
    results = [check_case(c, elements, tolerances, quad) for c in loaded]
    passed = all(bool(r.rules[c.rule].passed[0]) for c, r in zip(loaded, results, strict=True))
    # The Reynolds numbers of the N_E elements checked, and the implausible input.
    warnings = [
        case_warnings(c, r.n_elements, models=("multi",), reference=False)
        for c, r in zip(loaded, results, strict=True)
    ]
    for case, messages in zip(loaded, warnings, strict=True):
        print_warnings(case.path, messages)
    _present(loaded, results, warnings, as_json)
    exit_if_strict(strict, sum(len(w) for w in warnings), 0 if passed else 1)
