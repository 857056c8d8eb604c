"""``tetherdrag batch``: the models (and the reference) over millions of states in an HDF5 file."""

from __future__ import annotations

import functools
import os
import shlex
import signal
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

import click

from ..errors import printable
from ..system.files import STOP_SIGNALS, create_directories, handlers_installed, remove_directories
from .options import (
    INPUT_FILE,
    InputFailure,
    SuggestingChoice,
    case_inputs,
    elements_option,
    exit_if_strict,
    handle_input_errors,
    print_warnings,
    quadrature_option,
    reference_tolerance_option,
    rule_option,
    strict_option,
)

#: Model names, repeated here so that ``--help`` needs no numpy (a test checks they agree).
MODEL_CHOICES = ("split", "single", "multi")
COMPRESSION_CHOICES = ("gzip", "lzf", "none")


def _parse_models(ctx: click.Context, param: click.Parameter, value: str) -> tuple[str, ...]:
    from ..errors import did_you_mean

    names = tuple(v.strip() for v in value.split(",") if v.strip())
    if not names:
        raise click.BadParameter("name at least one of split, single, multi")
    for name in names:
        if name not in MODEL_CHOICES:
            raise click.BadParameter(
                f"unknown model {name!r}; expected a comma-separated subset of split,single,multi"
                + did_you_mean(name, MODEL_CHOICES)
            )
    if len(set(names)) != len(names):
        raise click.BadParameter(f"a model is repeated in {value!r}")
    return names


