"""``tetherdrag batch`` as a library: the note's models (and the reference) over a state file.

The driver streams: it reads the state file in chunks of ``chunk_size`` rows
(:class:`~tetherdrag_cli.io.hdf5io.StateReader`, which checks every row), computes each chunk
(:func:`compute_chunk`: the fused kernel of :mod:`tetherdrag_cli.physics.fast`, and the reference of
:mod:`tetherdrag_cli.physics.reference` in runs of :data:`REFERENCE_STATES_PER_CALL` states), and writes
it in order to a temporary file renamed to the output at the end
(:class:`~tetherdrag_cli.io.hdf5io.AtomicWriter`). At most ``2 W`` chunks are in memory at a time,
so peak memory depends on the chunk size and ``N_E``, not on the number of states ``M``.

With ``workers = W > 1`` the chunks are computed by ``W`` processes
(:class:`concurrent.futures.ProcessPoolExecutor`). Every state's numbers depend only on that
state (the kernel loops over states; the reference refines each state's intervals on its own),
so the results are bit-identical for any chunk size and any number of workers.

No printing and no click here: progress is reported through a callback. The options and the
input tally live in :mod:`~tetherdrag_cli.studies.batch_inputs` (importable from here too).
"""

from __future__ import annotations

import errno
import functools
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import BrokenExecutor, Executor, Future, ThreadPoolExecutor
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .. import __version__
from ..errors import InputError, ResourceLimitError, TetherDragError, printable
from ..io.case import Case
from ..io.hdf5_codec import use_compiled_shuffle
from ..io.hdf5io import (
    DEFAULT_COMPRESSION,
    AtomicWriter,
    DatasetSpec,
    StateReader,
    state_arrays,
    state_specs,
)
from ..io.synthetic import CrosswindOrbit, orbit_states, sample_times
from ..physics.environment import Environment
from ..physics.finite import require_finite
from ..physics.models import (
    QUANTITIES,
    NodeForces,
    node_forces,
    normalised_errors,
)
from ..physics.plausibility import find_unrepresentable
from ..physics.quadrature import evaluations
from ..physics.reference import reference_load
from ..physics.segment import SegmentStates
from ..physics.split import FRAME_RULES, FRAME_TOLERANCE
from ..system.files import same_file
from .batch_inputs import DEFAULT_CHUNK_SIZE, BatchOptions, InputTally, template_diameter
from .batch_inputs import options_for as options_for
from .worker_pool import end_workers, require_workers

if TYPE_CHECKING:  # imported where used: only --workers > 1 needs processes (6 ms of start)
    from concurrent.futures import ProcessPoolExecutor

#: States per call of the reference quadrature (its temporaries grow with the states and their
#: intervals; this size was the fastest measured, see docs/performance.md).
REFERENCE_STATES_PER_CALL = 512
#: Units and descriptions of the result datasets.
UNITS = {"total": "N", "moment": "N m", "upper": "N", "lower": "N"}
DESCRIPTIONS = {
    "total": "total drag D on the segment, earth frame",
    "moment": "moment tau of the drag about the segment midpoint (physical sign), earth frame",
    "upper": "equivalent force F_u at the upper node, earth frame",
    "lower": "equivalent force F_l at the lower node, earth frame",
}
ERROR_DESCRIPTIONS = {
    "total": "|D - D_ref| / |D_ref|",
    "upper": "|F_u - F_u,ref| / |D_ref|",
    "lower": "|F_l - F_l,ref| / |D_ref|",
    "moment": "|tau - tau_ref| / (|D_ref| L)",
}

ProgressCallback = Callable[[int, int], None]
StopCallback = Callable[[], bool]
#: How often [s] the driver looks at its stop callback while it waits for a chunk.
POLL_SECONDS = 0.05
#: Chunks the tally thread may lag behind the reading (each holds its chunk's states).
TALLY_AHEAD = 2
#: How often [s] a worker process checks that its parent is still alive.
PARENT_POLL_SECONDS = 0.25


class BatchInterrupted(Exception):
    """The run was asked to stop (``stop()`` returned True); nothing was written."""


class WorkerDied(TetherDragError):
    """A worker process ended without returning its chunk (killed, or out of memory)."""


