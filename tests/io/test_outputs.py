"""Every file the tool writes (docs/outputs.md): aliases refused, atomic writes, full disks,
interrupts, modes, memory limits.

Where signals, exit codes or files on disk are the point, the commands run in a subprocess as
a user runs them; the oracle is the file system itself (bytes, inodes, modes, listings).
"""

from __future__ import annotations

import os
import resource
import shutil
import signal
import stat
import subprocess
import sys
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import click
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import CASES, ROOT, run_process

from tetherdrag_cli.cli import cli
from tetherdrag_cli.commands.group import cli as group
from tetherdrag_cli.commands.interrupts import OUTPUT_PARAMETERS
from tetherdrag_cli.io.outputs import (
    OutputError,
    Transaction,
    atomic_file,
    check_output,
    current_umask,
    refuse_aliases,
)

DATA = ROOT / "tests" / "data"
CASE = CASES / "crosswind-main-tether.toml"
EXPORT = DATA / "awebox-single-kite.csv"
TEMPLATE = CASES / "awebox-single-kite.toml"
FLEXIBLE_CASE = CASES / "flexible-main-tether.toml"
TABLE_CASE = CASES / "table-wind-main-tether.toml"  # [wind] file = "profiles/....csv"
TABLE_WIND = CASES / "profiles" / "log-law-5ms-z0-0.1.csv"
EXE = [sys.executable, "-m", "tetherdrag_cli"]


def listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


# --- aliases ------------------------------------------------------------------------------------


def _alias(kind: str, source: Path, name: str) -> Path:
    """An output path that is the same file as ``source``: the path itself, a link, a hard link."""
    if kind == "same path":
        return source
    target = source.with_name(name)
    if kind == "symlink":
        target.symlink_to(source.name)
    else:
        os.link(source, target)
    return target


def _inputs(tmp: Path) -> dict[str, Path]:
    files = {"case": CASE, "export": EXPORT, "template": TEMPLATE, "table": TABLE_CASE}
    out = {key: tmp / path.name for key, path in files.items()}
    for key, path in files.items():
        shutil.copy(path, out[key])
    # the wind file of the table case, at the same place relative to it
    out["wind"] = tmp / TABLE_WIND.relative_to(CASES)
    out["wind"].parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(TABLE_WIND, out["wind"])
    return out


# Each command, the input it reads, and the output option pointed at it; figure outputs get a
# .png name (same path: the input's own name, refused for its suffix or as an alias alike).
ALIAS_COMMANDS = {
    "trajectory --out": (
        "export",
        lambda f, o: ["trajectory", f["export"], "--case", f["template"], "--out", o],
    ),
    "trajectory --out over the template": (
        "template",
        lambda f, o: ["trajectory", f["export"], "--case", f["template"], "--out", o],
    ),
    "validate --junit": ("case", lambda f, o: ["validate", f["case"], "--junit", o]),
    "convergence --csv": ("case", lambda f, o: ["convergence", f["case"], "--sweep", "1..4", "--csv", o]),
    "convergence --plot": ("case", lambda f, o: ["convergence", f["case"], "--sweep", "1..4", "--plot", o]),
    "cd --plot": ("case", lambda f, o: ["cd", "--case", f["case"], "--plot", o]),
    "batch --out": ("states", lambda f, o: ["batch", f["states"], "--case", f["case"], "--out", o]),
    "export --out": ("case", lambda f, o: ["export", f["case"], "--out", o]),
    "shape --plot": ("case", lambda f, o: ["shape", f["case"], "--plot", o]),
    # the file a case refers to is an input too
    "batch --out over a case's wind file": (
        "wind",
        lambda f, o: ["batch", f["states"], "--case", f["table"], "--out", o],
    ),
    "convergence --csv over a case's wind file": (
        "wind",
        lambda f, o: ["convergence", f["table"], "--sweep", "1..4", "--csv", o],
    ),
    "cd --plot over a case's wind file": ("wind", lambda f, o: ["cd", "--case", f["table"], "--plot", o]),
    "export --out over a case's wind file": ("wind", lambda f, o: ["export", f["table"], "--out", o]),
    "validate --junit over a case's wind file": ("wind", lambda f, o: ["validate", f["table"], "--junit", o]),
    "trajectory --out over a case's wind file": (
        "wind",
        lambda f, o: ["trajectory", f["export"], "--case", f["table"], "--out", o],
    ),
}


