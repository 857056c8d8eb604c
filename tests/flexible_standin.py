"""Planted flexible-tether results, for tests of how commands and studies present one.

Not physics: :func:`planted_shapes` (in place of ``physics.flexible.solve_shapes``) gives a
:class:`FlexibleResult` whose straight forces are the straight reference of the chord
(equivalent split) and whose flexible forces differ from them by planted offsets, chord-normal
``PLANTED_UPPER``/``PLANTED_LOWER`` times ``|D_ref|`` on two orthogonal normals, plus an
along-chord part (which no straight-segment error may see): the floors are then known in closed
form. :func:`not_converged` turns a result into one the solver could not solve.
"""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any

import numpy as np

from tetherdrag_cli.physics.flexible import FlexibleResult
from tetherdrag_cli.physics.models import node_forces
from tetherdrag_cli.physics.reference import reference_load

#: Planted chord-normal offsets of the flexible node forces [|D_ref|].
PLANTED_UPPER, PLANTED_LOWER = 6e-3, 2e-3


def _normals(chord: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    side = np.cross(chord, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side, axis=-1, keepdims=True)
    return side, np.cross(chord, side)


def planted_shapes(
    states: Any, environment: Any, spec: Any, epsilon: float = 0.0, **_: Any
) -> FlexibleResult:
    m = len(states)
    ref = node_forces(reference_load(states, environment).load, states, "equivalent")
    scale = np.linalg.norm(ref.total, axis=-1)
    chord = states.axis / states.length[:, None]
    n1, n2 = _normals(chord)
    upper = ref.upper + PLANTED_UPPER * scale[:, None] * n1 + 7.0 * chord
    lower = ref.lower + PLANTED_LOWER * scale[:, None] * n2 - 3.0 * chord

    def perp(v: np.ndarray) -> np.ndarray:
        return v - np.sum(v * chord, axis=-1, keepdims=True) * chord

    return FlexibleResult(
        upper=upper,
        lower=lower,
        upper_perp=perp(upper),
        lower_perp=perp(lower),
        tension_upper=np.full(m, 3000.0),
        tension_lower=np.full(m, 2990.0),
        length=states.length * 1.001,
        sag=np.full(m, 6.0),
        straight_upper=ref.upper,
        straight_lower=ref.lower,
        straight_error_upper=np.full(m, PLANTED_UPPER),
        straight_error_lower=np.full(m, PLANTED_LOWER),
        drag_scale=scale,
        estimate=np.full(m, 1e-9),
        converged=np.ones(m, dtype=bool),
        reason=("",) * m,
        arc=np.zeros((m, 2)),
        positions=np.zeros((m, 2, 3)),
        tensions=np.zeros((m, 2)),
        tolerance=1e-8,
    )


def not_converged(result: FlexibleResult, reason: str = "the shooting did not close") -> FlexibleResult:
    """``result`` as a solver reports a shape it could not solve: NaN numbers, ``converged`` False."""
    m = len(result.converged)
    skip = {"converged", "reason", "tolerance"}
    nan = {
        f.name: np.full_like(getattr(result, f.name), np.nan) for f in fields(result) if f.name not in skip
    }
    return replace(result, **nan, converged=np.zeros(m, dtype=bool), reason=(reason,) * m)