def _never() -> bool:
    return False


@dataclass(frozen=True)
class BatchSummary:
    """What a finished batch did.

    Parameters
    ----------
    path : Path
        The result file.
    n_states : int
        ``M``.
    seconds : float
        Wall time of the run [s].
    kernel : str
        ``"numba"`` (the fused loop) or ``"numpy"`` (the generic path).
    not_converged : int or None
        States whose reference missed its tolerance; ``None`` without reference.
    worst_estimate : float or None
        Largest error estimate of the reference [-]; ``None`` without reference.
    warnings : tuple of str
        Implausible states and Reynolds numbers outside the correlation's range, aggregated
        over the file (:class:`InputTally`); they change no number.
    """

    path: Path
    n_states: int
    seconds: float
    kernel: str
    not_converged: int | None
    worst_estimate: float | None
    warnings: tuple[str, ...] = ()


def result_paths(options: BatchOptions) -> list[str]:
    """The dataset paths a result file of ``options`` holds, in a fixed order."""
    paths = [f"results/{m}/{q}" for m in options.models for q in UNITS]
    if options.reference:
        paths += [f"results/reference/{q}" for q in UNITS]
        paths += ["results/reference/error_estimate", "results/reference/converged"]
        paths += ["results/reference/n_intervals"]
        paths += [f"results/{m}/error/{q}" for m in options.models for q in QUANTITIES]
    return paths


class ChunkResults(dict[str, NDArray[Any]]):
    """A chunk's results, dataset path -> array (:func:`compute_chunk`); ``models_finite`` is
    True when the compiled loop counted no non-finite value among the models' results as it
    wrote them (then only the reference's are checked again)."""

    models_finite: bool = False


def _forces_of(chunk: dict[str, NDArray[Any]]) -> dict[str, NDArray[Any]]:
    """The forces and moments of a chunk's results (not the normalised errors) that still need
    the finite check, by dataset path."""
    checked = getattr(chunk, "models_finite", False)
    return {
        path: a
        for path, a in chunk.items()
        if path.rsplit("/", 1)[-1] in UNITS
        and "/error/" not in path
        and not (checked and not path.startswith("results/reference/"))
    }


def compute_chunk(
    states: SegmentStates,
    environment: Environment,
    options: BatchOptions,
    should_stop: StopCallback = _never,
) -> dict[str, NDArray[Any]]:
    """The results of ``M`` states: dataset path -> array with ``M`` rows (see :func:`result_paths`).

    Pure: the same states give bit-identical arrays whatever else is computed with them.
    ``should_stop`` is asked between runs of the reference; when it returns True the
    computation ends with :class:`BatchInterrupted`.
    """
    from ..physics.fast import model_forces, state_rows

    # A state beyond what a double holds (a speed of 1e160 m/s squared) gives inf or NaN: no
    # numpy warnings, the result check of run_batch names the row instead.
    status: list[int] = []
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        forces = model_forces(
            states,
            environment,
            options.n_elements,
            options.epsilon,
            options.rule,
            options.models,
            options.quadrature,  # by name: a state-dependent rule is built per run, not (M, N) at once
            status,
        )
    out = ChunkResults()
    for name, f in forces.items():
        for q in UNITS:
            out[f"results/{name}/{q}"] = f.get(q)
    out.models_finite = bool(status) and status[0] == 0  # counted by the compiled loop
    if not options.reference:
        return out
    m = len(states)
    ref = {q: np.empty((m, 3)) for q in UNITS}
    estimate = np.empty(m)
    converged = np.empty(m, dtype=bool)
    intervals = np.empty(m, dtype=np.int32)
    for start in range(0, m, REFERENCE_STATES_PER_CALL):
        if should_stop():
            raise BatchInterrupted()
        part = state_rows(states, start, start + REFERENCE_STATES_PER_CALL)
        stop = start + len(part)
        result = reference_load(part, environment, rtol=options.rtol)
        part_forces = node_forces(result.load, part, options.rule)
        for q in UNITS:
            ref[q][start:stop] = part_forces.get(q)
        estimate[start:stop] = result.error_estimate
        converged[start:stop] = result.converged
        intervals[start:stop] = result.n_intervals
    for q in UNITS:
        out[f"results/reference/{q}"] = ref[q]
    out["results/reference/error_estimate"] = estimate
    out["results/reference/converged"] = converged
    out["results/reference/n_intervals"] = intervals
    reference_forces = NodeForces(ref["total"], ref["moment"], ref["upper"], ref["lower"])
    length = states.length
    for name, f in forces.items():
        errors = normalised_errors(f, reference_forces, length)
        for q in QUANTITIES:
            out[f"results/{name}/error/{q}"] = errors[q]
    return out


