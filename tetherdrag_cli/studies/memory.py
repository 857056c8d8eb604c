"""The memory of a request, estimated before anything is allocated; evaluations in chunks.

:func:`~tetherdrag_cli.physics.models.evaluate_states` holds temporaries of shape
``(M, N_E, 3)``: ``M`` states of ``N_E`` elements take about :data:`BYTES_PER_ELEMENT` bytes per
state and element at its peak. :func:`evaluate_in_chunks` evaluates the states in runs that
fit :data:`CHUNK_BYTES` and joins the results, so the memory no longer grows with ``M N_E``
(every state's numbers are the same as from one call); :func:`check_memory` refuses, in one
line, a request whose single state does not fit :data:`MEMORY_LIMIT`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..errors import InputError
from ..physics.environment import Environment
from ..physics.fast import forces_with, state_rows
from ..physics.models import Evaluation, ModelOptions, NodeForces, evaluate_with
from ..physics.reference import DEFAULT_RTOL
from ..physics.segment import SegmentStates

#: Peak bytes per state and element of ``evaluate_states`` (measured with tracemalloc: about
#: 180 B on numpy 2; rounded up for a margin; tests/io/test_outputs.py checks it bounds the peak).
BYTES_PER_ELEMENT = 256
#: Bytes per state whatever N_E (the reference, the estimates, the results) [B], rounded up.
BYTES_PER_STATE = 16_384
#: Memory one chunk of an evaluation may take [B].
CHUNK_BYTES = 256 * 2**20
#: Largest memory a single state's evaluation may take before it is refused [B].
MEMORY_LIMIT = 4 * 2**30
#: Element evaluations per call of the compiled kernel, which cannot be interrupted while it
#: runs: a few tenths of a second at most on a loaded machine, so that Ctrl-C stops a long
#: sweep within a second.
ELEMENTS_PER_CALL = 2_000_000


def evaluation_bytes(n_states: int, n_elements: int) -> int:
    """Estimated peak memory of ``evaluate_states`` on ``n_states`` states of ``n_elements`` [B].

    Examples
    --------
    >>> evaluation_bytes(400, 1_000_000) / 2**30 > 90  # trajectory -n 1000000 in one call
    True
    """
    return int(n_states) * (int(n_elements) * BYTES_PER_ELEMENT + BYTES_PER_STATE)


def chunk_states(n_elements: int, budget: int = CHUNK_BYTES) -> int:
    """How many states one chunk holds so that it fits ``budget`` [B] (at least one).

    Examples
    --------
    >>> chunk_states(1_000_000), chunk_states(10)
    (1, 14169)
    """
    return int(min(65_536, max(1, budget // evaluation_bytes(1, n_elements))))


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def check_memory(n_elements: int, source: str = "", key: str = "", limit: int = MEMORY_LIMIT) -> None:
    """Refuse an evaluation whose single state would need more than ``limit`` bytes.

    Raises
    ------
    InputError
        Naming the estimate, the limit and what to do.
    """
    need = evaluation_bytes(1, n_elements)
    if need > limit:
        raise InputError(
            source,
            key,
            f"N_E = {n_elements} needs about {_gib(need)} per state, above the limit of {_gib(limit)}; "
            "use fewer elements",
        )


def _join(parts: list[Any]) -> Any:
    """Join per-chunk results field by field: arrays along their first axis, dictionaries key by
    key, dataclasses field by field; anything else (names, counts, tolerances) from the first."""
    first = parts[0]
    if isinstance(first, np.ndarray):
        return np.concatenate(parts, axis=0)
    if isinstance(first, dict):
        return {key: _join([p[key] for p in parts]) for key in first}
    if dataclasses.is_dataclass(first) and not isinstance(first, type):
        values = {f.name: _join([getattr(p, f.name) for p in parts]) for f in dataclasses.fields(first)}
        return type(first)(**values)
    return first


def model_forces_in_chunks(
    states: SegmentStates,
    environment: Environment,
    options: ModelOptions,
    per_call: int = ELEMENTS_PER_CALL,
) -> dict[str, NodeForces]:
    """:func:`~tetherdrag_cli.physics.fast.model_forces` in runs of states of about ``per_call``
    element evaluations each, so that a signal is handled between runs (the same numbers); the
    quadrature rule of ``options`` is built for each run.

    Raises
    ------
    InputError
        When one state alone would exceed :data:`MEMORY_LIMIT` (:func:`check_memory`).
    """
    check_memory(options.n_elements, "elements")
    m = len(states)
    step = max(1, per_call // max(options.n_elements, 1))
    if step >= m:
        return forces_with(states, environment, options)
    parts = [
        forces_with(state_rows(states, start, start + step), environment, options)
        for start in range(0, m, step)
    ]
    return {name: _join([p[name] for p in parts]) for name in options.models}


def evaluate_in_chunks(
    states: SegmentStates,
    environment: Environment,
    options: ModelOptions,
    rtol: float = DEFAULT_RTOL,
    budget: int = CHUNK_BYTES,
) -> Evaluation:
    """:func:`~tetherdrag_cli.physics.models.evaluate_states` in chunks of states that fit ``budget``.

    Returns
    -------
    Evaluation
        The same numbers as one call on all states; its ``states`` are ``states``.

    Raises
    ------
    InputError
        When one state alone would exceed :data:`MEMORY_LIMIT` (:func:`check_memory`).
    """
    check_memory(options.n_elements, "elements")
    m = len(states)
    step = chunk_states(options.n_elements, budget)
    if step >= m:
        return evaluate_with(states, environment, options, rtol=rtol)
    parts = [
        evaluate_with(state_rows(states, start, start + step), environment, options, rtol=rtol)
        for start in range(0, m, step)
    ]
    return dataclasses.replace(_join(parts), states=states)


__all__ = [
    "BYTES_PER_ELEMENT",
    "CHUNK_BYTES",
    "MEMORY_LIMIT",
    "check_memory",
    "chunk_states",
    "evaluate_in_chunks",
    "evaluation_bytes",
    "model_forces_in_chunks",
]
