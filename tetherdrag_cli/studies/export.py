"""``export``: a case's validated model written as a function an optimiser can load.

:func:`export_case` builds the CasADi function of :mod:`tetherdrag_cli.physics.symbolic` from
a case (its wind, air, drag law, C_D, epsilon and tether diameter, with the quadrature, N and
split rule of the case or of the overrides) and writes it through
:func:`~tetherdrag_cli.io.outputs.atomic_file`, as every output (``docs/outputs.md``): a temporary
file renamed into place (a failed export leaves nothing under the requested name and the old
file as it was), mode 0644 under the usual umask, missing directories created. The bytes are
those ``casadi.Function.save`` writes, serialised in memory (:func:`casadi_file_bytes`): CasADi's
own writer does not report a failed write, so a full disk left a truncated file behind.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..io.case import Case
from ..io.outputs import atomic_file
from ..physics.quadrature import evaluations
from ..physics.symbolic import INPUTS, OUTPUTS, UnsupportedExport, casadi_segment_function

#: Export formats: name -> what to install when it is missing.
FORMATS = {"casadi": "pip install 'tetherdrag[casadi]'"}


class MissingDependency(Exception):
    """An optional package an export format needs is not installed."""


@dataclass(frozen=True)
class ExportSummary:
    """What was written: the file, the function's signature and the model it carries."""

    path: str
    name: str
    quadrature: str
    n_elements: int
    evaluations: int
    rule: str
    law: str

    def describe(self) -> str:
        return (
            f"{self.name}({', '.join(INPUTS)}) -> ({', '.join(OUTPUTS)}): law '{self.law}', "
            f"{self.quadrature} rule with N = {self.n_elements} ({self.evaluations} drag evaluations), "
            f"split rule '{self.rule}'"
        )


def casadi_file_bytes(function: Any) -> bytes:
    """The bytes ``function.save(path)`` writes (CasADi's serialised function, ``Function.load``
    reads them), made in memory so that a failed write is seen (a test holds the two equal)."""
    import casadi

    serializer = casadi.StringSerializer()
    serializer.pack(function)
    return str(serializer.encode()).encode("ascii")


def export_case(
    case: Case,
    out: str | Path,
    fmt: str = "casadi",
    quadrature: str | None = None,
    elements: int | None = None,
    rule: str | None = None,
) -> ExportSummary:
    """Write the model of ``case`` to ``out`` in format ``fmt`` (see :data:`FORMATS`).

    Raises
    ------
    InputError
        An unknown format, a case without ``[segment]`` (its diameter is baked in), or a model the
        export does not cover.
    OutputError
        ``out`` cannot be written (an ``InputError`` too: "no space left writing OUT", "cannot
        write OUT (reason)").
    MissingDependency
        The format's package is not installed (the message says how to install it).
    """
    if fmt not in FORMATS:
        raise InputError(
            "--format", "", f"unknown export format {fmt!r}; expected one of {', '.join(FORMATS)}"
        )
    try:
        import casadi  # noqa: F401
    except ImportError:
        raise MissingDependency(f"export --format {fmt} needs CasADi: {FORMATS[fmt]}") from None
    if case.states is None:
        raise InputError(
            case.path,
            "[segment]",
            "missing: export bakes in the tether diameter (and, for 'graded', the layout)",
        )
    quad = quadrature if quadrature is not None else case.quadrature
    n = elements if elements is not None else case.n_elements
    used_rule = rule if rule is not None else case.rule
    try:
        function = casadi_segment_function(
            case.environment, float(case.states.diameter[0]), case.epsilon, quad, n, used_rule, case.states
        )
    except UnsupportedExport as exc:
        raise InputError(case.path, "", f"cannot export: {exc}") from None
    data = casadi_file_bytes(function)
    with atomic_file(out, "wb", "--out") as handle:
        handle.write(data)
    law = getattr(case.environment.law, "name", type(case.environment.law).__name__)
    return ExportSummary(str(out), function.name(), quad, n, evaluations(quad, n), used_rule, law)