def _specs(options: BatchOptions) -> tuple[list[DatasetSpec], dict[str, dict[str, Any]]]:
    specs: list[DatasetSpec] = []
    groups: dict[str, dict[str, Any]] = {}
    for name in options.models:
        n = options.n_elements if name == "multi" else 1
        rule = "half" if name == "split" else options.rule
        groups[f"results/{name}"] = {"n_elements": n, "rule": rule}
        if name == "multi":
            groups[f"results/{name}"]["quadrature"] = options.quadrature
            groups[f"results/{name}"]["evaluations"] = evaluations(options.quadrature, n)
    if options.reference:
        groups["results/reference"] = {
            "rule": options.rule,
            "tolerance": options.rtol,
            "description": "the continuous drag integral with exact norms (adaptive Gauss-Kronrod), "
            "node forces by the same split rule as 'single' and 'multi'",
        }
    for path in result_paths(options):
        parts = path.split("/")
        q = parts[-1]
        if len(parts) == 4:  # results/<model>/error/<q>
            attrs = {"unit": "-", "description": ERROR_DESCRIPTIONS[q] + " (NaN where |D_ref| = 0)"}
            specs.append(DatasetSpec(path, (), "f8", attrs))
        elif q == "error_estimate":
            attrs = {"unit": "-", "description": "error estimate of D_ref plus that of M1_ref, over |D_ref|"}
            specs.append(DatasetSpec(path, (), "f8", attrs))
        elif q == "converged":
            specs.append(DatasetSpec(path, (), "bool", {"description": "error estimate <= tolerance"}))
        elif q == "n_intervals":
            specs.append(DatasetSpec(path, (), "i4", {"description": "quadrature intervals used"}))
        else:
            specs.append(DatasetSpec(path, (3,), "f8", {"unit": UNITS[q], "description": DESCRIPTIONS[q]}))
    return specs, groups


def _file_attrs(
    case: Case,
    states_path: str,
    options: BatchOptions,
    n_states: int,
    diameter_source: str,
    command_line: str,
) -> dict[str, Any]:
    template = Path(case.path)
    try:
        text = template.read_text(encoding="utf-8")
    except OSError:  # pragma: no cover - it was just read by load_case
        text = ""
    return {
        "tool": "tetherdrag",
        "version": __version__,
        "command_line": command_line,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "states_file": printable(str(states_path)),  # a file name may not be UTF-8: its escapes
        "n_states": n_states,
        "template_path": printable(case.path),
        "template": text,
        "n_elements": options.n_elements,
        "quadrature": options.quadrature,
        "rule": options.rule,
        "epsilon": options.epsilon,
        "models": list(options.models),
        "reference": options.reference,
        "reference_tolerance": options.rtol if options.reference else np.nan,
        "diameter_source": diameter_source,
        "chunk_size": options.chunk_size,
        "workers": options.workers,
    }


# ---- worker processes --------------------------------------------------------------------

_WORKER: dict[str, Any] = {}


def _watch_parent(parent: int) -> None:
    """End this worker as soon as its parent is gone (killed with SIGKILL, say): the worker
    would otherwise compute on, holding the caller's terminal and pipes."""
    while True:
        time.sleep(PARENT_POLL_SECONDS)
        if os.getppid() != parent:
            os._exit(1)


