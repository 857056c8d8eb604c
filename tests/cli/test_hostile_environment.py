"""Issue 26, "Environment and limits": what the process meets beside its inputs ends in one line.

A stdout that cannot be written (a full device, closed, a pipe whose reader has gone), an
address-space limit, an open-file limit with worker processes, a CPU time limit, matplotlib's
environment, the terminal's width and the stream's encoding: each is one line on stderr (none
for a closed pipe), the documented exit code (2, 3, 141, 152), no traceback and nothing
half-written. The subject is the process, so most tests run one (``run_process``) with the
limit set in the child (``preexec``).
"""

from __future__ import annotations

import errno
import importlib.util
import io
import os
import resource
from collections.abc import Callable
from pathlib import Path

import h5py
import pytest
from conftest import CASES, DRAG_CASE, ROOT, run_process, write

from tetherdrag_cli.commands.group import COMMANDS
from tetherdrag_cli.studies.batch import write_example

CASE = CASES / "crosswind-main-tether.toml"
AWEBOX = (ROOT / "tests" / "data" / "awebox-single-kite.csv", CASES / "awebox-single-kite.toml")
MiB = 1 << 20
#: The exit codes of docs/outputs.md (``cli.py``'s constants, repeated: a test holds them equal):
#: a resource limit, a pipe whose reader has gone (128 + SIGPIPE), the CPU time limit (128 + SIGXCPU).
EXIT_LIMIT, EXIT_BROKEN_PIPE, EXIT_CPU_LIMIT = 3, 141, 152


def one_line(stderr: str) -> str:
    """The one line of ``stderr`` (asserted), with no traceback."""
    assert "Traceback" not in stderr and "Exception ignored" not in stderr, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    return lines[0]


def leftovers(folder: Path) -> list[str]:
    """Temporary files left in ``folder`` (the writers' ``.NAME.XXXX.part``)."""
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".part") or p.name.startswith(".tmp"))


def limit(kind: int, soft: int, hard: int | None = None) -> Callable[[], None]:
    """A ``preexec`` setting the resource limit ``kind`` of the child."""

    def set_limit() -> None:
        resource.setrlimit(kind, (soft, soft if hard is None else hard))

    return set_limit


