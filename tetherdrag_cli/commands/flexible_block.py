"""The flexible tether's block of a command's output: JSON and the rows a table shows.

One shape of a :class:`~tetherdrag_cli.physics.flexible.FlexibleResult` as ``evaluate``,
``shape`` and ``convergence`` present it, so that the three say the same thing the same way.
No physics here.
"""

from __future__ import annotations

import math
from typing import Any

from ..physics.flexible import FlexibleResult
from .report import finite_or_none


def vector_json(values: Any, ok: bool = True) -> list[float | None]:
    """A 3-vector for JSON: each number, null where it is not finite; all null unless ``ok``
    (a shape that did not converge gives no results)."""
    return [finite_or_none(v) if ok else None for v in values]


def flexible_json(result: FlexibleResult, i: int = 0) -> dict[str, Any]:
    """The ``flexible`` object of state ``i``: node forces (N, 3-vectors) and their parts normal to
    the chord, the tensions (N), the length and sag (m), the straight-segment errors and the
    estimate (of ``|D_ref|``, null where it is zero), and ``converged`` (with ``reason`` when not).
    A shape that did not converge gives its numbers as null: they are not results."""
    ok = bool(result.converged[i])

    def value(x: Any) -> Any:
        if isinstance(x, float | int) or getattr(x, "ndim", 1) == 0:
            return finite_or_none(float(x)) if ok else None
        return vector_json(x, ok)

    block: dict[str, Any] = {
        "upper": value(result.upper[i]),
        "lower": value(result.lower[i]),
        "upper_perp": value(result.upper_perp[i]),
        "lower_perp": value(result.lower_perp[i]),
        "tension_upper": value(result.tension_upper[i]),
        "tension_lower": value(result.tension_lower[i]),
        "length": value(result.length[i]),
        "sag": value(result.sag[i]),
        "straight_error": {
            "upper": value(result.straight_error_upper[i]),
            "lower": value(result.straight_error_lower[i]),
        },
        "estimate": value(result.estimate[i]),
        "converged": ok,
    }
    if not ok:
        block["reason"] = result.reason[i]
    return block


def _number(x: float, unit: str = "") -> str:
    if not math.isfinite(x):
        return "undefined"
    return f"{x:.6g}{' ' + unit if unit else ''}"


def flexible_rows(result: FlexibleResult, i: int = 0) -> list[tuple[str, str]]:
    """(label, value) rows of state ``i`` for a table: tension, length, sag, straight-segment
    errors, estimate. Empty for a shape that did not converge (the caller says why)."""
    if not result.converged[i]:
        return []
    error = "{:.2e}"
    return [
        ("tension at the upper node", _number(float(result.tension_upper[i]), "N")),
        ("tension at the lower node", _number(float(result.tension_lower[i]), "N")),
        ("length L_t", _number(float(result.length[i]), "m")),
        ("sag (largest distance from the chord)", _number(float(result.sag[i]), "m")),
        ("straight-segment error, upper node", _fmt(error, float(result.straight_error_upper[i]))),
        ("straight-segment error, lower node", _fmt(error, float(result.straight_error_lower[i]))),
        ("estimated error of the shape", _fmt(error, float(result.estimate[i]))),
    ]


def _fmt(pattern: str, x: float) -> str:
    return pattern.format(x) if math.isfinite(x) else "undefined"