def _init_worker(environment: Environment, options: BatchOptions, parent: int) -> None:
    # Ctrl-C (and a closed terminal's SIGHUP) go to the whole process group: the parent
    # handles them, removes its temporary file and ends the workers. A worker ignores Ctrl-C
    # and ends at once on SIGTERM or SIGHUP (not through the parent's handlers it inherited).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for name in ("SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.SIG_DFL)
    if sys.platform.startswith("linux"):  # the kernel sends SIGTERM when the parent dies
        try:
            import ctypes

            ctypes.CDLL(None).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover - no prctl: the watcher suffices
            pass
    if hasattr(signal, "SIGXCPU"):  # the CPU time limit (ulimit -t), inherited: the parent says it
        signal.signal(signal.SIGXCPU, functools.partial(_worker_cpu_limit, parent))
    if os.getppid() != parent:  # the parent died before the hook was set
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    _WORKER["environment"] = environment
    _WORKER["options"] = options
    from ..physics.fast import warm_up

    warm_up(environment)


def _worker_cpu_limit(parent: int, signum: int, frame: Any) -> None:
    """A worker at its CPU time limit (each process has its own, inherited: ``ulimit -t``) passes
    the signal to its parent, which handles it as its own (one line, exit code 152, nothing
    written), and ends at once."""
    try:
        os.kill(parent, signum)
    finally:
        os._exit(128 + signum)


def _worker_chunk(states: SegmentStates) -> dict[str, NDArray[Any]]:
    return compute_chunk(states, _WORKER["environment"], _WORKER["options"])


#: File descriptors of a pool of worker processes (``ProcessPoolExecutor``'s two queues and
#: its wake-up pipe), of each worker (two pipes), and those the run opens beside them (the state
#: file, the result file, a worker's kernel cache), measured on Linux with Python 3.11.
POOL_FILES, FILES_PER_WORKER, RUN_FILES = 6, 2, 4


def _require_open_files(workers: int) -> None:
    """Refuse, before any work, a number of workers that the open-file limit (``ulimit -n``)
    cannot hold (:data:`POOL_FILES`...): one line naming the limit and the workers that fit,
    instead of a worker that dies or a result file that cannot be created half-way.

    Where the limit or the open descriptors are unknown (not Linux), nothing is checked.
    """
    import resource

    soft = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
    if soft == resource.RLIM_INFINITY:
        return
    try:  # the descriptors below the limit (a new one takes the lowest free number)
        used = sum(1 for name in os.listdir("/proc/self/fd") if int(name) < soft) - 1  # listdir's own
    except OSError as exc:
        if exc.errno not in (errno.EMFILE, errno.ENFILE):
            return
        used = soft
    needed = used + POOL_FILES + FILES_PER_WORKER * workers + RUN_FILES
    if needed > soft:
        fit = (soft - used - POOL_FILES - RUN_FILES) // FILES_PER_WORKER
        instead = f"--workers {fit}" if fit >= 2 else "--workers 1 (no worker processes)"
        raise ResourceLimitError(
            f"too many open files: {workers} worker processes need about {needed} open files and the "
            f"open-file limit (ulimit -n) is {soft}; raise it or use {instead}"
        )


def _pool(environment: Environment, options: BatchOptions) -> ProcessPoolExecutor:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from ..physics.fast import kernel_name
    from ..system.compiled import say_untested_versions

    _require_open_files(options.workers)

    # fork: workers start with this process's imports (numpy, h5py); spawn elsewhere.
    method = "fork" if sys.platform.startswith("linux") else "spawn"
    if method == "fork" and kernel_name(environment) == "numba":
        say_untested_versions()  # here, once: the forked workers know it is said
    return ProcessPoolExecutor(
        max_workers=options.workers,
        mp_context=multiprocessing.get_context(method),
        initializer=_init_worker,
        initargs=(environment, options, os.getpid()),
    )


def _chunks(
    reader: StateReader, size: int, rule: str, environment: Environment
) -> Iterator[tuple[int, SegmentStates]]:
    for start in range(0, reader.n_states, size):
        chunk = reader.read(start, min(start + size, reader.n_states))
        found = find_unrepresentable(chunk.states, environment)
        if found is not None:  # refused before any overflow inside the models
            name = STATE_DATASETS[found.quantity]
            raise InputError(reader.path, f"/states/{name} row {chunk.start + found.state}", found.describe())
        if rule in FRAME_RULES:
            _check_note_frame(reader.path, chunk.start, chunk.states, rule)
        yield chunk.start, chunk.states


