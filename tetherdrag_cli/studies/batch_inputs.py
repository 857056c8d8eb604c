"""What a batch is given: its options, the template's diameter, and the input warnings tallied.

:class:`BatchOptions` says what :func:`~tetherdrag_cli.studies.batch.run_batch` computes and how
(:func:`options_for` builds it from a template case and the command line's overrides);
:class:`InputTally` gathers, chunk by chunk over a state file, what the commands warn about.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..io.case import Case
from ..io.hdf5io import DEFAULT_COMPRESSION
from ..physics.elements import element_midpoints, reynolds_numbers
from ..physics.environment import Environment
from ..physics.models import MODEL_NAMES, REFERENCE_REYNOLDS_SAMPLES, check_reynolds
from ..physics.plausibility import Implausible, find_implausible, merge_findings, with_total
from ..physics.quadrature import DEFAULT_QUADRATURE, QUADRATURES
from ..physics.reference import DEFAULT_RTOL
from ..physics.segment import SegmentStates
from ..physics.split import SPLIT_RULES

#: Rows read, computed and written at a time unless told otherwise: one HDF5 chunk of the result
#: file (``hdf5io.CHUNK_ROWS``). Fresh memory is dear on a virtual machine (a page touched for
#: the first time is a fault the host serves): with 65,536 a run peaked at 230 MB and took 1.33 s
#: after a pause of 4 s, with 32,768 178 MB and 0.92 s (medians of 5, docs/performance.md).
DEFAULT_CHUNK_SIZE = 32768


@dataclass(frozen=True)
class BatchOptions:
    """What to compute, and how.

    Parameters
    ----------
    n_elements : int
        ``N_E`` of 'multi'.
    rule : str
        Split rule of 'single' and 'multi'.
    epsilon : float
        Smooth-norm parameter [m/s, m].
    models : tuple of str
        Which of 'split', 'single', 'multi'.
    reference : bool
        Whether to compute the reference and the errors against it.
    rtol : float
        Relative tolerance of the reference [-].
    chunk_size : int
        Rows per chunk.
    workers : int
        Processes computing chunks (1: in this process).
    compression : str
        Compression of the output datasets (a key of ``hdf5io.COMPRESSION``).
    quadrature : str
        Quadrature rule of 'multi' (a key of ``QUADRATURES``), built for each chunk's states.
    """

    n_elements: int
    rule: str
    epsilon: float
    models: tuple[str, ...] = MODEL_NAMES
    reference: bool = False
    rtol: float = DEFAULT_RTOL
    chunk_size: int = DEFAULT_CHUNK_SIZE
    workers: int = 1
    compression: str = DEFAULT_COMPRESSION
    quadrature: str = DEFAULT_QUADRATURE

    def __post_init__(self) -> None:
        if self.n_elements < 1:
            raise ValueError(f"n_elements must be >= 1, got {self.n_elements}")
        if self.rule not in SPLIT_RULES:
            raise ValueError(f"unknown split rule {self.rule!r}")
        if self.quadrature not in QUADRATURES:
            raise ValueError(f"unknown quadrature rule {self.quadrature!r}")
        if not self.models or any(m not in MODEL_NAMES for m in self.models):
            raise ValueError(f"models must be a non-empty subset of {MODEL_NAMES}, got {self.models}")
        if len(set(self.models)) != len(self.models):
            raise ValueError(f"models repeated: {self.models}")
        if self.chunk_size < 1 or self.workers < 1:
            raise ValueError("chunk_size and workers must be >= 1")


class InputTally:
    """What the commands warn about, tallied chunk by chunk over a state file.

    The rules of :mod:`~tetherdrag_cli.physics.plausibility`, and the Reynolds numbers of every
    model asked for (at its element midpoints) and of the reference (at its sample points)
    outside the correlation's range, in the words of
    :func:`~tetherdrag_cli.physics.models.reynolds_warnings`.
    """

    def __init__(self, environment: Environment, options: BatchOptions) -> None:
        self.environment = environment
        self.options = options
        self.n_states = 0
        self.findings: list[Implausible] = []
        self.correlation = environment.drag_coefficient
        self.valid: tuple[float, float] | None = getattr(self.correlation, "valid_reynolds", None)
        self.positions: dict[str, NDArray[np.float64]] = {}
        if self.valid is not None:
            for name in options.models:
                self.positions[name] = element_midpoints(options.n_elements if name == "multi" else 1)
            if options.reference:
                self.positions["reference"] = np.linspace(0.0, 1.0, REFERENCE_REYNOLDS_SAMPLES)
        # per name: states with any point outside, most points outside in a state, low, high
        self.reynolds: dict[str, list[float]] = {n: [0, 0, np.inf, -np.inf] for n in self.positions}

    def add(self, states: SegmentStates) -> None:
        """Tally one chunk (states beyond what a double holds warn nothing here: the result check
        of :func:`~tetherdrag_cli.studies.batch.run_batch` reports them)."""
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            self._add(states)

    def _add(self, states: SegmentStates) -> None:
        self.n_states += len(states)
        self.findings = merge_findings(self.findings, find_implausible(states, self.environment))
        for name, phi in self.positions.items():
            eps = 0.0 if name == "reference" else self.options.epsilon
            check = check_reynolds(reynolds_numbers(states, phi, self.environment, eps), self.correlation)
            bad = check.out_of_range > 0
            if bad.any():
                tally = self.reynolds[name]
                tally[0] += int(bad.sum())
                tally[1] = max(tally[1], int(check.out_of_range.max()))
                tally[2] = min(tally[2], float(np.nanmin(check.low[bad])))
                tally[3] = max(tally[3], float(np.nanmax(check.high[bad])))

    def warnings(self) -> list[str]:
        """One line per implausible quantity and per model with Reynolds numbers out of range."""
        messages = [f.message for f in with_total(self.findings, self.n_states)]
        if self.valid is None:
            return messages
        name_of = getattr(self.correlation, "name", "correlation")
        range_text = f"the range of '{name_of}' ({self.valid[0]:g} to {self.valid[1]:g})"
        for name, (count, most, low, high) in self.reynolds.items():
            if not count:
                continue
            points = len(self.positions[name])
            if name == "reference":
                what = f"the reference: Re leaves {range_text} along part of the segment"
                detail = f"{int(most)} of {points} sampled points"
            else:
                what = f"'{name}': Re outside {range_text}"
                detail = f"{int(most)} of {points} element{'s' if points > 1 else ''}"
            values = f"Re = {low:.3g}" if low == high else f"Re from {low:.3g} to {high:.3g}"
            states = "" if self.n_states == 1 else f" in {int(count):,} of {self.n_states:,} states"
            messages.append(
                f"{what}{states} ({detail}, {values}); the correlation is evaluated there all the same"
            )
        return messages


def options_for(
    case: Case,
    elements: int | None = None,
    rule: str | None = None,
    quadrature: str | None = None,
    **kwargs: Any,
) -> BatchOptions:
    """:class:`BatchOptions` from a template case, with command-line overrides."""
    return BatchOptions(
        n_elements=elements if elements is not None else case.n_elements,
        rule=rule if rule is not None else case.rule,
        epsilon=case.epsilon,
        quadrature=quadrature if quadrature is not None else case.quadrature,
        **kwargs,
    )


def template_diameter(case: Case) -> float | None:
    """The template's ``[segment] diameter`` [m], used when a state file has none."""
    if case.diameter is not None:
        return case.diameter
    return None if case.states is None else float(case.states.diameter[0])


__all__ = ["DEFAULT_CHUNK_SIZE", "BatchOptions", "InputTally", "options_for", "template_diameter"]