@pytest.mark.parametrize("kind", ["same path", "symlink", "hard link"])
@pytest.mark.parametrize("command", sorted(ALIAS_COMMANDS))
def test_an_output_never_overwrites_an_input(tmp_path: Path, command: str, kind: str) -> None:
    files = _inputs(tmp_path)
    if command.startswith("batch"):
        made = run_process("batch", "--example", "s.h5", "--states", "100", "-q", cwd=tmp_path)
        assert made.returncode == 0, made.stderr
        files["states"] = tmp_path / "s.h5"
    key, build = ALIAS_COMMANDS[command]
    source = files[key]
    before = source.read_bytes()
    suffix = ".png" if "--plot" in command else ".out"
    output = _alias(kind, source, f"alias{suffix}")
    result = run_process(*build(files, output), cwd=tmp_path)
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), lines
    assert "same file as the input" in lines[0] or "unknown plot format" in lines[0], lines
    assert result.stdout == ""  # refused before anything was computed
    assert source.read_bytes() == before
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".part")]


def test_two_outputs_that_are_one_file_are_refused(tmp_path: Path) -> None:
    result = run_process(
        "convergence", CASE, "--sweep", "1..4", "--csv", "a.png", "--plot", "./a.png", cwd=tmp_path
    )
    assert result.returncode == 2 and "are the same file" in result.stderr
    assert listing(tmp_path) == []


def test_refuse_aliases_by_inode_and_by_resolved_path(tmp_path: Path) -> None:
    source = tmp_path / "in.toml"
    source.write_text("x")
    (tmp_path / "sub").mkdir()
    os.link(source, tmp_path / "hard")
    (tmp_path / "soft").symlink_to(source)
    for alias in ("hard", "soft", "sub/../in.toml"):
        with pytest.raises(OutputError, match="same file as the input"):
            refuse_aliases([("--out", tmp_path / alias)], [("CASE", source)])
    # A dangling link at the output whose target is the input's path is the input too.
    (tmp_path / "dangling").symlink_to(tmp_path / "missing.toml")
    with pytest.raises(OutputError):
        refuse_aliases([("--out", tmp_path / "dangling")], [tmp_path / "missing.toml"])
    refuse_aliases([("--out", tmp_path / "other.h5"), None, ("--plot", None)], [source])  # distinct: fine


# --- atomic writes ------------------------------------------------------------------------------


def test_an_exception_leaves_the_target_untouched_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "r.csv"
    target.write_bytes(b"good")
    for failure in (KeyboardInterrupt, RuntimeError):
        with pytest.raises(failure), atomic_file(target, "wb") as handle:
            handle.write(b"half")
            raise failure
        assert target.read_bytes() == b"good"
        assert listing(tmp_path) == ["r.csv"]


def test_a_transaction_renames_all_files_or_none(tmp_path: Path) -> None:
    with pytest.raises(KeyboardInterrupt), Transaction() as tx:
        with tx.file(tmp_path / "a.csv", "w") as fh:
            fh.write("a")
        raise KeyboardInterrupt  # after a's temporary is complete, before the commit
    assert listing(tmp_path) == []
    with Transaction() as tx:
        with tx.file(tmp_path / "a.csv", "w") as fh:
            fh.write("a")
        with tx.path(tmp_path / "deep" / "b.bin") as tmp:
            tmp.write_bytes(b"b")
        assert listing(tmp_path) != ["a.csv", "deep", "deep/b.bin"]  # nothing renamed yet
    assert listing(tmp_path) == ["a.csv", "deep", "deep/b.bin"]
    assert tx.written == [tmp_path / "a.csv", tmp_path / "deep" / "b.bin"]


def test_a_planted_link_is_never_followed(tmp_path: Path) -> None:
    # The old JUnit writer used ".NAME.<pid>.tmp"; plant links at that name and at the target.
    from tetherdrag_cli.io.junit import write_junit
    from tetherdrag_cli.studies.validation import run_validation

    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    out = tmp_path / "out"
    out.mkdir()
    (out / f".report.xml.{os.getpid()}.tmp").symlink_to(victim)
    (out / "report.xml").symlink_to(victim)
    write_junit(run_validation([str(CASE)]), out / "report.xml")
    assert victim.read_text() == "precious"
    assert not (out / "report.xml").is_symlink()  # the link itself was replaced by the report
    assert (out / "report.xml").read_bytes().startswith(b"<?xml")