#: The dataset of the state file holding each quantity of ``plausibility.find_unrepresentable``.
STATE_DATASETS = {
    "upper position": "q_upper",
    "lower position": "q_lower",
    "upper velocity": "dq_upper",
    "lower velocity": "dq_lower",
    "diameter": "diameter",
}


def _check_note_frame(path: str, start: int, states: SegmentStates, rule: str = "document") -> None:
    """The rules of ``FRAME_RULES`` need a tether frame, undefined for a tether parallel to y:
    name the first such row of the file (the criterion of ``split.note_frame``)."""
    axis = states.axis
    ez = -axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    norm = np.linalg.norm(np.cross(ez, np.array([0.0, 1.0, 0.0])), axis=-1)
    bad = np.flatnonzero(norm < FRAME_TOLERANCE)
    if bad.size:
        raise InputError(
            path,
            f"/states/q_upper row {start + int(bad[0])}",
            f"the tether is parallel to y, where the frame of the split rule '{rule}' is "
            "undefined; choose another split rule (--rule)",
        )


def run_batch(
    states_path: str | Path,
    case: Case,
    out_path: str | Path,
    options: BatchOptions,
    command_line: str = "",
    progress: ProgressCallback | None = None,
    stop: StopCallback | None = None,
) -> BatchSummary:
    """Evaluate the models (and the reference) on every state of a file and write the results.

    Parameters
    ----------
    states_path : str or Path
        The state file (layout in ``docs/hdf5-format.md``).
    case : Case
        The template: wind, air, drag; its ``[segment] diameter``, if any, is used when the
        state file has no ``/states/diameter`` (its positions and velocities are not used).
    out_path : str or Path
        The result file; written under a temporary name and renamed when complete, so it
        appears only if the run succeeds (an existing file is replaced only then).
    options : BatchOptions
        What to compute and how.
    command_line : str
        Recorded in the result file.
    progress : callable, optional
        Called as ``progress(states_done, n_states)`` after each chunk is written.
    stop : callable, optional
        Asked every :data:`POLL_SECONDS` while the run waits, and between chunks; when it
        returns True the run ends with :class:`BatchInterrupted` (workers terminated, the
        temporary file removed) within about that time plus one run of the reference.

    Returns
    -------
    BatchSummary

    Raises
    ------
    BatchInterrupted
        ``stop()`` returned True.
    WorkerDied
        A worker process ended without returning its chunk.
    NoSpaceError
        The disk filled up (an ``InputError``: one line, exit 2).
    InputError
        A bad state file (naming the dataset and the first bad row), a missing diameter, an
        output that would overwrite the input, or an output directory that cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from tetherdrag_cli.io.case import load_case
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> states = write_example(folder / "s.h5", 1000)
    >>> case = load_case("cases/crosswind-main-tether.toml")
    >>> summary = run_batch(states, case, folder / "r.h5", options_for(case))
    >>> summary.n_states
    1000
    """
    began = time.perf_counter()
    stop = stop or _never
    if same_file(states_path, out_path):
        raise InputError(str(out_path), "", "the output file would overwrite the state file")
    computation = _Computation(case.environment, options, stop)
    finished = False
    try:
        computation.check()
        m, kernel, sink = _stream(states_path, case, out_path, options, command_line, progress, computation)
        finished = True
    except BrokenExecutor as exc:
        computation.check()  # a worker at the CPU time limit signalled this process before it ended
        raise _worker_died(exc, out_path) from None
    finally:
        computation.close(finished)
    return BatchSummary(
        Path(out_path),
        m,
        time.perf_counter() - began,
        kernel,
        sink.not_converged if options.reference else None,
        sink.worst if options.reference else None,
        tuple(computation.tally.warnings()),
    )


