"""What ``tetherdrag shape`` prints: the answer lines, the tables and the JSON of a shape study.

The figures of one shape are :mod:`.flexible_block`'s (the same block ``evaluate`` shows); this
module adds the answer in one line, the node forces of the flexible tether and of the straight
segment, the tension sweep and its thresholds. No physics here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..physics.flexible import normal_to_chord
from ..studies.flexible import tension_text, tolerance_text
from .console import shown
from .flexible_block import flexible_json, flexible_rows, vector_json
from .report import finite_or_none

if TYPE_CHECKING:
    from ..io.case import Case
    from ..studies.flexible import ShapeStudy, TensionSweep, Threshold


def _percent(error: float) -> str:
    return f"{100.0 * error:.2g} %" if math.isfinite(error) else "undefined"


def answer_line(study: ShapeStudy) -> str:
    """The answer in one line: which node the straight segment is further off at, and how far
    (of ``|D_ref|``), with the sag, the length and the tension; or why there is none."""
    shape = study.shape
    if not shape.converged[0]:
        return f"no result: the flexible shape did not converge ({shape.reason[0] or 'no reason given'})"
    upper, lower = float(shape.straight_error_upper[0]), float(shape.straight_error_lower[0])
    if not (math.isfinite(upper) and math.isfinite(lower)):
        return "no result: the straight-segment error is undefined (the reference drag is zero)"
    node, worst, other, other_name = (
        ("upper", upper, lower, "lower") if upper >= lower else ("lower", lower, upper, "upper")
    )
    return (
        f"{node} node: the straight segment is {_percent(worst)} of |D| off the flexible tether "
        f"({other_name} node {_percent(other)}; sag {float(shape.sag[0]):.2g} m, "
        f"L_t = {float(shape.length[0]):.4g} m, {tension_text(float(shape.tension_upper[0]))} at the upper node)"
    )


def _range_text(sweep: TensionSweep) -> str:
    return f"{tension_text(float(sweep.tensions[0]))}..{tension_text(float(sweep.tensions[-1]))}"


def threshold_line(threshold: Threshold, sweep: TensionSweep) -> str:
    """The answer for one tolerance, in one line ("the straight segment is within 1e-2 above
    1.23 kN"), or that it holds over the whole range, nowhere in it, or could not be told."""
    from ..studies.flexible import ABOVE, NOWHERE, TENSION_PRECISION, WHOLE_RANGE

    tol = tolerance_text(threshold.tolerance)
    converged = sweep.converged
    if threshold.status == ABOVE:
        low, high = threshold.bracket
        text = f"the straight segment is within {tol} above {tension_text(threshold.tension)}"
        if threshold.refined:
            text += f" (exceeding it at {tension_text(low)}: to {100 * TENSION_PRECISION:g} % in tension)"
        else:
            text += (
                f" (exceeding it at {tension_text(low)}; not refined further: a shape between "
                "did not converge)"
            )
    elif threshold.status == WHOLE_RANGE and converged.all():
        text = f"the straight segment is within {tol} over the whole range {_range_text(sweep)}"
    elif threshold.status == WHOLE_RANGE:
        solved = sweep.tensions[converged]
        text = (
            f"the straight segment is within {tol} at every tension of {_range_text(sweep)} with a shape "
            f"({tension_text(float(solved[0]))}..{tension_text(float(solved[-1]))}; "
            f"{int(np.count_nonzero(~converged))} did not converge)"
        )
    elif threshold.status == NOWHERE:
        k = int(np.flatnonzero(converged)[-1])
        error = float(np.fmax(sweep.error_upper[k], sweep.error_lower[k]))
        text = (
            f"the straight segment is not within {tol} above any tension of {_range_text(sweep)} "
            f"({error:.2g} at {tension_text(float(sweep.tensions[k]))})"
        )
    else:
        return f"within {tol}: no answer (no tension of the sweep converged)"
    if threshold.crossings > 1:
        text += f"; the error crosses {tol} {threshold.crossings} times over the sweep (not monotone)"
    return text


def _normal_part(study: ShapeStudy, vector: Any) -> float:
    """``|P F|`` [N] of a node force, ``P`` normal to the chord."""
    return float(np.linalg.norm(normal_to_chord(vector, study.states.axis[0])))


def shape_table(case: Case, study: ShapeStudy) -> Any:
    """The rich table of the shape's figures (:func:`.flexible_block.flexible_rows`); ``None``
    without a result (a shape that did not converge: nothing to show)."""
    from rich.table import Table

    shape = study.shape
    if not shape.converged[0]:
        return None
    given = "" if study.tension is None else f", at {tension_text(study.tension)} (--tension)"
    title = f"{shown(case.name)}: the flexible tether{given}"
    table = Table(title=title, title_justify="left", min_width=min(len(title), 78))
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for label, value in flexible_rows(shape):
        table.add_row(label, value)
    return table


def forces_table(study: ShapeStudy) -> Any:
    """The rich table of both force pairs: the node forces of the flexible tether and of the
    straight segment (N) and their parts normal to the chord; ``None`` without a result."""
    from rich.table import Table
    from rich.text import Text

    shape = study.shape
    if not shape.converged[0]:
        return None
    table = Table(title="node forces [N]", title_justify="left")
    for name, justify in (
        ("node", "left"),
        ("tether", "left"),
        ("x", "right"),
        ("y", "right"),
        ("z", "right"),
    ):
        table.add_column(name, justify=justify)  # type: ignore[arg-type]
    table.add_column("normal\nto chord", justify="right")
    for node in ("upper", "lower"):
        for kind, prefix in (("flexible", ""), ("straight", "straight_")):
            force = getattr(shape, f"{prefix}{node}")[0]
            cells = [f"{float(c) + 0.0:.5g}" for c in force]
            table.add_row(
                node if kind == "flexible" else "", kind, *cells, f"{_normal_part(study, force):.5g}"
            )
        if node == "upper":
            table.add_section()
    table.caption = Text(
        "straight: the same loads (drag, weight, centrifugal) on the straight chord, the mass "
        "mu L_t spread along it, split by the equivalent rule. Along the chord it carries a free "
        "tension, so only the parts normal to the chord compare: the straight-segment error is "
        f"|P (F_flexible - F_straight)| / |D_ref|, |D_ref| = {float(shape.drag_scale[0]):.5g} N."
    )
    table.caption_justify = "left"
    return table


def sweep_table(sweep: TensionSweep) -> Any:
    """The rich table of the sweep: the straight-segment error of both nodes at each tension
    ('did not converge' where the shape did not: no number)."""
    from rich.table import Table

    table = Table(title="straight-segment error against the tension at the upper node", title_justify="left")
    for name in ("tension [N]", "upper node", "lower node", "sag [m]"):
        table.add_column(name, justify="right")
    for k, tension in enumerate(sweep.tensions):
        if sweep.converged[k]:
            cells = [
                f"{float(sweep.error_upper[k]):.3e}",
                f"{float(sweep.error_lower[k]):.3e}",
                f"{float(sweep.result.sag[k]):.4g}",
            ]
        else:
            cells = ["did not converge", "", ""]
        table.add_row(f"{float(tension):.5g}", *cells)
    return table


def _threshold_json(threshold: Threshold, sweep: TensionSweep) -> dict[str, Any]:
    return {
        "tolerance": threshold.tolerance,
        "status": threshold.status,
        "tension": finite_or_none(threshold.tension),
        "bracket": [finite_or_none(x) for x in threshold.bracket],
        "errors": [finite_or_none(x) for x in threshold.errors],
        "refined": threshold.refined,
        "crossings": threshold.crossings,
        "answer": threshold_line(threshold, sweep),
    }


def sweep_json(sweep: TensionSweep) -> dict[str, Any]:
    """The sweep's JSON: tensions (N), both nodes' errors (null where not converged), whether
    each converged, and the thresholds."""
    return {
        "tensions": [float(t) for t in sweep.tensions],
        "straight_error": {
            "upper": [finite_or_none(float(x)) for x in sweep.error_upper],
            "lower": [finite_or_none(float(x)) for x in sweep.error_lower],
        },
        "sag": [
            finite_or_none(float(x)) if ok else None
            for x, ok in zip(sweep.result.sag, sweep.converged, strict=True)
        ],
        "converged": [bool(x) for x in sweep.converged],
        "thresholds": [_threshold_json(t, sweep) for t in sweep.thresholds],
    }


def shape_json(case: Case, study: ShapeStudy, warnings: Sequence[str] = ()) -> dict[str, Any]:
    """The JSON object of one case: the ``flexible`` block (:func:`.flexible_block.flexible_json`),
    the straight segment's node forces, the answer, the sweep (or null) and the warnings."""
    shape = study.shape
    ok = bool(shape.converged[0])

    return {
        "case": case.name,
        "path": case.path,
        "given": "tension" if study.tension is not None else case.tether.mode if case.tether else None,
        "flexible": flexible_json(shape),
        "straight": {
            "upper": vector_json(shape.straight_upper[0], ok),
            "lower": vector_json(shape.straight_lower[0], ok),
        },
        "drag_scale": finite_or_none(float(shape.drag_scale[0])),
        "answer": answer_line(study),
        "sweep": None if study.sweep is None else sweep_json(study.sweep),
        "warnings": list(warnings),
    }


def present(
    cases: Sequence[Case], studies: Sequence[ShapeStudy], warnings: Sequence[list[str]], as_json: bool
) -> None:
    """``shape``'s output: the JSON (one object, or a list for several cases), else per case the
    answer line, the threshold lines, the shape's table and the sweep's."""
    from .console import make_console, say
    from .options import emit_json

    if as_json:
        payload = [shape_json(c, s, w) for c, s, w in zip(cases, studies, warnings, strict=True)]
        emit_json(payload[0] if len(payload) == 1 else payload)
        return
    out = make_console()
    for case, study in zip(cases, studies, strict=True):
        say(out, f"{case.name}: {answer_line(study)}" if len(cases) > 1 else answer_line(study))
        if study.sweep is not None:
            for threshold in study.sweep.thresholds:
                say(out, threshold_line(threshold, study.sweep))
        for table in (shape_table(case, study), forces_table(study)):
            if table is not None:
                out.print()
                out.print(table)
        if study.sweep is not None:
            out.print()
            out.print(sweep_table(study.sweep))
        out.print()


def convergence_warnings(study: ShapeStudy) -> list[str]:
    """The shapes that did not converge, one line each: the case's own, and the sweep's tensions
    (never used as results)."""
    lines = []
    if not study.shape.converged[0]:
        lines.append(
            f"the flexible shape did not converge ({study.shape.reason[0] or 'no reason given'}): no result"
        )
    sweep = study.sweep
    if sweep is not None and not sweep.converged.all():
        failed = np.flatnonzero(~sweep.converged)
        shown_at = [tension_text(float(sweep.tensions[k])) for k in failed]
        where = ", ".join(shown_at if len(shown_at) <= 4 else [*shown_at[:2], "...", shown_at[-1]])
        reason = sweep.result.reason[int(failed[-1])] or "no reason given"
        lines.append(
            f"{failed.size} of {sweep.tensions.size} tensions of the sweep did not converge ({where}): "
            f"not used (at {shown_at[-1]}: {reason})"
        )
    return lines


def missing_results(study: ShapeStudy) -> bool:
    """Whether a result asked for is missing: the case's shape did not converge, or a tolerance
    has no answer (no tension of the sweep converged). Tensions of a sweep that did not converge
    are not missing results when every answer could be given without them."""
    from ..studies.flexible import UNRESOLVED

    if not study.shape.converged[0]:
        return True
    return study.sweep is not None and any(t.status == UNRESOLVED for t in study.sweep.thresholds)
