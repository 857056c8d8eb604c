"""``export``: a case's validated model written as a function an optimiser can load.

:func:`export_case` builds the CasADi function of :mod:`tetherdrag_cli.physics.symbolic` from
a case (its wind, air, drag law, C_D, epsilon and tether diameter, with the quadrature, N and
split rule of the case or of the overrides) and writes it through
:func:`~tetherdrag_cli.io.outputs.atomic_file`, as every output (``docs/outputs.md``): a temporary
file renamed into place (a failed export leaves nothing under the requested name and the old
file as it was), mode 0644 under the usual umask, missing directories created. The bytes are
those ``casadi.Function.save`` writes, serialised in memory (:func:`casadi_file_bytes`): CasADi's
own writer does not report a failed write, so a full disk left a truncated file behind.

The function's size grows as N: each node adds its drag's expression graph (5 to 17 kB of the
file per node for the shipped cases, and about five times that in memory while it is built and
serialised, at 1 to 6 ms a node). Before building, :func:`check_export_size` estimates the file
from two small functions of the same model (N = 8 and 16) and refuses an N whose function would
exceed :data:`MAX_EXPORT_BYTES`, naming the option (``--elements``) or the case's key
(``[models] elements``), and the largest N this model allows. The build calls ``interrupt_check``
after every node: CasADi swallows the exception a signal handler raises inside its calls, so a
command looks at the caught signal there.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..io.case import Case
from ..io.outputs import OutputError, atomic_file
from ..physics.quadrature import evaluations
from ..physics.symbolic import INPUTS, OUTPUTS, UnsupportedExport, casadi_segment_function

#: Export formats: name -> what to install when it is missing.
FORMATS = {"casadi": "pip install 'tetherdrag[casadi]'"}
#: The largest function written [bytes]: 16 MiB (about 1,000 to 3,000 nodes for the shipped
#: cases, a few seconds to build and some 150 MB of memory).
MAX_EXPORT_BYTES = 16 * 2**20
#: The N of the two small functions whose sizes give the size of one node.
PROBE_ELEMENTS = (8, 16)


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


def casadi_file_text(function: Any) -> str:
    """What ``function.save(path)`` writes (CasADi's serialised function, ASCII text that
    ``Function.load`` reads), made in memory so that a failed write is seen (a test holds the
    two equal)."""
    import casadi

    serializer = casadi.StringSerializer()
    serializer.pack(function)
    return str(serializer.encode())


def casadi_file_bytes(function: Any) -> bytes:
    """:func:`casadi_file_text` as the bytes of the file."""
    return casadi_file_text(function).encode("ascii")


def _out_of_memory(exc: BaseException) -> bool:
    """Whether CasADi failed for lack of memory: ``MemoryError``, its ``std::bad_alloc`` (a
    ``RuntimeError``), or SWIG's failure to convert the serialised text (a
    ``NotImplementedError`` "Wrong number or type of arguments", seen under ``ulimit -v``)."""
    if isinstance(exc, MemoryError):
        return True
    text = str(exc)
    return "bad_alloc" in text or (isinstance(exc, NotImplementedError) and "Serializer" in text)


def estimated_export_bytes(build: Callable[[int], Any], n_elements: int) -> tuple[int, float]:
    """The size [bytes] of the file of the function with ``n_elements`` nodes, and of one node,
    before it is built.

    ``build(n)`` makes the function with ``n`` nodes. The size is linear in N (each node adds
    the same expression graph): it is extrapolated from the functions at
    :data:`PROBE_ELEMENTS` (a few ms), within a few per cent (``graded``: slightly above).
    """
    low_n, high_n = PROBE_ELEMENTS
    low, high = (len(casadi_file_bytes(build(k))) for k in PROBE_ELEMENTS)
    per_element = max((high - low) / (high_n - low_n), 1.0)
    return round(high + per_element * (n_elements - high_n)), per_element


def check_export_size(build: Callable[[int], Any], n_elements: int, source: str, key: str) -> None:
    """Refuse, before it is built, a function of ``n_elements`` nodes whose file would be larger
    than :data:`MAX_EXPORT_BYTES` (:func:`estimated_export_bytes`).

    Raises
    ------
    InputError
        Naming ``source`` and ``key`` (the option or the case's key that set N), the estimate and
        the largest N the limit allows for this model.
    """
    if n_elements <= PROBE_ELEMENTS[1]:
        return
    estimate, per_element = estimated_export_bytes(build, n_elements)
    if estimate > MAX_EXPORT_BYTES:
        largest = n_elements - math.ceil((estimate - MAX_EXPORT_BYTES) / per_element)
        raise InputError(
            source,
            key,
            f"N = {n_elements:,} would export a function of about {estimate / 2**20:,.1f} MiB "
            f"({per_element / 1000:.1f} kB a node); the limit is {MAX_EXPORT_BYTES // 2**20} MiB: "
            f"N at most {largest:,} for this model",
        )


def _write_whole(out: str | Path, text: str) -> None:
    """The ASCII ``text`` to ``out`` through :func:`~tetherdrag_cli.io.outputs.atomic_file`, in
    pieces of 1 MiB (no second copy of the whole in memory), its size on the disk checked
    before it is renamed into place."""
    piece = 2**20
    with atomic_file(out, "wb", "--out") as handle:
        for start in range(0, len(text), piece):
            handle.write(text[start : start + piece].encode("ascii"))
        handle.flush()
        written = os.fstat(handle.fileno()).st_size
        if written != len(text):
            raise OutputError(
                str(out),
                "--out",
                f"cannot write {out} (wrote {written} of {len(text)} bytes); nothing written",
            )


def export_case(
    case: Case,
    out: str | Path,
    fmt: str = "casadi",
    quadrature: str | None = None,
    elements: int | None = None,
    rule: str | None = None,
    interrupt_check: Callable[[], None] | None = None,
) -> ExportSummary:
    """Write the model of ``case`` to ``out`` in format ``fmt`` (see :data:`FORMATS`).

    ``interrupt_check`` is called after every node of the build and after serialising (it
    raises to stop: a command's check for a stop signal).

    Raises
    ------
    InputError
        An unknown format, a case without ``[segment]`` (its diameter is baked in), a model the
        export does not cover, or an N whose function would exceed :data:`MAX_EXPORT_BYTES`.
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
    except ModuleNotFoundError:
        raise MissingDependency(f"export --format {fmt} needs CasADi: {FORMATS[fmt]}") from None
    except ImportError as exc:  # installed, but it cannot be loaded (a memory limit, a broken library)
        raise MissingDependency(f"export --format {fmt}: CasADi cannot be loaded ({exc})") from None
    if case.states is None:
        raise InputError(
            case.path,
            "[segment]",
            "missing: export bakes in the tether diameter (and, for 'graded', the layout)",
        )
    quad = quadrature if quadrature is not None else case.quadrature
    n = elements if elements is not None else case.n_elements
    used_rule = rule if rule is not None else case.rule
    check = interrupt_check or (lambda: None)
    build = functools.partial(
        casadi_segment_function,
        case.environment,
        float(case.states.diameter[0]),
        case.epsilon,
        quad,
        rule=used_rule,
        layout_states=case.states,
    )
    source, key = ("--elements", "") if elements is not None else (case.path, "[models] elements")
    try:
        check_export_size(build, n, source, key)
        function = build(n, on_element=check)
        check()
        text, name = casadi_file_text(function), function.name()
        del function  # the expression graph, before the file is written
    except UnsupportedExport as exc:
        raise InputError(case.path, "", f"cannot export: {exc}") from None
    except (MemoryError, RuntimeError, NotImplementedError) as exc:
        if not _out_of_memory(exc):
            raise
        raise InputError(
            source, key, f"out of memory building the function of N = {n:,} nodes; give a smaller N"
        ) from None
    check()
    _write_whole(out, text)
    law = getattr(case.environment.law, "name", type(case.environment.law).__name__)
    return ExportSummary(str(out), name, quad, n, evaluations(quad, n), used_rule, law)