def _stream(
    states_path: str | Path,
    case: Case,
    out_path: str | Path,
    options: BatchOptions,
    command_line: str,
    progress: ProgressCallback | None,
    computation: _Computation,
) -> tuple[int, str, _ResultSink]:
    """The state file read chunk by chunk, computed and written in order to the result file,
    committed: the number of states, the kernel's name and the sink's counts."""
    from ..physics.fast import compiled_loop, kernel_name

    with StateReader(states_path, template_diameter(case)) as reader:
        m = reader.n_states
        specs, groups = _specs(options)
        source = "states" if reader.has_diameter else "template"
        attrs = _file_attrs(case, str(states_path), options, m, source, command_line)
        kernel = kernel_name(case.environment)
        if kernel == "numba" and compiled_loop() is None:  # numba cannot compile it (said)
            kernel = "numpy"
        attrs["kernel"] = kernel
        with AtomicWriter(out_path, m, specs, attrs, groups, options.compression) as writer:
            sink = _ResultSink(writer, str(states_path), options, m, progress)
            if progress is not None:
                progress(0, m)
            computation.run(reader, sink)
            computation.check()
            sink.commit()
    return m, kernel, sink


class _Computation:
    """The computing side of :func:`run_batch`: chunks submitted to a pool, their results taken
    in order, the inputs tallied beside.

    One worker: a thread computes chunks while this one reads and writes (the compiled loop
    releases the GIL); it first imports numba and loads the compiled loop, while this thread
    opens and reads the input. More: processes, which do the same in parallel. Either way
    at most 2 W chunks are in flight, written in order.
    """

    def __init__(self, environment: Environment, options: BatchOptions, stop: StopCallback) -> None:
        from ..physics.fast import warm_up

        self.options = options
        self.environment = environment
        self.stop = stop
        self.pool: Executor
        self.task: Callable[[SegmentStates], dict[str, NDArray[Any]]]
        if options.workers == 1:
            self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="tetherdrag-compute")
            self.pool.submit(warm_up, environment)
            self.pool.submit(use_compiled_shuffle)
            self.task = functools.partial(
                compute_chunk, environment=environment, options=options, should_stop=stop
            )
        else:
            self.pool = _pool(environment, options)
            self.task = _worker_chunk
            # No thread may import anything while workers are forked (a child would inherit a
            # held import lock): this process shuffles with numpy then.
        self.tally = InputTally(environment, options)
        # One worker: the tally runs in a thread of its own, chunk after chunk in order (numpy's
        # reductions release the GIL), at most TALLY_AHEAD chunks behind the reading. With worker
        # processes it stays in this thread: no other thread may run while workers are forked.
        self.tallier = (
            ThreadPoolExecutor(1, thread_name_prefix="tetherdrag-tally") if options.workers == 1 else None
        )

    def check(self) -> None:
        """End the run with :class:`BatchInterrupted` when ``stop()`` says so."""
        if self.stop():
            raise BatchInterrupted()

    def result(self, future: Future[dict[str, NDArray[Any]]]) -> dict[str, NDArray[Any]]:
        """A chunk's results, asking ``stop()`` every :data:`POLL_SECONDS` while waiting, and
        whether every worker process is alive (:func:`.worker_pool.require_workers`)."""
        while True:
            try:
                return future.result(timeout=POLL_SECONDS)
            except TimeoutError:
                self.check()
                require_workers(self.pool)

    def run(self, reader: StateReader, sink: _ResultSink) -> None:
        """Every chunk of ``reader`` computed and stored in order; the inputs tallied."""
        options = self.options
        tallies: deque[Future[None]] = deque()
        pending: deque[tuple[int, Future[dict[str, NDArray[Any]]]]] = deque()
        for start, states in _chunks(reader, options.chunk_size, options.rule, self.environment):
            self.check()
            pending.append((start, self.pool.submit(self.task, states)))
            if self.tallier is None:
                self.tally.add(states)  # while the pool computes
            else:
                tallies.append(self.tallier.submit(self.tally.add, states))
                while len(tallies) > TALLY_AHEAD:
                    tallies.popleft().result()
            while len(pending) >= 2 * options.workers:
                first, future = pending.popleft()
                sink.store(first, self.result(future))
        while pending:
            first, future = pending.popleft()
            sink.store(first, self.result(future))
        while tallies:
            tallies.popleft().result()

    def close(self, finished: bool) -> None:
        """Shut the pools down: wait for them after a finished run, else end them at once."""
        if self.tallier is not None:
            self.tallier.shutdown(wait=finished, cancel_futures=not finished)
        if finished:
            self.pool.shutdown(wait=True)
        elif self.options.workers == 1:  # the thread ends after its current run (it asks stop())
            self.pool.shutdown(wait=False, cancel_futures=True)
        else:
            end_workers(self.pool)


