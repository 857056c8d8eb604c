"""No result leaves holding NaN or infinity: the check the commands and studies call.

The case files' ranges (``docs/case-format.md``) keep every input where the formulas are finite,
but a state can still overflow or fall outside a model (a result file's row, a combination of
extreme values). :func:`require_finite` raises :class:`~tetherdrag_cli.errors.InputError` naming
the source, the quantity and the first state (or row) at fault; the commands turn it into one
line and exit code 2. :func:`require_finite_evaluation` applies it to everything an
:class:`~tetherdrag_cli.physics.models.Evaluation` holds that a command prints.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import InputError


def require_finite(
    source: str, arrays: Mapping[str, ArrayLike], row_offset: int = 0, unit: str = "state"
) -> None:
    """Raise if any of ``arrays`` holds NaN or infinity.

    Parameters
    ----------
    source : str
        What the numbers came from (a case file, a state file), named in the message.
    arrays : mapping of str to array_like
        Named results, each with the states (rows) along its first axis.
    row_offset : int
        Index of the first row of the arrays in ``source`` (a chunk's start in a state file).
    unit : str
        What a row is called in the message: ``"state"`` or ``"row"``.

    Raises
    ------
    InputError
        ``source: <name>: non-finite result (nan) in state 3 ...``, for the first array (in the
        mapping's order) and the first row holding a non-finite value.

    Examples
    --------
    >>> require_finite("a.toml", {"total": [[1.0, 2.0, 3.0]]})
    >>> try:
    ...     require_finite("s.h5", {"total": [[1.0, 2.0, 3.0], [float("nan"), 0.0, 0.0]]}, 10, "row")
    ... except InputError as exc:
    ...     print(str(exc)[:54])
    s.h5: total: non-finite result (nan) in row 11 (the fi
    """
    for name, values in arrays.items():
        a = np.asarray(values, dtype=float)
        if _surely_finite(a):
            continue
        bad = ~np.isfinite(a)
        if not bad.any():
            continue
        flat = a.reshape(len(a), -1) if a.ndim else a.reshape(1, 1)
        rows = np.flatnonzero(~np.isfinite(flat).all(axis=1))
        first = int(rows[0])
        value = flat[first][~np.isfinite(flat[first])][0]
        raise InputError(
            source,
            name,
            f"non-finite result ({float(value)}) in {unit} {row_offset + first} (the first of {len(rows)}); "
            "the inputs there are outside what the models can represent",
        )


def _surely_finite(a: np.ndarray) -> bool:
    """Whether every value of ``a`` is finite, by its sum (one pass, no array of booleans): a
    sum is finite only if every term is, since an infinity or a NaN makes every partial sum
    that holds it infinite or NaN. False may also mean that finite values overflowed the sum;
    the caller then looks value by value."""
    with np.errstate(over="ignore", invalid="ignore"):
        return math.isfinite(float(np.add.reduce(a.reshape(-1))))


def evaluation_arrays(ev: Any) -> dict[str, Any]:
    """The printed forces of an ``Evaluation``: node forces, totals and moments of every model,
    estimate and the reference, keyed ``"<model> <quantity>"``.

    The normalised errors and the reference's error estimate are left out: they are undefined
    (NaN or infinity, printed as null) where the reference drag is exactly zero, by design.
    """
    out: dict[str, Any] = {}
    groups = [(name, r.forces) for name, r in ev.models.items()]
    groups += [(name, r.forces) for name, r in ev.estimates.items()]
    if ev.reference_forces is not None:
        groups.append(("reference", ev.reference_forces))
    for name, forces in groups:
        for quantity in ("total", "upper", "lower", "moment"):
            out[f"{name} {quantity}"] = getattr(forces, quantity)
    return out


def require_finite_evaluation(ev: Any, source: str, row_offset: int = 0, unit: str = "state") -> None:
    """:func:`require_finite` on everything :func:`evaluation_arrays` lists."""
    require_finite(source, evaluation_arrays(ev), row_offset, unit)