def test_a_planted_link_at_the_junit_target_is_replaced_not_followed(tmp_path: Path) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (tmp_path / "report.xml").symlink_to(victim)
    result = run_process("validate", CASE, "--junit", "report.xml", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert victim.read_text() == "precious"
    assert (tmp_path / "report.xml").read_bytes().startswith(b"<?xml")


def _file_size_limit(limit: int) -> Callable[[], None]:
    def set_limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return set_limit


# A full disk, simulated by the file-size limit (writes past it fail with EFBIG; Python ignores
# SIGXFSZ): each output is larger than the limit (a PNG about 100 kB, the HDF5 file about
# 260 kB, the CSV about 400 B for two rows, the XML about 2 kB).
FULL_DISK = {
    "convergence --plot": (["convergence", CASE, "--sweep", "1..8", "--plot", "good.png"], 20_000),
    "convergence --csv": (["convergence", CASE, "--sweep", "1..2", "--csv", "good.png"], 200),
    "trajectory --out": (["trajectory", EXPORT, "--case", TEMPLATE, "--out", "good.png"], 50_000),
    "trajectory --plot-dir": (["trajectory", EXPORT, "--case", TEMPLATE, "--plot-dir", "."], 20_000),
    "validate --junit": (["validate", CASE, "--junit", "good.png"], 500),
    "cd --plot": (["cd", "--plot", "good.png"], 20_000),
    "export --out": (["export", CASE, "--out", "good.png"], 10_000),  # the function: about 34 kB
}


@pytest.mark.parametrize("command", sorted(FULL_DISK))
def test_a_full_disk_is_one_line_and_keeps_the_old_file(tmp_path: Path, command: str) -> None:
    args, limit = FULL_DISK[command]
    (tmp_path / "good.png").write_bytes(b"an existing good file")
    if command.endswith("--plot-dir"):
        (tmp_path / "segment-10-forces.png").write_bytes(b"an existing good file")
    before = listing(tmp_path)
    result = run_process(*args, cwd=tmp_path, preexec=_file_size_limit(limit))
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "no space left writing" in lines[0], lines
    assert listing(tmp_path) == before  # no temporary file left, nothing new
    assert all((tmp_path / name).read_bytes() == b"an existing good file" for name in before)


def test_a_mocked_enospc_is_the_same_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import errno

    def full(fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    result = CliRunner().invoke(cli, ["cd", "--plot", str(tmp_path / "cd.png")])
    assert result.exit_code == 2
    assert (
        result.stderr.strip()
        == f"Error: --plot: no space left writing {tmp_path / 'cd.png'}; nothing written"
    )
    assert listing(tmp_path) == []


def test_an_unwritable_directory_is_refused_before_computing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The process runs as root in CI containers, where a mode of 0555 does not stop writes:
    # the permission check is made to answer "no", as it does for a normal user.
    import tetherdrag_cli.io.outputs as outputs

    real_access = os.access
    monkeypatch.setattr(
        outputs.os, "access", lambda path, mode: not os.path.isdir(path) and real_access(path, mode)
    )
    for args, option in (
        (["--out", str(tmp_path / "o.h5")], "--out"),
        (["--plot-dir", str(tmp_path / "figs")], "--plot-dir"),
    ):
        result = CliRunner().invoke(cli, ["trajectory", str(EXPORT), "--case", str(TEMPLATE), *args])
        assert result.exit_code == 2 and result.stdout == ""
        assert result.stderr.startswith(f"Error: {option}: cannot write") and "not writable" in result.stderr
    assert listing(tmp_path) == []


def test_a_failing_temporary_file_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # What a read-only directory does at write time (EACCES from mkstemp), without root's bypass.
    import tempfile

    def denied(*args: object, **kwargs: object) -> None:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", denied)
    result = CliRunner().invoke(cli, ["cd", "--plot", str(tmp_path / "cd.png"), "--json"])
    assert result.exit_code == 2
    assert result.stderr.strip().splitlines() == [
        f"Error: --plot: cannot write {tmp_path / 'cd.png'} (Permission denied); nothing written"
    ]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["cd", "--plot", "missing/dir/cd.jpg"], "unknown plot format '.jpg'"),
        (["cd", "--plot", "cd"], "unknown plot format '(no suffix)'"),
        (["cd", "--plot", "."], "unknown plot format"),
        (["convergence", str(CASE), "--plot", "d"], "unknown plot format"),
        (["trajectory", str(EXPORT), "--case", str(TEMPLATE), "--out", "/dev/null"], "not a regular file"),
        (["trajectory", str(EXPORT), "--case", str(TEMPLATE), "--out", "."], "is a directory"),
        (["trajectory", str(EXPORT), "--case", str(TEMPLATE), "--plot-dir", str(CASE)], "is not a directory"),
        (["validate", str(CASE), "--junit", f"{CASE}/r.xml"], "is not a directory"),
    ],
)
def test_bad_outputs_are_one_line_before_any_output(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, args: list[str], message: str
) -> None:
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 2 and result.stdout == "", result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], lines
    assert listing(tmp_path) == []