class _Interrupts:
    """SIGINT, SIGTERM and SIGHUP set a flag instead of raising wherever Python happens to be
    (a KeyboardInterrupt raised inside numpy or h5py is often swallowed, "Exception ignored");
    the batch looks at the flag every 50 ms and stops. SIGXFSZ (a file-size limit) is ignored so
    that a write beyond the limit fails with an error, reported as a full disk, instead of
    killing the process."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def stop(self) -> bool:
        return self.signal is not None

    @contextmanager
    def installed(self) -> Iterator[_Interrupts]:
        def handler(signum: int, frame: Any) -> None:
            if self.signal is None:
                self.signal = signum

        handlers: dict[int, Any] = dict.fromkeys(STOP_SIGNALS, handler)
        if hasattr(signal, "SIGXFSZ"):
            handlers[signal.SIGXFSZ] = signal.SIG_IGN
        with handlers_installed(handlers):  # in the main thread only
            yield self

    def exit(self, target: str) -> None:
        """Say that nothing was written and exit with 128 + the signal's number, at once: the
        temporary file is already removed, and a compute thread still finishing its run of
        the reference (or loading numba) is not waited for. SIGXCPU (the CPU time limit,
        handled as SIGTERM: ``interrupts.cpu_limit_reached``) is said as such."""
        from .interrupts import interrupted_message

        _remove_made_directories()
        with suppress(Exception):  # a stream that cannot be written changes nothing here
            sys.stderr.write(interrupted_message([target], self.signal) + "\n")
            sys.stderr.flush()
            sys.stdout.flush()
        os._exit(128 + (self.signal or signal.SIGINT))


def _no_space(exc: Exception) -> None:
    """One line, exit 2, and no exit handlers: HDF5 would flush the abandoned file again."""
    _remove_made_directories()
    sys.stderr.write(printable(f"Error: {exc}") + "\n")
    sys.stderr.flush()
    os._exit(2)


def _require_regular(path: str) -> None:
    """A FIFO or a device as the state file would block or never end: refuse it in one line
    (a missing file, a directory or a dangling link are the reader's to report)."""
    import stat

    try:
        mode = os.stat(path).st_mode
    except OSError:
        return
    if not stat.S_ISREG(mode) and not stat.S_ISDIR(mode):
        raise InputFailure(f"{path}: not a regular file (a FIFO, socket or device); give an HDF5 state file")


#: The directories made for this run's output, removed again (those still empty) when it fails,
#: also on the way out through ``os._exit`` (a full disk, an interrupt).
_MADE_FOR_OUTPUT: list[Path] = []


def _remove_made_directories() -> None:
    remove_directories(_MADE_FOR_OUTPUT)
    _MADE_FOR_OUTPUT.clear()


@contextmanager
def _output_directories(target: Path) -> Iterator[None]:
    """Create the missing parent directories of an output, as every command does
    (docs/outputs.md; the HDF5 writer itself requires the directory to exist), for the block;
    a failure in the block removes them again."""
    from ..io.outputs import OutputError

    try:
        _MADE_FOR_OUTPUT.extend(create_directories(target.parent))
    except OSError as exc:
        raise OutputError(
            str(target), "", f"cannot create the directory of {target} ({exc.strerror})"
        ) from None
    try:
        yield
    except BaseException:
        _remove_made_directories()
        raise
    _MADE_FOR_OUTPUT.clear()


def _progress_bar(console: Any) -> Any:
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        ProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.text import Text

    class RateColumn(ProgressColumn):
        def render(self, task: Any) -> Text:
            speed = task.finished_speed or task.speed
            return Text("" if speed is None else f"{speed:,.0f} states/s")

    # No refresh thread (auto_refresh=False): the bar is redrawn after each chunk, and worker
    # processes are forked from a single-threaded process.
    return Progress(
        TextColumn("batch"),
        BarColumn(),
        MofNCompleteColumn(),
        RateColumn(),
        TextColumn("elapsed"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console,
        auto_refresh=False,
        transient=False,
    )


@click.command()
@click.argument("states", required=False, type=INPUT_FILE)
@click.option(
    "--case",
    "template",
    type=INPUT_FILE,
    help="TOML template: wind, air, drag, [models]; its [segment] may be omitted.",
)
@click.option("--out", metavar="FILE", type=click.Path(), help="Result file to write (HDF5).")
@elements_option("N_E of 'multi', overriding the template's [models] elements.")
@rule_option("Split rule of 'single' and 'multi', overriding [models] rule.")
@quadrature_option(
    "Quadrature rule of 'multi', overriding [models] quadrature (-q is --quiet here).", short=False
)
@click.option(
    "--reference/--no-reference",
    default=False,
    show_default=True,
    help="Also compute the reference (the continuous integral) and each model's errors; "
    "about 100 times slower than the models.",
)
@reference_tolerance_option()
@click.option(
    "--models",
    default="split,single,multi",
    show_default=True,
    callback=_parse_models,
    help="Comma-separated models to evaluate.",
)
@click.option(
    "--chunk-size",
    type=click.IntRange(1, 10_000_000),
    default=32768,
    show_default=True,
    help="States read, computed and written at a time (peak memory grows with it, not with M).",
)
@click.option(
    "--workers",
    "-j",
    type=click.IntRange(1, 256),
    default=1,
    show_default=True,
    help="Processes computing chunks; results are identical for any number.",
)
@click.option(
    "--compression",
    type=SuggestingChoice(COMPRESSION_CHOICES),
    default="gzip",
    show_default=True,
    help="Compression of the datasets written: gzip (shuffle + deflate, read by every HDF5 "
    "reader; compressed in parallel threads), lzf (needs h5py, PyTables or the LZF plugin to "
    "read), none (about 1.7 times the bytes of gzip on the example orbit).",
)
@click.option("--quiet", "-q", is_flag=True, help="No progress bar and no summary line.")
@click.option(
    "--example",
    metavar="FILE",
    type=click.Path(),
    default=None,
    help="Instead: write a synthetic state file (a crosswind orbit sampled in time) to this path.",
)
@click.option(
    "--states",
    "n_states",
    type=click.IntRange(1, 1_000_000_000),
    default=100_000,
    show_default=True,
    help="Number of states of --example.",
)
@strict_option()
@handle_input_errors
def batch(
    states: str | None,
    template: str | None,
    out: str | None,
    elements: int | None,
    rule: str | None,
    quadrature: tuple[str, ...] | None,
    reference: bool,
    reference_tolerance: float,
    models: tuple[str, ...],
    chunk_size: int,
    workers: int,
    compression: str,
    quiet: bool,
    example: str | None,
    n_states: int,
    strict: bool,
) -> None:
    """Evaluate the models on every state of an HDF5 file STATES and write RESULTS.

    STATES holds /states/{q_upper,q_lower,dq_upper,dq_lower} (M, 3) float64 and optionally
    /states/diameter (M,); everything else comes from the TOML template given with --case.
    Without /states/diameter, the template's [segment] diameter is used for every state (its
    positions and velocities are not). The results, /results/<model>/{total,moment,upper,lower}
    (and with --reference, /results/reference/... and /results/<model>/error/...), are written
    to a temporary file renamed to --out at the end: a failed or interrupted run leaves nothing
    under that name. The layouts are in docs/hdf5-format.md. Bad input (a missing dataset, a
    wrong shape or dtype, the first non-finite value, zero-length segment or non-positive
    diameter, by row) is one line on stderr, exit code 2.

    \b
    Example:
      tetherdrag batch --example states.h5 --states 1000000
      tetherdrag batch states.h5 --case cases/crosswind-main-tether.toml --out results.h5
      tetherdrag batch states.h5 --case cases/crosswind-main-tether.toml --out results.h5 \\
          --models multi --elements 20 --reference --workers 2
    """
    from .console import lazy_console

    command_line = printable(shlex.join(["tetherdrag", *sys.argv[1:]]))  # file names: any bytes
    err = lazy_console(stderr=True)
    if example is not None:
        if states is not None or template is not None or out is not None:
            raise click.UsageError("--example writes a state file; give it without STATES, --case or --out")
        _example(example, n_states, compression, command_line, quiet, err)
        return
    missing = [name for name, v in (("STATES", states), ("--case", template), ("--out", out)) if v is None]
    if missing:
        raise click.UsageError(f"missing {', '.join(missing)} (or use --example OUT.h5 --states M)")
    assert states is not None and template is not None and out is not None
    # The options of the run, but for the template's own values (read once it is checked).
    overrides = {
        "elements": elements,
        "rule": rule,
        "quadrature": quadrature[0] if quadrature else None,
        "models": models,
        "reference": reference,
        "rtol": reference_tolerance,
        "chunk_size": chunk_size,
        "workers": workers,
        "compression": compression,
    }
    with _Interrupts().installed() as interrupts:
        _run(states, template, out, overrides, quiet, command_line, err, interrupts, strict)


def _example(
    example: str, n_states: int, compression: str, command_line: str, quiet: bool, err: Callable[[], Any]
) -> None:
    """``batch --example FILE``: a synthetic state file of ``n_states`` states."""
    from ..io.hdf5io import NoSpaceError
    from ..io.outputs import check_output
    from ..studies.batch import BatchInterrupted, write_example
    from .console import shown

    target = check_output(example, "--example")
    with _Interrupts().installed() as interrupts, _output_directories(target):
        try:
            write_example(
                example,
                n_states,
                compression=compression,
                command_line=command_line,
                stop=interrupts.stop,
            )
        except BatchInterrupted:
            interrupts.exit(example)
        except NoSpaceError as exc:
            _no_space(exc)
    if not quiet:
        err().print(
            f"wrote {shown(example)}: {n_states:,} states of a crosswind orbit. Try:\n"
            f"  tetherdrag batch {shown(shlex.quote(example))} --case cases/crosswind-main-tether.toml "
            "--out results.h5"
        )


def _run(
    states: str,
    template: str,
    out: str,
    overrides: dict[str, Any],
    quiet: bool,
    command_line: str,
    err: Callable[[], Any],
    interrupts: _Interrupts,
    strict: bool,
) -> None:
    """The batch itself: inputs checked, :func:`~tetherdrag_cli.studies.batch.run_batch`, summary."""
    from ..io.case import load_case_file
    from ..io.outputs import check_output, refuse_aliases
    from ..studies.batch import options_for
    from .console import say

    _require_regular(states)
    refuse_aliases([("--out", out)], [("STATES", states), ("--case", template)])
    target = check_output(out, "--out")
    case = load_case_file(template, require_segment=False)
    refuse_aliases([("--out", out)], case_inputs("--case", [case]))  # and the files it refers to
    options = options_for(case, **overrides)
    with _output_directories(target):
        summary = _compute(states, case, out, options, command_line, not quiet, err, interrupts)
    print_warnings(states, list(summary.warnings))  # implausible states, Reynolds range
    if summary.not_converged:
        err().print(
            f"warning: the reference missed its tolerance {options.rtol:g} on {summary.not_converged:,} "
            f"of {summary.n_states:,} states (worst estimate {summary.worst_estimate:.2e}); "
            "see /results/reference/converged",
            soft_wrap=True,
        )
    if not quiet:
        rate = summary.n_states / summary.seconds if summary.seconds > 0 else float("inf")
        ref = "with reference" if options.reference else "no reference"
        say(
            err(),
            f"wrote {out}: {summary.n_states:,} states, {', '.join(options.models)} "
            f"(N_E = {options.n_elements}, rule {options.rule}), {ref}, "
            f"{summary.seconds:.1f} s ({rate:,.0f} states/s, {summary.kernel} kernel)",
        )
    exit_if_strict(strict, len(summary.warnings))


def _compute(
    states: str,
    case: Any,
    out: str,
    options: Any,
    command_line: str,
    progress_bar: bool,
    err: Callable[[], Any],
    interrupts: _Interrupts,
) -> Any:
    """:func:`~tetherdrag_cli.studies.batch.run_batch` with a progress bar on a terminal; an
    interrupt, a dead worker or a full disk end the command in one line."""
    from ..io.hdf5io import NoSpaceError
    from ..studies.batch import BatchInterrupted, WorkerDied, run_batch
    from .console import stderr_is_terminal

    show = stderr_is_terminal() and progress_bar
    run = functools.partial(run_batch, states, case, out, options, command_line, stop=interrupts.stop)
    try:
        if show:
            with _progress_bar(err()) as bar:
                task = bar.add_task("batch", total=None)

                def progress(done: int, total: int) -> None:
                    bar.update(task, completed=done, total=total, refresh=True)

                return run(progress=progress)
        return run()
    except BatchInterrupted:
        interrupts.exit(out)
    except WorkerDied as exc:
        raise click.ClickException(str(exc)) from None
    except NoSpaceError as exc:
        _no_space(exc)