class _ResultSink:
    """The writing side of :func:`run_batch`: each chunk's results checked, written in order and
    counted (the reference's misses and worst estimate), with the progress reported."""

    def __init__(
        self,
        writer: AtomicWriter,
        states_path: str,
        options: BatchOptions,
        n_states: int,
        progress: ProgressCallback | None,
    ) -> None:
        self.writer, self.states_path, self.options = writer, states_path, options
        self.n_states, self.progress = n_states, progress
        self.not_converged = 0
        self.worst = 0.0

    def store(self, start: int, chunk: dict[str, NDArray[Any]]) -> None:
        """Write the results of the rows from ``start``."""
        # No result leaves non-finite: the first bad row is an error naming it (the
        # errors may be NaN where |D_ref| = 0, documented, and are not checked).
        require_finite(self.states_path, _forces_of(chunk), row_offset=start, unit="row")
        self.writer.write(start, chunk)
        if self.options.reference:
            self.not_converged += int(np.count_nonzero(~chunk["results/reference/converged"]))
            self.worst = max(self.worst, float(np.max(chunk["results/reference/error_estimate"])))
        if self.progress is not None:
            rows = len(chunk[f"results/{self.options.models[0]}/total"])
            self.progress(start + rows, self.n_states)

    def commit(self) -> None:
        """Record the reference's counts (with ``--reference``) and commit the result file."""
        if self.options.reference:
            self.writer.set_attrs(
                {"reference_not_converged": self.not_converged, "reference_worst_estimate": self.worst}
            )
        self.writer.commit()


def _worker_died(exc: BrokenExecutor, out_path: str | Path) -> WorkerDied:
    """The error of a broken process pool (any other broken executor is raised again)."""
    from concurrent.futures.process import BrokenProcessPool

    if not isinstance(exc, BrokenProcessPool):  # pragma: no cover - the thread pool has no initializer
        raise exc
    return WorkerDied(
        f"a worker process ended without returning its chunk (killed, or out of memory); "
        f"nothing written to {out_path}"
    )


def write_example(
    out_path: str | Path,
    n_states: int,
    orbit: CrosswindOrbit | None = None,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    compression: str = DEFAULT_COMPRESSION,
    command_line: str = "",
    stop: StopCallback | None = None,
) -> Path:
    """Write a synthetic state file: ``n_states`` instants of a crosswind orbit (:mod:`.synthetic`).

    The file has ``/states/*`` (with ``/states/diameter``) and ``/time`` (M,) [s], written in
    chunks (memory independent of ``n_states``) to a temporary name renamed at the end.
    ``stop`` as in :func:`run_batch`.
    """
    stop = stop or _never
    if n_states < 1:
        raise ValueError(f"n_states must be >= 1, got {n_states}")
    orbit = orbit or CrosswindOrbit()
    specs = state_specs()
    specs.append(DatasetSpec("time", (), "f8", {"unit": "s", "description": "instant of each state"}))
    attrs: dict[str, Any] = {
        "tool": "tetherdrag",
        "version": __version__,
        "command_line": command_line,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "description": "synthetic batch: main tether of a pumping kite flying crosswind loops while "
        "reeling out (tetherdrag_cli.io.synthetic); lower node at the ground station, upper at the kite",
        **orbit.as_attributes(),
    }
    with AtomicWriter(out_path, n_states, specs, attrs, compression=compression) as writer:
        for start in range(0, n_states, chunk_size):
            if stop():
                raise BatchInterrupted()
            end = min(start + chunk_size, n_states)
            t = sample_times(orbit, n_states, start, end)
            arrays: dict[str, NDArray[Any]] = dict(state_arrays(orbit_states(orbit, t)))
            arrays["time"] = t
            writer.write(start, arrays)
        if stop():
            raise BatchInterrupted()
        writer.commit()
    return Path(out_path)