def test_missing_directories_are_created_for_every_output(tmp_path: Path) -> None:
    runs = [
        ["cd", "--plot", "a/cd.png"],
        [
            "convergence",
            CASE,
            "-n",
            "1..4",
            "--csv",
            "b/c.csv",
            "--plot",
            "b/c/conv.svg",
            "--plot-dir",
            "b/d",
        ],
        ["validate", CASE, "--junit", "e/f/r.xml"],
        ["trajectory", EXPORT, "--case", TEMPLATE, "--out", "g/o.h5", "--plot-dir", "g/figs"],
        ["batch", "--example", "h/s.h5", "--states", "100", "-q"],
        ["batch", "h/s.h5", "--case", CASE, "--out", "i/r.h5", "-q"],
        ["export", CASE, "--out", "j/k/drag.casadi"],
    ]
    for args in runs:
        result = run_process(*args, cwd=tmp_path)
        assert result.returncode == 0, (args, result.stderr)
    files = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert sorted(str(p.relative_to(tmp_path)) for p in files) == [
        "a/cd.png",
        "b/c.csv",
        "b/c/conv.svg",
        "b/d/crosswind-main-tether.png",
        "e/f/r.xml",
        "g/figs/segment-10-errors.png",
        "g/figs/segment-10-forces.png",
        "g/figs/segment-10-orbit.png",
        "g/figs/segment-10-power.png",
        "g/o.h5",
        "h/s.h5",
        "i/r.h5",
        "j/k/drag.casadi",
    ]


# Every command of the CLI group, and for each of its outputs (its parameters named in
# OUTPUT_PARAMETERS) a run that writes it: parameter -> (the file or folder written, the
# arguments, what stderr announces). A command of the group without an entry, or an output
# without a run, fails the test, so that a new command or a new output cannot be left out.
WRITTEN_BY: dict[str, dict[str, tuple[str, list[str | Path], str]]] = {
    "evaluate": {},
    "check": {},
    "cd": {"plot_path": ("cd.png", ["cd", "--plot", "cd.png"], "wrote cd.png")},
    "convergence": {
        "csv_path": ("c.csv", ["convergence", CASE, "--sweep", "1..4", "--csv", "c.csv"], "wrote c.csv"),
        "plot_path": (
            "c.png",
            ["convergence", CASE, "--sweep", "1..4", "--plot", "c.png", "--json"],
            "wrote c.png",
        ),
        "plot_dir": (
            "cfigs",
            ["convergence", CASE, "--sweep", "1..4", "--plot-dir", "cfigs", "--json"],
            "wrote 1 figure to cfigs",
        ),
    },
    "validate": {"junit": ("r.xml", ["validate", CASE, "--junit", "r.xml", "--json"], "wrote r.xml")},
    "trajectory": {
        "out": ("o.h5", ["trajectory", EXPORT, "--case", TEMPLATE, "--out", "o.h5"], "wrote o.h5"),
        "plot_dir": (
            "figs",
            ["trajectory", EXPORT, "--case", TEMPLATE, "--plot-dir", "figs"],
            "wrote 4 figures to figs",
        ),
    },
    "batch": {  # in this order: the state file first
        "example": ("s.h5", ["batch", "--example", "s.h5", "--states", "100"], "wrote s.h5"),
        "out": ("r.h5", ["batch", "s.h5", "--case", CASE, "--out", "r.h5"], "wrote r.h5"),
    },
    "export": {"out": ("drag.casadi", ["export", CASE, "--out", "drag.casadi"], "wrote drag.casadi")},
    "shape": {"plot_path": ("s.png", ["shape", FLEXIBLE_CASE, "--plot", "s.png"], "wrote s.png")},
}


