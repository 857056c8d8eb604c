"""CSV tables written by the commands: the sweep of ``tetherdrag convergence --csv``.

:func:`write_csv` writes any table atomically through :mod:`tetherdrag_cli.io.outputs` (UTF-8,
the ``csv`` module's default dialect, ``\\r\\n`` line ends): floats in full precision
(``repr``, so that they read back exactly), empty where not finite; other cells as ``str``.
:func:`write_convergence_csv` is the layout of ``convergence --csv``: one row per case and N_E,

    case, n_elements, model, error_{total,upper,lower,moment}, floor_{total,upper,lower,moment}, status

from the studies of :func:`tetherdrag_cli.studies.convergence.convergence_case` (read by their
attributes; this module imports nothing above io).
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from ..errors import printable
from ..physics.models import QUANTITIES
from .outputs import Transaction

#: The columns of ``convergence --csv``.
CONVERGENCE_HEADER = [
    "case",
    "n_elements",
    "model",
    *(f"error_{q}" for q in QUANTITIES),
    *(f"floor_{q}" for q in QUANTITIES),
    "status",
]


def csv_cell(value: Any) -> Any:
    """A cell as written: a float in full precision (``repr``), empty if not finite; a string
    (a case name) with its control characters as their escapes
    (:func:`~tetherdrag_cli.errors.printable`: one row stays one line, no terminal escape
    reaches whoever reads the file); else as is.

    Examples
    --------
    >>> csv_cell(0.1), csv_cell(np.float64(2.5e-17)), csv_cell(float("nan")), csv_cell(3)
    ('0.1', '2.5e-17', '', 3)
    >>> csv_cell("x\\x1b[2J\\nnext")
    'x\\\\x1b[2J\\\\nnext'
    """
    if isinstance(value, float | np.floating):
        x = float(value)
        return repr(x) if math.isfinite(x) else ""
    if isinstance(value, str):
        return printable(value)
    return value


def write_csv(
    path: str | os.PathLike[str],
    header: Sequence[str],
    rows: Iterable[Sequence[Any]],
    transaction: Transaction | None = None,
    option: str = "",
) -> None:
    """Write a header and rows to ``path`` atomically; cells through :func:`csv_cell`.

    With ``transaction``, the rename waits for it to commit.

    Raises
    ------
    InputError
        When the file cannot be written (a full disk included), naming ``option``.
    """
    with contextlib.ExitStack() as stack:
        tx = transaction if transaction is not None else stack.enter_context(Transaction())
        with tx.file(path, "w", option, encoding="utf-8", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(header)
            for row in rows:
                writer.writerow([csv_cell(cell) for cell in row])


def convergence_rows(results: Iterable[tuple[Any, Any]]) -> Iterable[list[Any]]:
    """The rows of ``convergence --csv``: per ``(case, study)`` one row per N_E of the sweep."""
    for case, study in results:
        s = study.sweep
        for i, n in enumerate(s.n_elements):
            yield [
                case.name,
                int(n),
                "split = single" if n == 1 else "multi",
                *(float(s.error[q][i]) for q in QUANTITIES),
                *(float(s.floor[q][i]) for q in QUANTITIES),
                str(s.status[i]),
            ]


def write_convergence_csv(
    path: str | os.PathLike[str],
    results: Sequence[tuple[Any, Any]],
    transaction: Transaction | None = None,
    option: str = "--csv",
) -> None:
    """Write the sweeps of ``results`` (``(case, study)`` pairs) as the CSV of ``convergence --csv``."""
    write_csv(path, CONVERGENCE_HEADER, convergence_rows(results), transaction, option)


__all__ = ["CONVERGENCE_HEADER", "convergence_rows", "csv_cell", "write_convergence_csv", "write_csv"]
