"""The flexible tether in ``evaluate`` and the warning of a shape that did not converge.

The block of one case's flexible tether (:class:`~tetherdrag_cli.physics.flexible.FlexibleResult`)
as ``evaluate`` adds it to its output: the JSON object of :mod:`.flexible_block`, a table of the
node forces with its rows below, and the warning of a shape that did not converge (``convergence``
prints it too). No physics here.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..io.case import Case
from ..physics.flexible import FlexibleResult
from .console import shown
from .flexible_block import flexible_json, flexible_rows
from .report import Addition


def flexible_warnings(shape: FlexibleResult, i: int = 0) -> list[str]:
    """The warning of a flexible tether whose shape did not converge (empty when it did)."""
    if shape.converged[i]:
        return []
    return [f"the flexible tether's shape did not converge ({shape.reason[i]}): it gives no results"]


#: The flexible tether's node forces as ``evaluate`` shows them: label and field.
FLEXIBLE_FORCES = (("F_u", "upper"), ("P F_u", "upper_perp"), ("F_l", "lower"), ("P F_l", "lower_perp"))


def _number(x: float) -> str:
    """Six significant digits less one, so that the flexible block fits 80 columns."""
    return "n/a" if not math.isfinite(x) else f"{x + 0.0: .5e}"


def flexible_table(case: Case, shape: FlexibleResult, i: int = 0) -> Any:
    """The flexible tether of state ``i``: its node forces and their chord-normal parts [N],
    with the rows of :func:`~.flexible_block.flexible_rows` below; for a shape that did not
    converge, one line saying so (no numbers: they are not results)."""
    from rich.table import Table
    from rich.text import Text

    title = f"{shown(case.name)}: flexible tether (quasi-static, inextensible)"
    if not shape.converged[i]:
        return Text(f"{title}: the shape did not converge ({shown(shape.reason[i])}); no results")
    table = Table(title=title, title_justify="left")
    for col in ("force [N]", "x", "y", "z", "|.|"):
        table.add_column(col, justify="left" if col == "force [N]" else "right")
    for label, field in FLEXIBLE_FORCES:
        v = getattr(shape, field)[i]
        table.add_row(label, *(_number(float(c)) for c in v), _number(float(np.linalg.norm(v))))
    notes = ["F_u, F_l: the tether's pull on the upper and lower node; P F: the part normal to the chord"]
    notes += [f"{label}: {value}" for label, value in flexible_rows(shape, i)]
    notes.append("straight-segment error: |P (F_flexible - F_straight)| / |D_ref|")
    table.caption = "\n".join(notes)
    table.caption_justify = "left"
    return table


def flexible_addition(case: Case, shape: FlexibleResult, i: int = 0) -> Addition:
    """What a case's flexible tether adds to ``evaluate``: the ``flexible`` key, its table, its warning."""
    return Addition(
        {"flexible": flexible_json(shape, i)}, flexible_table(case, shape, i), flexible_warnings(shape, i)
    )