@pytest.fixture(scope="module")
def states_1k(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_example(tmp_path_factory.mktemp("states") / "s1k.h5", 1000)


def invocations(states: Path, folder: Path) -> dict[str, tuple[list[str], bool]]:
    """Every command of the group, as ``name: (arguments, prints on stdout)``, and the
    comparison of quadrature rules (``convergence -q A,B``, its own report)."""
    return {
        "evaluate": ([str(CASE), "--json"], True),
        "check": ([str(CASE)], True),
        "convergence": ([str(CASE), "--sweep", "1..4"], True),
        "quadrature report": ([str(CASE), "--sweep", "1..4", "-q", "midpoint,gauss", "--json"], True),
        "trajectory": ([str(AWEBOX[0]), "--case", str(AWEBOX[1])], True),
        "cd": (["--json"], True),
        "validate": ([str(CASE)], True),
        "batch": ([str(states), "--case", str(CASE), "--out", str(folder / "r.h5"), "-q"], False),
        "export": ([str(CASE), "--out", str(folder / "d.casadi")], False),
        "shape": ([str(CASES / "flexible-main-tether.toml")], True),
        "--help": ([], True),
        "--version": ([], True),
    }


def command_line(name: str, args: list[str]) -> list[str]:
    if name == "quadrature report":
        return ["convergence", *args]
    return [name, *args] if not name.startswith("--") else [name]


def test_every_command_is_among_the_invocations(tmp_path: Path) -> None:
    assert set(COMMANDS) <= set(invocations(tmp_path, tmp_path))


def test_exit_codes_are_the_documented_ones() -> None:
    import signal

    from tetherdrag_cli import cli

    assert (cli.EXIT_LIMIT, cli.EXIT_BROKEN_PIPE) == (EXIT_LIMIT, EXIT_BROKEN_PIPE)
    assert EXIT_BROKEN_PIPE == 128 + signal.SIGPIPE and EXIT_CPU_LIMIT == 128 + signal.SIGXCPU


def full_stdout() -> None:
    fd = os.open("/dev/full", os.O_WRONLY)
    os.dup2(fd, 1)
    os.close(fd)


def closed_stdout() -> None:
    os.close(1)


def reader_gone() -> None:
    """stdout a pipe whose reading end is already closed: every write is EPIPE."""
    read, write_end = os.pipe()
    os.dup2(write_end, 1)
    os.close(read)
    os.close(write_end)


@pytest.mark.parametrize("name", list(invocations(Path(), Path())))
def test_class_stdout_on_a_full_device_is_one_line(name: str, tmp_path: Path, states_1k: Path) -> None:
    """Issue 26: "stdout on `/dev/full` or closed (with and without `--json`)": a table or JSON
    that cannot be written is one line naming stdout, exit code 2, no traceback (also at the
    interpreter's exit), and the command's files are not renamed into place."""
    args, prints = invocations(states_1k, tmp_path)[name]
    if name == "export" and importlib.util.find_spec("casadi") is None:
        pytest.skip("export needs casadi")
    proc = run_process(*command_line(name, args), cwd=tmp_path, preexec=full_stdout, timeout=60)
    if prints:
        assert proc.returncode == 2, proc.stderr
        assert (
            one_line(proc.stderr)
            == "Error: stdout: cannot write (No space left on device); the output is incomplete"
        )
    else:  # writes only files: stdout is not needed
        assert proc.returncode == 0, proc.stderr
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize(
    "args",
    [
        ["evaluate", str(CASE)],
        ["evaluate", str(CASE), "--json"],
        ["cd", "--plot", "cd.png"],
        ["cd", "--json", "--plot", "cd.png"],
        ["--help"],
    ],
)
def test_class_closed_stdout_is_one_line_and_writes_nothing(args: list[str], tmp_path: Path) -> None:
    """Issue 26: "stdout on `/dev/full` or closed (with and without `--json`)": with stdout closed
    (``>&-``) the first write is one line, exit code 2, and no file is written (``cd --plot``'s
    figure is written after its table or JSON, which is flushed at once)."""
    proc = run_process(*args, cwd=tmp_path, preexec=closed_stdout, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert (
        one_line(proc.stderr) == "Error: stdout: cannot write (Bad file descriptor); the output is incomplete"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == []


@pytest.mark.parametrize("args", [["evaluate", str(CASE)], ["evaluate", str(CASE), "--json"], ["--version"]])
def test_class_stdout_pipe_closed_by_its_reader_exits_quietly_141(args: list[str], tmp_path: Path) -> None:
    """Issue 26: "stdout on `/dev/full` or closed": a pipe whose reader has gone (``| head -c1``)
    ends the command quietly, as SIGPIPE would: nothing on stderr (no "Exception ignored ...
    BrokenPipeError" at the interpreter's exit), exit code 141."""
    proc = run_process(*args, cwd=tmp_path, preexec=reader_gone, timeout=60)
    assert proc.returncode == EXIT_BROKEN_PIPE == 141
    assert proc.stderr == ""


@pytest.mark.parametrize("unbuffered", ["", "1"], ids=["buffered", "PYTHONUNBUFFERED"])
def test_class_stdout_beyond_the_file_size_limit_is_one_line(unbuffered: str, tmp_path: Path) -> None:
    """Issue 26: "stdout on `/dev/full` or closed": stdout redirected to a file under ``ulimit -f``
    was killed by SIGXFSZ without a word, and with PYTHONUNBUFFERED the rest of a short write was
    dropped and the command exited 0 with a truncated file. Now: one line, exit code 2."""
    out = tmp_path / "out.json"

    def redirected_and_limited() -> None:
        fd = os.open(out, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(fd, 1)
        os.close(fd)
        resource.setrlimit(resource.RLIMIT_FSIZE, (1024, 1024))

    env = {"PYTHONUNBUFFERED": unbuffered}
    proc = run_process("cd", "--json", cwd=tmp_path, env=env, preexec=redirected_and_limited, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert one_line(proc.stderr) == "Error: stdout: cannot write (File too large); the output is incomplete"


def test_class_stderr_that_cannot_be_written_keeps_the_exit_code(tmp_path: Path) -> None:
    """Issue 26 ("one line and the right exit code wanted"): a message that cannot be written
    to stderr (``2> /dev/full``) is lost, not turned into a traceback that cannot be written
    either: bad input is still exit code 2, a good run 0 with its output."""

    def full_stderr() -> None:
        fd = os.open("/dev/full", os.O_WRONLY)
        os.dup2(fd, 2)
        os.close(fd)

    bad = run_process("evaluate", "missing.toml", cwd=tmp_path, preexec=full_stderr, timeout=60)
    assert (bad.returncode, bad.stdout) == (2, "")
    good = run_process("evaluate", str(CASE), "--json", cwd=tmp_path, preexec=full_stderr, timeout=60)
    assert good.returncode == 0 and '"case": "crosswind-main-tether"' in good.stdout


def test_class_address_space_limit_runs_a_million_states_in_bounded_memory(tmp_path: Path) -> None:
    """Issue 26: "`ulimit -v` 400 MiB or 1 GiB on a 1e6 `batch`": under 400 MiB the batch of 1e6
    states runs (chunks; one malloc arena and small thread stacks under the limit: it was "can't
    start new thread", a traceback)."""
    states = write_example(tmp_path / "s.h5", 1_000_000)
    out = tmp_path / "r.h5"
    proc = run_process(
        "batch", states, "--case", CASE, "--out", out, "-q",
        preexec=limit(resource.RLIMIT_AS, 400 * MiB), timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    with h5py.File(out) as f:
        assert f["results/multi/total"].shape == (1_000_000, 3)
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("mib", [25, 150, 300])
def test_class_address_space_limit_too_small_is_one_line(mib: int, tmp_path: Path, states_1k: Path) -> None:
    """Issue 26: "`ulimit -v` 400 MiB or 1 GiB on a 1e6 `batch`": a limit too small for the
    libraries (numpy at 25 MiB, llvmlite at 150 MiB) or the chunks is one line, "out of memory
    (...; the address-space limit (ulimit -v) is N MiB): ...", exit code 3, nothing written;
    where it suffices, the run is complete."""
    out = tmp_path / "r.h5"
    proc = run_process(
        "batch", states_1k, "--case", CASE, "--out", out,
        cwd=tmp_path, preexec=limit(resource.RLIMIT_AS, mib * MiB), timeout=60,
    )  # fmt: skip
    if proc.returncode == 0:
        assert out.exists()
        return
    assert proc.returncode == EXIT_LIMIT, proc.stderr
    line = one_line(proc.stderr)
    assert line.startswith("Error: out of memory (") and f"(ulimit -v) is {mib} MiB" in line
    assert not out.exists() and leftovers(tmp_path) == []


def test_class_open_file_limit_with_workers_is_one_line(tmp_path: Path, states_1k: Path) -> None:
    """Issue 26: "`ulimit -n 20` with `-j 4`": the workers that the open-file limit cannot hold
    are refused before any work, in one line naming the limit and the workers that fit, exit
    code 3, nothing written (it was a traceback from the fork of a worker); one worker runs."""
    out = tmp_path / "r.h5"
    args = ("batch", states_1k, "--case", CASE, "--out", out, "--chunk-size", "100")
    proc = run_process(*args, "-j", "4", cwd=tmp_path, preexec=limit(resource.RLIMIT_NOFILE, 20), timeout=60)
    if proc.returncode == 0:  # a Python whose pool needs fewer descriptors
        assert out.exists()
    else:
        assert proc.returncode == EXIT_LIMIT, proc.stderr
        line = one_line(proc.stderr)
        assert line.startswith("Error: too many open files: 4 worker processes need about")
        assert "the open-file limit (ulimit -n) is 20; raise it or use --workers" in line
        assert not out.exists() and leftovers(tmp_path) == []
    one = run_process(*args, "-j", "1", "-q", cwd=tmp_path, preexec=limit(resource.RLIMIT_NOFILE, 20))
    assert one.returncode == 0 and one.stderr == ""


@pytest.mark.parametrize(
    "args",
    [
        ["batch", "STATES", "--case", str(CASE), "--out", "r.h5", "--reference"],
        ["batch", "STATES", "--case", str(CASE), "--out", "r.h5", "--reference", "-j", "2"],
        ["trajectory", str(AWEBOX[0]), "--case", str(AWEBOX[1]), "-n", "1000000", "--out", "r.h5"],
    ],
    ids=["batch", "batch-workers", "trajectory"],
)
def test_class_cpu_time_limit_is_one_line_exit_152(args: list[str], tmp_path: Path) -> None:
    """Issue 26: "`ulimit -t 3` on `batch --reference`": SIGXCPU killed the process (and at the
    hard limit SIGKILL, which ``ulimit -t`` sets equal, left the ``.part``). Now: "CPU time
    limit reached (ulimit -t): nothing written to r.h5", exit code 152, no ``.part``; a worker
    process at its limit says it through its parent."""
    states = write_example(tmp_path / "s.h5", 200_000)
    args = [str(states) if a == "STATES" else a for a in args]
    proc = run_process(*args, cwd=tmp_path, preexec=limit(resource.RLIMIT_CPU, 2), timeout=120)
    assert proc.returncode == EXIT_CPU_LIMIT, proc.stderr
    assert one_line(proc.stderr) == "CPU time limit reached (ulimit -t): nothing written to r.h5"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.h5"]


HOSTILE_MATPLOTLIBRC = """
backend: banana
text.usetex: True
axes.prop_cycle: cycler('color', [])
font.family: no-such-font
savefig.dpi: 1000000
lines.linewidth: not-a-number
"""


@pytest.mark.parametrize(
    "environment",
    [
        {"MPLBACKEND": "nonexistent"},
        {"MPLCONFIGDIR": "/proc/no-such-directory", "HOME": "/nonexistent"},
        {"matplotlibrc": HOSTILE_MATPLOTLIBRC},
        {"matplotlibrc": "FIFO", "MATPLOTLIBRC": "/dev/zero"},
    ],
    ids=["MPLBACKEND", "MPLCONFIGDIR", "matplotlibrc", "matplotlibrc-FIFO"],
)
def test_class_matplotlib_environment_does_not_break_figures(
    environment: dict[str, str], tmp_path: Path
) -> None:
    """Issue 26: "`MPLBACKEND=nonexistent`" (a traceback from every command that draws), and its
    class: an unwritable MPLCONFIGDIR, no usable HOME, a matplotlibrc in the working directory
    whose values break drawing (LaTeX that is not installed, an empty colour cycle, a dpi of a
    million), and one that is a FIFO or /dev/zero (read for ever). Figures are drawn by Agg with
    matplotlib's own defaults: one line, "wrote"."""
    env = dict(environment)
    rc = env.pop("matplotlibrc", None)
    if rc == "FIFO":
        os.mkfifo(tmp_path / "matplotlibrc")
    elif rc is not None:
        (tmp_path / "matplotlibrc").write_text(rc)
    proc = run_process("cd", "--plot", "cd.png", cwd=tmp_path, env=env, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert one_line(proc.stderr) == "wrote cd.png"
    assert (tmp_path / "cd.png").read_bytes().startswith(b"\x89PNG")


@pytest.mark.parametrize("columns", ["0", "5", "-5", "abc", "99999999", "1" * 40])
def test_class_terminal_width_from_columns_is_bounded(columns: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 26 (the brief's "COLUMNS=abc / COLUMNS=0 / COLUMNS=-5 / COLUMNS=99999999 (rich)"):
    on a terminal rich took COLUMNS as the width: 0 printed nothing at all and 5 a table with
    every cell empty, exit 0. The width is COLUMNS or the terminal's within 80..1000 columns."""
    from rich.table import Table

    from tetherdrag_cli.commands.console import TERMINAL_WIDTHS, make_console

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    stream = Terminal()
    monkeypatch.setattr("sys.stdout", stream)
    monkeypatch.delenv("TETHERDRAG_PLAIN")
    monkeypatch.setenv("COLUMNS", columns)
    monkeypatch.setenv("LINES", columns)
    console = make_console()
    assert TERMINAL_WIDTHS[0] <= console.width <= TERMINAL_WIDTHS[1]
    table = Table("quantity", "x")
    table.add_row("total drag D [N]", "-7.123504e+01")
    console.print(table)
    assert "-7.123504e+01" in stream.getvalue()


NON_ASCII_CASE = 'name = "Ünïcødé ∂ € ε"\n' + DRAG_CASE


@pytest.mark.parametrize(
    "environment",
    [{"PYTHONIOENCODING": "ascii"}, {"LC_ALL": "C", "PYTHONUTF8": "0", "PYTHONCOERCECLOCALE": "0"}],
    ids=["PYTHONIOENCODING", "C-locale"],
)
def test_class_stdout_encoding_that_cannot_hold_the_text(environment: dict[str, str], tmp_path: Path) -> None:
    """Issue 26 (the brief's "LANG/LC_ALL=C with non-ASCII output (encoding errors on stdout:
    PYTHONIOENCODING=ascii)"): a case name the encoding cannot hold was a UnicodeEncodeError
    traceback; it is written with backslash escapes, exit code 0."""
    case = write(tmp_path, NON_ASCII_CASE)
    proc = run_process("evaluate", case, cwd=tmp_path, env=environment, timeout=60)
    assert (proc.returncode, proc.stderr) == (0, "")
    assert "\\xdcn\\xefc\\xf8d\\xe9 \\u2202 \\u20ac \\u03b5" in proc.stdout


def test_environment_of_the_tool_and_its_terminal_libraries_is_harmless(tmp_path: Path) -> None:
    """Issue 26's hidden round ("other variables of the same classes"): the tool's own
    TETHERDRAG_* with values it does not expect, TERM=dumb, NO_COLOR, FORCE_COLOR, COLUMNS and
    LINES off a terminal, and a missing TMPDIR change nothing but the colour."""
    env = {
        "TETHERDRAG_PLAIN": "banana", "TETHERDRAG_NO_NUMBA": "banana",
        "TETHERDRAG_CACHE_DIR": "/proc/no-such-directory", "TERM": "dumb", "NO_COLOR": "1",
        "FORCE_COLOR": "1", "COLUMNS": "0", "LINES": "-1", "TMPDIR": "/nonexistent",
    }  # fmt: skip
    proc = run_process("evaluate", CASE, "--json", cwd=tmp_path, env=env, timeout=60)
    assert proc.returncode == 0 and proc.stderr == ""
    assert '"case": "crosswind-main-tether"' in proc.stdout


@pytest.mark.parametrize(
    ("error", "line", "code"),
    [
        (OSError(errno.EACCES, "Permission denied", "out/r.h5"), "Error: out/r.h5: Permission denied", 2),
        (
            OSError(errno.EMFILE, "Too many open files"),
            "Error: too many open files: the open-file limit",
            EXIT_LIMIT,
        ),
        (
            OSError(errno.ENFILE, "Too many open files in system"),
            "Error: too many open files: the system",
            EXIT_LIMIT,
        ),
        (
            BlockingIOError(errno.EAGAIN, "Resource temporarily unavailable"),
            "Error: cannot start a process",
            EXIT_LIMIT,
        ),
        (MemoryError(), "Error: out of memory (MemoryError", EXIT_LIMIT),
        (
            MemoryError("Unable to allocate 3.20 GiB for an array with shape (2, 3) and data type float64"),
            "Error: out of memory (allocating 3.20 GiB",
            EXIT_LIMIT,
        ),
        (RuntimeError("can't start new thread"), "Error: out of memory (starting a thread", EXIT_LIMIT),
        (
            ImportError("libfoo.so: failed to map segment from shared object"),
            "Error: out of memory (loading libfoo.so",
            EXIT_LIMIT,
        ),
        (KeyboardInterrupt(), "interrupted", 130),
    ],
)
def test_class_errors_of_the_process_reach_the_top_as_one_line(
    error: BaseException, line: str, code: int
) -> None:
    """Issue 26: "Environment and limits (tracebacks today; one line and the right exit code
    wanted)": any OSError no layer below reported, memory, open files, threads and processes
    beyond their limits are one line and an exit code at the top (``cli.failure_of``); an
    exception of the program itself is not (its traceback is a bug report)."""
    from tetherdrag_cli.cli import failure_of

    failure = failure_of(error)
    assert failure is not None and failure.line is not None
    assert failure.line.startswith(line) and "\n" not in failure.line and failure.code == code


def test_an_error_of_the_program_keeps_its_traceback() -> None:
    """A bug is not hidden as an environment problem, with or without ``ulimit -v``:
    ``failure_of`` leaves an exception of the program alone (the top level raises it again)."""
    from tetherdrag_cli.cli import failure_of

    assert failure_of(ZeroDivisionError("division by zero")) is None
    assert failure_of(ValueError("a bug")) is None


def test_cpu_limit_in_a_command_without_handlers_is_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 26: "`ulimit -t 3` on `batch --reference`", for a command with no signal handling of
    its own (SIGTERM's handler the default): SIGXCPU raises ``Interrupted`` all the same, and the
    command group ends it in one line and 152 (click said "Aborted!", exit code 1)."""
    import signal

    import click
    from click.testing import CliRunner

    from tetherdrag_cli.commands import export as export_module
    from tetherdrag_cli.commands.group import cli
    from tetherdrag_cli.commands.interrupts import cpu_limit_reached

    @click.command()
    def stuck() -> None:
        cpu_limit_reached(signal.SIGXCPU, None)

    monkeypatch.setattr(export_module, "export", stuck)
    monkeypatch.setattr(signal, "getsignal", lambda signum: signal.SIG_DFL)
    result = CliRunner().invoke(cli, ["export"])
    assert result.exit_code == EXIT_CPU_LIMIT
    assert one_line(result.stderr) == "CPU time limit reached (ulimit -t)"


def test_workers_beyond_the_open_file_limit_are_refused_before_any_work(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Issue 26: "`ulimit -n 20` with `-j 4`": the check of ``studies.batch`` itself, in this
    process: the workers that fit are named, and no limit means no check."""
    from tetherdrag_cli.errors import ResourceLimitError
    from tetherdrag_cli.studies import batch

    # Descriptors 0, 1, 2 open (and the one listing them): 3 workers need 3 + 6 + 2 * 3 + 4 = 19.
    monkeypatch.setattr(os, "listdir", lambda path: ["0", "1", "2", "3"])
    monkeypatch.setattr(resource, "getrlimit", lambda kind: (19, resource.RLIM_INFINITY))
    batch._require_open_files(3)
    with pytest.raises(
        ResourceLimitError, match=r"4 worker processes need about 21 .* is 19; .* --workers 3$"
    ):
        batch._require_open_files(4)
    monkeypatch.setattr(resource, "getrlimit", lambda kind: (resource.RLIM_INFINITY,) * 2)
    batch._require_open_files(256)


def test_a_worker_at_its_cpu_limit_tells_its_parent(monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 26: "`ulimit -t 3` on `batch --reference`": a worker's SIGXCPU goes to its parent,
    which says it (one line, 152), and the worker ends at once with 152."""
    import signal

    from tetherdrag_cli.studies import batch

    calls: list[tuple[str, int, int]] = []
    monkeypatch.setattr(os, "kill", lambda pid, signum: calls.append(("kill", pid, signum)))

    def end(code: int) -> None:
        calls.append(("exit", code, 0))
        raise SystemExit(code)

    monkeypatch.setattr(os, "_exit", end)
    with pytest.raises(SystemExit):
        batch._worker_cpu_limit(4321, signal.SIGXCPU, None)
    assert calls == [("kill", 4321, signal.SIGXCPU), ("exit", EXIT_CPU_LIMIT, 0)]
