"""Presentation of evaluations: JSON-ready dictionaries and rich tables. No physics here."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..io.case import Case
from ..physics.models import QUANTITIES, Evaluation, NodeForces, ReynoldsCheck
from .console import shown

UNITS = {"total": "N", "upper": "N", "lower": "N", "moment": "N m"}
LABELS = {
    "total": "total drag D",
    "upper": "upper node F_u",
    "lower": "lower node F_l",
    "moment": "moment tau",
}


def finite_or_none(x: float) -> float | None:
    """A float for JSON: NaN and infinity become ``None`` (JSON null)."""
    x = float(x)
    return x if math.isfinite(x) else None


def _vec(a: np.ndarray) -> list[float | None]:
    return [finite_or_none(v) for v in a]


def _forces_json(forces: NodeForces, i: int) -> dict[str, Any]:
    return {q: _vec(forces.get(q)[i]) for q in ("total", "moment", "upper", "lower")}


def _reynolds_json(check: ReynoldsCheck, i: int) -> dict[str, Any]:
    return {
        "points": check.points,
        "sampled": check.sampled,
        "min": finite_or_none(check.minimum[i]),
        "max": finite_or_none(check.maximum[i]),
        "out_of_range": int(check.out_of_range[i]),
        "out_of_range_min": finite_or_none(check.low[i]),
        "out_of_range_max": finite_or_none(check.high[i]),
    }


@dataclass(frozen=True)
class Addition:
    """What a case adds to ``evaluate``'s output beyond the models (its flexible tether,
    :mod:`~.flexible_report`): keys of its JSON object, a renderable after its table, warnings."""

    json: dict[str, Any] = field(default_factory=dict)
    table: Any = None
    warnings: list[str] = field(default_factory=list)


def evaluation_json(
    case: Case, ev: Evaluation, i: int = 0, addition: Addition | None = None
) -> dict[str, Any]:
    """The JSON object of ``evaluate --json`` for state ``i`` of an evaluation.

    Keys: ``case``, ``path``, ``length``, ``rule``, ``epsilon``, ``law``, ``models``,
    ``estimates`` (rule-of-thumb estimates, each with ``"kind": "estimate"``), ``reference``,
    ``reynolds`` (only with a Reynolds-number correlation: its name, range, and per model the
    count and range of Reynolds numbers outside it), the keys of an ``addition`` (``flexible``,
    the flexible tether of a case with ``[tether]``) and ``warnings`` (the lines the command
    prints on stderr, besides the reference's convergence, the addition's included).
    """
    from ..api import evaluation_warnings

    models: dict[str, Any] = {}
    for name, result in ev.models.items():
        entry: dict[str, Any] = {"n_elements": result.n_elements, "rule": result.rule}
        if name == "multi":
            entry["quadrature"] = result.quadrature
            entry["evaluations"] = result.evaluations
        entry.update(_forces_json(result.forces, i))
        if result.error is not None:
            entry["error"] = {q: finite_or_none(result.error[q][i]) for q in QUANTITIES}
        models[name] = entry
    out: dict[str, Any] = {
        "case": case.name,
        "path": case.path,
        "length": float(ev.states.length[i]),
        "rule": ev.rule,
        "epsilon": ev.epsilon,
        "law": ev.law,
        "models": models,
    }
    estimates: dict[str, Any] = {}
    for name, estimate in ev.estimates.items():
        entry = {"kind": "estimate", "formula": estimate.formula}
        entry.update(_forces_json(estimate.forces, i))
        if estimate.error is not None:
            entry["error"] = {q: finite_or_none(estimate.error[q][i]) for q in QUANTITIES}
        estimates[name] = entry
    out["estimates"] = estimates
    if ev.reference is not None and ev.reference_forces is not None:
        ref = _forces_json(ev.reference_forces, i)
        ref["error_estimate"] = finite_or_none(ev.reference.error_estimate[i])
        ref["converged"] = bool(ev.reference.converged[i])
        ref["tolerance"] = ev.reference.tolerance
        ref["n_intervals"] = int(ev.reference.n_intervals[i])
        out["reference"] = ref
    if ev.reynolds and ev.valid_reynolds is not None:
        out["reynolds"] = {
            "correlation": ev.correlation,
            "valid": [float(ev.valid_reynolds[0]), float(ev.valid_reynolds[1])],
            "models": {name: _reynolds_json(check, i) for name, check in ev.reynolds.items()},
        }
    out["warnings"] = evaluation_warnings(case, ev, i)
    if addition is not None:
        out.update(addition.json)
        out["warnings"] += addition.warnings
    return out


def _fmt(x: float) -> str:
    if not math.isfinite(x):
        return "n/a"
    return f"{x + 0.0: .6e}"  # + 0.0 turns -0.0 into 0.0


def _err(x: float) -> str:
    return "undefined" if not math.isfinite(x) else f"{x:.2e}"


def evaluation_table(case: Case, ev: Evaluation, i: int = 0) -> Any:
    """A rich table of every model and the reference for state ``i``."""
    from rich.table import Table

    length = float(ev.states.length[i])
    title = (
        f"{shown(case.name)}: L = {length:.6g} m, rule '{ev.rule}', law '{ev.law}', epsilon = {ev.epsilon:g}"
    )
    table = Table(title=title, title_justify="left", show_lines=False)
    for col, justify in (
        ("quantity", "left"),
        ("model", "left"),
        ("N_E", "right"),
        ("x", "right"),
        ("y", "right"),
        ("z", "right"),
        ("|.|", "right"),
        ("error", "right"),
    ):
        table.add_column(col, justify=justify)  # type: ignore[arg-type]
    rows: list[tuple[str, str, NodeForces, dict[str, np.ndarray] | None]] = []
    if ev.reference_forces is not None:
        rows.append(("reference", "", ev.reference_forces, None))
    for name, result in ev.models.items():
        label = name if result.rule == ev.rule or name == "split" else f"{name} ({result.rule})"
        if name == "multi" and result.quadrature != "midpoint":
            label = f"{label} [{result.quadrature}, {result.evaluations} evaluations]"
        rows.append((label, str(result.n_elements), result.forces, result.error))
    for name, estimate in ev.estimates.items():
        rows.append((f"{name} (est.)", "", estimate.forces, estimate.error))
    for q in ("total", "upper", "lower", "moment"):
        for k, (label, n, forces, error) in enumerate(rows):
            v = forces.get(q)[i]
            err = "" if error is None else _err(float(error[q][i]))
            quantity = f"{LABELS[q]} [{UNITS[q]}]" if k == 0 else ""
            table.add_row(
                quantity,
                label,
                n,
                *(_fmt(float(c)) for c in v),
                _fmt(float(np.linalg.norm(v))),
                err,
                end_section=k == len(rows) - 1,
            )
    notes = ["errors: |x - x_ref| / |D_ref| (forces), |tau - tau_ref| / (|D_ref| L) (moment)"]
    if ev.reference is not None:
        est = float(ev.reference.error_estimate[i])
        state = "converged" if ev.reference.converged[i] else "NOT CONVERGED"
        notes.append(
            f"reference: adaptive Gauss-Kronrod, error estimate {_err(est)} "
            f"(tolerance {ev.reference.tolerance:g}, {state}, {int(ev.reference.n_intervals[i])} interval(s))"
        )
    notes.append("'split': N_E = 1, half to each node; moment about the segment midpoint, physical sign")
    for name, estimate in ev.estimates.items():
        notes.append(f"'{name} (est.)' is an estimate, not a model of the note: {estimate.formula}")
    if ev.reynolds and ev.valid_reynolds is not None:
        low, high = ev.valid_reynolds
        parts = []
        for name, check in ev.reynolds.items():
            what = "reference (sampled)" if check.sampled else name
            flag = f", {int(check.out_of_range[i])} outside" if check.out_of_range[i] else ""
            low_re, high_re = float(check.minimum[i]), float(check.maximum[i])
            values = f"{low_re:.3g}" if low_re == high_re else f"{low_re:.3g} to {high_re:.3g}"
            parts.append(f"{what} {values}{flag}")
        notes.append(f"Re ('{ev.correlation}', valid {low:g} to {high:g}): " + "; ".join(parts))
    table.caption = "\n".join(notes)
    table.caption_justify = "left"
    return table


def warn_evaluations(
    cases: Sequence[Case],
    evaluations: Sequence[Evaluation],
    reference_tolerance: float,
    additions: Sequence[Addition | None] = (),
) -> int:
    """On stderr: the cases whose reference missed ``reference_tolerance``, then every case's
    warnings (wind table, troposphere, implausible input, Reynolds range, and those of the
    ``additions``, one per case or none); their number."""
    from ..api import evaluation_warnings
    from .console import make_console
    from .options import print_warnings

    err = make_console(stderr=True)
    n_warnings = 0
    for k, (case, ev) in enumerate(zip(cases, evaluations, strict=True)):
        assert ev.reference is not None
        if not ev.reference.converged[0]:
            err.print(
                f"warning: {case.path}: the reference did not reach its tolerance "
                f"{reference_tolerance:g} (estimate {ev.reference.error_estimate[0]:.2e})"
            )
        messages = evaluation_warnings(case, ev)
        addition = additions[k] if additions else None
        if addition is not None:
            messages = messages + addition.warnings
        print_warnings(case.path, messages)
        n_warnings += len(messages)
    return n_warnings


def present_evaluations(
    cases: Sequence[Case],
    evaluations: Sequence[Evaluation],
    as_json: bool,
    additions: Sequence[Addition | None] = (),
) -> None:
    """``evaluate``'s output: the JSON (one object, or a list for several cases), else a table per
    case, each followed by its ``addition``'s table (one per case or none)."""
    from .console import make_console
    from .options import emit_json

    given = list(additions) if additions else [None] * len(cases)
    if as_json:
        payload = [
            evaluation_json(c, ev, addition=addition)
            for c, ev, addition in zip(cases, evaluations, given, strict=True)
        ]
        emit_json(payload[0] if len(payload) == 1 else payload)
    else:
        out = make_console()
        for case, ev, addition in zip(cases, evaluations, given, strict=True):
            out.print(evaluation_table(case, ev))
            out.print()
            if addition is not None and addition.table is not None:
                out.print(addition.table)
                out.print()