def test_every_output_of_every_command_is_0644_under_umask_022_and_announced(tmp_path: Path) -> None:
    def umask_022() -> None:
        os.umask(0o022)

    context = click.Context(group)
    commands = group.list_commands(context)
    assert sorted(WRITTEN_BY) == sorted(commands), "a command of the group has no entry in WRITTEN_BY"
    for name in commands:
        command = group.get_command(context, name)
        assert command is not None
        outputs = {p.name for p in command.params if p.name in OUTPUT_PARAMETERS}
        assert set(WRITTEN_BY[name]) == outputs, (name, outputs)
        for written, args, announced in WRITTEN_BY[name].values():
            result = run_process(*args, cwd=tmp_path, preexec=umask_022)
            assert result.returncode == 0, (args, result.stderr)
            assert announced in result.stderr, (args, result.stderr)
            path = tmp_path / written
            files = sorted(path.iterdir()) if path.is_dir() else [path]
            modes = {p.name: oct(stat.S_IMODE(p.stat().st_mode)) for p in files}
            assert files and set(modes.values()) == {oct(0o644)}, (name, modes)


def test_the_mode_follows_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o027)
    try:
        assert current_umask() == 0o027
        with atomic_file(tmp_path / "x", "w") as fh:
            fh.write("x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "x").stat().st_mode) == 0o640


def test_check_output_accepts_a_new_file_in_a_new_directory(tmp_path: Path) -> None:
    assert (
        check_output(tmp_path / "a" / "b" / "c.png", "--plot", figure=True) == tmp_path / "a" / "b" / "c.png"
    )
    assert listing(tmp_path) == []  # checking creates nothing


# --- interrupts ---------------------------------------------------------------------------------


def _handles_sigterm(pid: int) -> bool:
    """Whether the process has installed its SIGTERM handler (Python does not by default)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) & (1 << (signal.SIGTERM - 1)))
    return False


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


def _interrupt(args: list[str | Path], cwd: Path, signum: int, cpu: float = 4.0) -> tuple[int, str, float]:
    """Run a command, signal it once it has its handlers and ``cpu`` seconds of CPU time (well
    past the imports, inside the computation), and return its exit code, stderr and the time
    from the signal to its exit."""
    env = {**os.environ, "TETHERDRAG_PLAIN": "1"}
    process = subprocess.Popen(
        [*EXE, *map(str, args)],
        cwd=cwd,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 300
        while not (_handles_sigterm(process.pid) and _cpu_seconds(process.pid) > cpu):
            assert process.poll() is None and time.monotonic() < deadline, "the command did not start"
            time.sleep(0.05)
        sent = time.monotonic()
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=60)
        return process.returncode, stderr, time.monotonic() - sent
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc to see the handlers")
@pytest.mark.parametrize(("name", "code"), [("SIGINT", 130), ("SIGTERM", 143)])
def test_an_interrupted_trajectory_writes_nothing(tmp_path: Path, name: str, code: int) -> None:
    # N_E = 10^6 on 400 instants: minutes of work, in chunks of one instant (about 1 s each).
    args: list[str | Path] = ["trajectory", EXPORT, "--case", TEMPLATE, "-n", "1000000"]
    returncode, stderr, waited = _interrupt(
        [*args, "--out", "o.h5", "--plot-dir", "figs"], tmp_path, getattr(signal, name)
    )
    print(f"{name}: stopped {waited:.2f} s after the signal")
    assert returncode == code, stderr
    assert stderr.strip().splitlines()[-1] == "interrupted: nothing written to o.h5, figs"
    assert "Traceback" not in stderr
    assert waited < 30  # generous: the machine may be loaded
    assert listing(tmp_path) == []


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc to see the handlers")
def test_an_interrupted_convergence_writes_nothing(tmp_path: Path) -> None:
    for k in range(100):  # about 0.5 s of work each
        shutil.copy(CASE, tmp_path / f"c{k:03d}.toml")
    cases = sorted(str(p) for p in tmp_path.iterdir())
    work = tmp_path / "work"
    work.mkdir()
    args: list[str | Path] = [
        "convergence",
        *cases,
        "--sweep",
        "1..1000000",
        "--csv",
        "c.csv",
        "--plot",
        "c.png",
    ]
    returncode, stderr, _ = _interrupt(args, work, signal.SIGTERM)
    assert returncode == 143, stderr
    assert stderr.strip().splitlines()[-1] == "interrupted: nothing written to c.csv, c.png"
    assert listing(work) == []
    returncode, stderr, _ = _interrupt(
        ["convergence", *cases, "--sweep", "1..1000000", "--json"], work, signal.SIGINT
    )
    assert returncode == 130 and stderr.strip().splitlines()[-1] == "interrupted"


def test_signals_are_held_while_files_are_renamed(tmp_path: Path, sigint_raises: None) -> None:
    # A SIGINT during the commit is delivered after every rename: all files or none.
    import tetherdrag_cli.io.outputs as outputs

    real_replace = os.replace
    calls: list[str] = []

    def replace_and_interrupt(src: str, dst: Path) -> None:
        calls.append(str(dst))
        if len(calls) == 1:
            signal.raise_signal(signal.SIGINT)
        real_replace(src, dst)

    with pytest.raises(KeyboardInterrupt):
        with Transaction() as tx:
            for name in ("a", "b"):
                with tx.file(tmp_path / name, "w") as fh:
                    fh.write(name)
            outputs.os.replace = replace_and_interrupt  # type: ignore[assignment]
            try:
                tx.commit()
            finally:
                outputs.os.replace = real_replace
    assert listing(tmp_path) == ["a", "b"] and len(calls) == 2


# --- memory -------------------------------------------------------------------------------------


def test_a_sweep_beyond_the_limit_is_refused_in_one_line() -> None:
    result = CliRunner().invoke(
        cli, ["trajectory", str(EXPORT), "--case", str(TEMPLATE), "--sweep", "1,1000000000"]
    )
    assert result.exit_code == 2 and result.stdout == ""
    assert result.stderr.strip() == (
        "Error: --sweep: '1000000000' is out of range 1..1000000 (memory and time grow with N_E); "
        "sweep fewer elements"
    )


def test_check_memory_names_the_limit() -> None:
    from tetherdrag_cli.errors import InputError
    from tetherdrag_cli.studies.memory import check_memory, evaluation_bytes

    check_memory(1_000_000)  # the largest N_E of the command line fits one state
    with pytest.raises(
        InputError, match=r"N_E = 100000000 needs about 23.8 GiB per state, above the limit of 4 GiB"
    ):
        check_memory(100_000_000, "--elements")
    assert evaluation_bytes(400, 1_000_000) > 90 * 2**30  # why trajectory -n 1000000 died


def test_the_library_refuses_before_allocating() -> None:
    # Through the API, beyond the command line's range: refused before any array exists.
    from tetherdrag_cli.errors import InputError
    from tetherdrag_cli.io.awebox_csv import read_awebox_csv
    from tetherdrag_cli.io.case import load_case
    from tetherdrag_cli.studies.trajectory import analyse_trajectory

    traj = read_awebox_csv(str(EXPORT))
    case = load_case(TEMPLATE, require_segment=False)
    with pytest.raises(InputError, match=r"^elements: N_E = 1000000000 needs about 238 GiB per state"):
        analyse_trajectory(traj, case, elements=10**9)


def test_the_estimate_bounds_the_measured_peak() -> None:
    from tetherdrag_cli.io.awebox_csv import read_awebox_csv
    from tetherdrag_cli.io.case import load_case
    from tetherdrag_cli.physics.models import evaluate_states
    from tetherdrag_cli.studies.memory import evaluation_bytes

    case = load_case(TEMPLATE, require_segment=False)
    traj = read_awebox_csv(str(EXPORT))
    states = traj.states(traj.segments[0])
    from tetherdrag_cli.physics.fast import state_rows

    part = state_rows(states, 0, 8)
    tracemalloc.start()
    evaluate_states(part, case.environment, 20_000, case.epsilon, case.rule)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak <= evaluation_bytes(8, 20_000)


def _same(a: object, b: object) -> None:
    import dataclasses

    if isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b)
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys()
        for key in a:
            _same(a[key], b[key])
    elif dataclasses.is_dataclass(a) and not isinstance(a, type):
        for f in dataclasses.fields(a):
            _same(getattr(a, f.name), getattr(b, f.name))
    else:
        assert a == b


@pytest.mark.parametrize("case_name", ["awebox-single-kite.toml", "cd-table-main-tether.toml"])
def test_chunked_evaluation_is_the_same_as_one_call(case_name: str) -> None:
    # The oracle: evaluate_states on all states at once; the chunks must give the same bits.
    from tetherdrag_cli.io.awebox_csv import read_awebox_csv
    from tetherdrag_cli.io.case import load_case
    from tetherdrag_cli.physics.models import ModelOptions, evaluate_states
    from tetherdrag_cli.studies.memory import evaluate_in_chunks, evaluation_bytes

    case = load_case(CASES / case_name, require_segment=False)
    traj = read_awebox_csv(str(EXPORT))
    states = traj.states(traj.segments[0])
    whole = evaluate_states(states, case.environment, 30, case.epsilon, case.rule)
    chunked = evaluate_in_chunks(
        states, case.environment, ModelOptions(30, case.epsilon, case.rule), budget=evaluation_bytes(7, 30)
    )
    if case_name.startswith("cd-table"):
        assert whole.reynolds  # the Reynolds checks are joined too
    _same(whole, chunked)


@pytest.mark.parametrize("case_name", ["awebox-single-kite.toml", "crosswind-main-tether.toml"])
def test_chunked_model_forces_are_the_same_as_one_call(case_name: str) -> None:
    # The oracle: model_forces on all states at once (the compiled kernel for the crosswind
    # case, numpy for the other); runs of 7 states must give the same bits.
    from tetherdrag_cli.io.awebox_csv import read_awebox_csv
    from tetherdrag_cli.io.case import load_case
    from tetherdrag_cli.physics.fast import model_forces
    from tetherdrag_cli.physics.models import ModelOptions
    from tetherdrag_cli.studies.memory import model_forces_in_chunks

    case = load_case(CASES / case_name, require_segment=False)
    traj = read_awebox_csv(str(EXPORT))
    states = traj.states(traj.segments[0])
    whole = model_forces(states, case.environment, 40, case.epsilon, case.rule)
    chunked = model_forces_in_chunks(
        states, case.environment, ModelOptions(40, case.epsilon, case.rule), per_call=7 * 40
    )
    _same(whole, chunked)


def test_interruptible_names_the_planned_outputs_and_exits_128_plus_the_signal(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from tetherdrag_cli.commands.interrupts import Interrupted, interruptible

    @interruptible
    def command(out: str | None = None, plot_dir: str | None = None, as_json: bool = False) -> None:
        signal.raise_signal(signal.SIGTERM)  # through the handler the wrapper installed
        raise AssertionError("not reached")

    with pytest.raises(SystemExit) as stop:
        command(out="r.h5", plot_dir="figs")
    assert stop.value.code == 143
    assert capsys.readouterr().err == "interrupted: nothing written to r.h5, figs\n"
    with pytest.raises(SystemExit) as stop:
        interruptible(lambda: (_ for _ in ()).throw(Interrupted(signal.SIGHUP)))()
    assert stop.value.code == 129 and capsys.readouterr().err == "interrupted\n"
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handlers are restored


def test_a_directory_as_junit_output_is_one_line(tmp_path: Path) -> None:
    result = CliRunner().invoke(cli, ["validate", str(CASE), "--junit", str(tmp_path)])
    assert result.exit_code == 2 and result.stdout == ""
    assert result.stderr.strip().splitlines() == [f"Error: --junit: cannot write {tmp_path}: is a directory"]
