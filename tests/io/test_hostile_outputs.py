"""Hostile outputs (issue 26): names at the file system's limits, full disks, links, aliases.

Every output of every command (HDF5, CSV, PNG, JUnit XML and, where CasADi is installed, the
exported function) against what a file system allows and what a full disk does. The oracle is
the file system itself: the names in a listing, bytes before and after, the limits
``pathconf`` reports (NAME_MAX 255 bytes, PATH_MAX 4096 on Linux). A real full disk is a small
tmpfs mounted for the test (root only; elsewhere the file-size limit stands in for it, as in
tests/io/test_outputs.py).
"""

from __future__ import annotations

import os
import re
import resource
import shutil
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from conftest import CASES, ROOT, random_states, run, run_process, write
from input_files import write_states

CASE = CASES / "crosswind-main-tether.toml"
EXPORT = ROOT / "tests" / "data" / "awebox-single-kite.csv"
TEMPLATE = CASES / "awebox-single-kite.toml"
OLD = b"an existing good file"

# Each command and one output option, as the arguments of a run writing OUTPUT (STATES: a
# state file the test writes), and the output's suffix.
WRITERS: dict[str, tuple[Callable[[str, str], list[str]], str]] = {
    "cd --plot": (lambda o, s: ["cd", "--plot", o], ".png"),
    "convergence --csv": (lambda o, s: ["convergence", str(CASE), "--sweep", "1..2", "--csv", o], ".csv"),
    "convergence --plot": (
        lambda o, s: ["convergence", str(CASE), "--sweep", "1..2", "--plot", o, "--json"],
        ".svg",
    ),
    "validate --junit": (lambda o, s: ["validate", str(CASE), "--junit", o, "--json"], ".xml"),
    "trajectory --out": (
        lambda o, s: ["trajectory", str(EXPORT), "--case", str(TEMPLATE), "--out", o],
        ".h5",
    ),
    "batch --example": (lambda o, s: ["batch", "--example", o, "--states", "100", "-q"], ".h5"),
    "batch --out": (lambda o, s: ["batch", s, "--case", str(CASE), "--out", o, "-q"], ".h5"),
    "export --out": (lambda o, s: ["export", str(CASE), "--out", o], ".casadi"),
}


def listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def _states(tmp_path: Path) -> str:
    """A state file of 100 generic states, written with h5py directly, outside ``tmp_path``'s
    listing (in its own folder)."""
    import numpy as np

    folder = tmp_path / "in"
    folder.mkdir(exist_ok=True)
    return str(write_states(folder / "s.h5", random_states(np.random.default_rng(26), 100)))


def _needs(command: str) -> None:
    if command.startswith("export"):
        pytest.importorskip("casadi", reason="export needs CasADi (pip install 'tetherdrag[casadi]')")


def _name(n_bytes: int, suffix: str) -> str:
    """A file name of exactly ``n_bytes`` bytes (UTF-8): two-byte characters, so that cutting it
    to fit a temporary file's name may fall inside a character, then ASCII to the length."""
    body = n_bytes - len(suffix)
    return "é" * (body // 2) + "a" * (body % 2) + suffix


def _one_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert "Traceback" not in stderr
    return lines[0]


# --- names at the limit -------------------------------------------------------------------------


@pytest.mark.parametrize("n_bytes", [241, 246, 250, 255])
def test_class_temporary_of_a_valid_name_fits_name_max(tmp_path: Path, n_bytes: int) -> None:
    """ "A valid 246-character output name is refused by every command (the temp name passes 255)"."""
    from tetherdrag_cli.system.files import name_max, temporary_beside

    limit = name_max(tmp_path)
    for name in (_name(n_bytes, ".h5"), "a" * n_bytes, os.fsdecode(b"\xff" * (n_bytes - 3) + b".h5")):
        fd, temporary = temporary_beside(tmp_path / name)
        os.close(fd)
        made = Path(temporary).name
        assert len(os.fsencode(made)) <= limit and made.startswith(".") and made.endswith(".part")
        os.unlink(temporary)
    assert listing(tmp_path) == []


@pytest.mark.parametrize("command", sorted(WRITERS))
def test_class_longest_valid_output_name_is_written_by_every_command(tmp_path: Path, command: str) -> None:
    """ "A valid 246-character output name is refused by every command (the temp name passes
    255)": names of 246 characters (ASCII) and of 255 bytes (two-byte characters) are written."""
    _needs(command)
    build, suffix = WRITERS[command]
    states = _states(tmp_path)
    out = tmp_path / "out"
    name = _name(255, suffix)  # (246 ASCII characters: the test above)
    result = run(*build(str(out / name), states))
    assert result.exit_code == 0, result.output
    assert (out / name).is_file() and (out / name).stat().st_size > 0
    assert listing(out) == [name]


@pytest.mark.parametrize("command", sorted(WRITERS))
def test_class_too_long_output_name_is_one_line_before_any_output(tmp_path: Path, command: str) -> None:
    """ "export to a name of 246 characters"; "cd prints its table before that error": a name
    the file system cannot hold (256 bytes), or a directory of such a name to create, is one
    line naming the option and the limit, before anything is computed or printed."""
    _needs(command)
    build, suffix = WRITERS[command]
    states = _states(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    for path, what in (
        (out / _name(256, suffix), "its name is 256 bytes"),
        (out / ("d" * 300) / f"r{suffix}", "the name of its directory"),
    ):
        result = run(*build(str(path), states))
        assert result.exit_code == 2, result.output
        assert result.stdout == ""  # nothing printed before the error (cd's table)
        line = _one_line(result.stderr)
        assert line.startswith("Error: --") and what in line and "longer than the 255" in line, line
    assert listing(out) == []


@pytest.mark.parametrize("command", ["cd --plot", "batch --out", "validate --junit"])
def test_class_output_path_beyond_path_max_is_one_line_before_any_output(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, command: str
) -> None:
    """ "A valid 246-character output name is refused by every command": the same class for a
    path whose temporary file would pass PATH_MAX (4096 bytes, every name valid)."""
    build, suffix = WRITERS[command]
    states = _states(tmp_path)
    monkeypatch.chdir(tmp_path)
    deep = "/".join(["d" * 200] * 21) + f"/r{suffix}"  # 4227 bytes, each name 200
    result = run(*build(deep, states))
    assert result.exit_code == 2 and result.stdout == "", result.output
    assert "longer than the 4095 allowed" in _one_line(result.stderr)
    assert listing(tmp_path) == ["in", "in/s.h5"]


def test_class_plot_dir_figure_of_a_long_case_name_fits_the_file_system(tmp_path: Path) -> None:
    """ "A valid 246-character output name is refused by every command": a --plot-dir figure is
    named after its case; a case name of 200 characters (the most a name may have, docs/case-format.md)
    gives a file name the file system takes (cut to fit), the figures of two such cases stay
    distinct."""
    text = re.sub(r'(?m)^name = ".*"$', f'name = "{"n" * 200}"', CASE.read_text())
    assert "n" * 200 in text
    cases = [write(tmp_path, text, f"c{k}.toml") for k in range(2)]
    result = run("convergence", *cases, "--sweep", "1..2", "--plot-dir", str(tmp_path / "f"), "--json")
    assert result.exit_code == 0, result.output
    names = sorted(p.name for p in (tmp_path / "f").iterdir())
    assert len(names) == 2 and all(len(os.fsencode(n)) <= 255 and n.startswith("nnn") for n in names)


@pytest.mark.parametrize("command", ["cd --plot", "convergence --csv", "batch --out"])
def test_class_output_name_with_control_characters_is_one_line(tmp_path: Path, command: str) -> None:
    """ "export to a name of 246 characters" (every output name): a name holding a newline or
    an escape sequence is a valid name, written as given; a refusal naming it stays one line,
    the characters escaped, nothing raw sent to the terminal."""
    build, suffix = WRITERS[command]
    states = _states(tmp_path)
    name = "a\nb\x1b[2Jc" + suffix
    result = run(*build(str(tmp_path / name), states))
    assert result.exit_code == 0, result.output
    assert (tmp_path / name).is_file()
    for bad in (tmp_path / name / "x.png", tmp_path / ("a\nb\x1b[2J" + "c" * 250 + suffix)):
        result = run(*build(str(bad), states))
        assert result.exit_code == 2 and result.stdout == "", result.output
        line = _one_line(result.stderr)
        assert "\x1b" not in line and "a\\nb\\x1b[2J" in line, line


# --- full disks ---------------------------------------------------------------------------------


def _file_size_limit(limit: int) -> Callable[[], None]:
    def set_limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return set_limit


@pytest.mark.parametrize("command", ["cd --plot", "convergence --plot"])
def test_class_a_figure_that_cannot_be_written_prints_no_table(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, command: str
) -> None:
    """ "cd prints its table before that error": a figure that cannot be written (the disk
    fills: ENOSPC when it is flushed) is one line before any table or JSON, the old file kept."""
    import errno

    def full(fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    build, suffix = WRITERS[command]
    old = tmp_path / f"old{suffix}"
    old.write_bytes(OLD)
    monkeypatch.setattr(os, "fsync", full)
    for extra in ((), ("--json",)):
        result = run(*build(str(old), ""), *extra)
        assert result.exit_code == 2 and result.stdout == "", result.output
        assert "no space left writing" in _one_line(result.stderr)
        assert listing(tmp_path) == [old.name] and old.read_bytes() == OLD


def _file_size_limit(limit: int) -> Callable[[], None]:
    def set_limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return set_limit


@pytest.mark.parametrize("limit", [2_000, 20_000])  # in the file's metadata; in its data
@pytest.mark.parametrize("command", ["batch --example", "batch --out"])
def test_class_full_disk_with_an_old_output_leaves_nothing_behind(
    tmp_path: Path, command: str, limit: int
) -> None:
    """ "Full disk with an old output present leaves a .part behind for batch and batch
    --example" (the file-size limit: the state file is 30 kB, the results 70 kB): one line,
    the old file kept, no temporary file, no directory made for a new one (the old file, then
    a new one in new directories)."""
    build, _ = WRITERS[command]
    states = _states(tmp_path)
    old = tmp_path / "o" / "old.h5"
    old.parent.mkdir()
    old.write_bytes(OLD)
    target = old if limit < 10_000 else tmp_path / "o" / "new" / "deeper" / "r.h5"
    result = run_process(*build(str(target), states), preexec=_file_size_limit(limit))
    assert result.returncode == 2, result.stderr
    assert _one_line(result.stderr) == f"Error: no space left writing {target}"
    assert listing(tmp_path / "o") == ["old.h5"] and old.read_bytes() == OLD


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A tmpfs of 1 MiB mounted for the test: a real file system that fills up (root only)."""
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("a real full disk is a tmpfs mounted for the test: needs root and mount(8)")
    where = tmp_path / "disk"
    where.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1m", "tetherdrag-test", str(where)],
        capture_output=True,
        text=True,
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def _fill(disk: Path, free: int) -> None:
    """Fill ``disk`` to the last byte, then free ``free`` bytes (tmpfs counts 4 KiB pages)."""
    filler = disk / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        while True:
            os.write(fd, b"\0" * 4096)
    except OSError:
        pass
    finally:
        os.close(fd)
    os.truncate(filler, max(0, filler.stat().st_size - free))


#: The writers and the space left on the disk: none, and 12 kB where the output is larger (the
#: CSV of two rows is 0.6 kB, the JUnit report 2.4 kB; the others 30 to 260 kB).
FULL_DISKS = [(c, 0) for c in sorted(WRITERS)] + [
    (c, 12_288) for c in sorted(WRITERS) if c not in ("convergence --csv", "validate --junit")
]


@pytest.mark.parametrize(("command", "free"), FULL_DISKS)
def test_class_full_disk_keeps_the_old_output_and_leaves_nothing(
    small_disk: Path, command: str, free: int
) -> None:
    """ "export on a full disk [...] replaces the good file with a truncated one (16384 bytes
    that casadi.Function.load refuses; 0 bytes on a full tmpfs)"; "Full disk with an old output
    present leaves a .part behind for batch and batch --example": every writer on a real full
    disk (and on one that fills during the write) is one line, keeps the old file, leaves
    nothing (no temporary file, no directory made for the output)."""
    _needs(command)
    build, suffix = WRITERS[command]
    states = _states(small_disk.parent)
    old = small_disk / f"old{suffix}"
    old.write_bytes(OLD)
    _fill(small_disk, free)
    for target in (old, small_disk / "new" / f"r{suffix}")[: 2 if free == 0 else 1]:
        args = build(str(target), states)
        if command.startswith("batch"):  # a full disk ends batch by os._exit: a process of its own
            process = run_process(*args)
            code, stderr = process.returncode, process.stderr
        else:
            result = run(*args)
            code, stderr = result.exit_code, result.stderr
        assert code == 2, stderr
        line = _one_line(stderr)
        assert "no space left writing" in line and str(target) in line, line
        assert listing(small_disk) == ["filler", old.name] and old.read_bytes() == OLD


# --- links and aliases --------------------------------------------------------------------------


def _elsewhere() -> Path:
    """A folder on another file system than the tests' temporary files (/dev/shm, a tmpfs)."""
    shm = Path("/dev/shm")
    if not shm.is_dir() or not os.access(shm, os.W_OK):
        pytest.skip("needs /dev/shm, a file system of its own")
    return shm


@pytest.mark.parametrize("command", ["batch --out", "convergence --csv", "validate --junit", "export --out"])
def test_class_output_through_a_symlink_to_another_file_system_replaces_the_link(
    tmp_path: Path, command: str
) -> None:
    """ "export --out a symlink to another file system" (a traceback): an output that is a
    symbolic link is replaced by the file, atomically in the link's directory; what the link
    pointed to (here on another file system) is left as it was."""
    _needs(command)
    build, suffix = WRITERS[command]
    states = _states(tmp_path)
    shm = _elsewhere()
    target = shm / f"tetherdrag-{os.getpid()}-{tmp_path.name}{suffix}"
    target.write_bytes(OLD)
    try:
        if os.stat(shm).st_dev == os.stat(tmp_path).st_dev:
            pytest.skip("/dev/shm is on the same file system here")
        link = tmp_path / f"link{suffix}"
        link.symlink_to(target)
        result = run(*build(str(link), states))
        assert result.exit_code == 0, result.output
        assert not link.is_symlink() and link.is_file() and link.read_bytes() != OLD
        assert target.read_bytes() == OLD
    finally:
        target.unlink()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".part")]


@pytest.mark.parametrize(
    ("pointed", "message"),
    [("dir", "is a directory"), ("/dev/null", "not a regular file"), ("input", "same file as the input")],
)
def test_class_output_link_judged_by_what_it_points_to(tmp_path: Path, pointed: str, message: str) -> None:
    """The outputs through links: a link to a directory, to a special file or to an input is
    refused in one line before anything is computed (what it points to is what the user named)."""
    case = tmp_path / "case.toml"
    shutil.copy(CASE, case)
    (tmp_path / "dir").mkdir()
    link = tmp_path / "link.png"
    link.symlink_to({"dir": tmp_path / "dir", "/dev/null": Path("/dev/null"), "input": case}[pointed])
    result = run("convergence", str(case), "--sweep", "1..2", "--plot", str(link))
    assert result.exit_code == 2 and result.stdout == ""
    assert message in _one_line(result.stderr)
    assert case.read_bytes() == CASE.read_bytes()


def _spellings(path: Path) -> dict[str, Path]:
    """Other names of ``path``: a relative spelling through '..', a symbolic and a hard link."""
    (path.parent / "sub").mkdir(exist_ok=True)
    link, hard = path.with_name(f"link-{path.name}"), path.with_name(f"hard-{path.name}")
    link.symlink_to(path.name)
    os.link(path, hard)
    return {"relative": path.parent / "sub" / ".." / path.name, "symlink": link, "hard link": hard}


# An output option over an input named as the output would be: the case named X.png, and the
# files --plot-dir writes (named after the case, or the segment) being the input itself.
ALIASES: dict[str, tuple[str, Callable[[Path, Path], list[str]]]] = {
    "convergence --plot over its case": (
        "X.png",
        lambda case, o: ["convergence", str(case), "--sweep", "1..2", "--plot", str(o)],
    ),
    "cd --plot over its case": ("X.png", lambda case, o: ["cd", "--case", str(case), "--plot", str(o)]),
    "convergence --csv over its case": (
        "X.csv",
        lambda case, o: ["convergence", str(case), "--sweep", "1..2", "--csv", str(o)],
    ),
    "convergence --plot-dir over its case": (
        "crosswind-main-tether.png",
        lambda case, o: ["convergence", str(case), "--sweep", "1..2", "--plot-dir", str(o.parent)],
    ),
    "trajectory --plot-dir over its case": (
        "segment-10-forces.png",
        lambda case, o: ["trajectory", str(EXPORT), "--case", str(case), "--plot-dir", str(o.parent)],
    ),
    "trajectory --out over its case": (
        "X.h5",
        lambda case, o: ["trajectory", str(EXPORT), "--case", str(case), "--out", str(o)],
    ),
    "validate --junit over its case": ("X.xml", lambda case, o: ["validate", str(case), "--junit", str(o)]),
}


@pytest.mark.parametrize("command", sorted(ALIASES))
def test_class_output_equal_to_any_input_is_refused_before_computing(tmp_path: Path, command: str) -> None:
    """ "convergence --plot X.png where the case file itself is named X.png overwrote the case
    (exit 0)": an output that is an input by any name (the same path, spelt through '..', a
    symbolic or a hard link; a file --plot-dir would write) is one line before any work."""
    name, build = ALIASES[command]
    template = TEMPLATE if command.startswith("trajectory") else CASE
    case = tmp_path / name
    shutil.copy(template, case)
    for kind, alias in {"same path": case, **_spellings(case)}.items():
        if "--plot-dir" in command and kind != "same path":
            continue  # the folder's file is the case itself
        result = run(*build(case, alias))
        assert result.exit_code == 2 and result.stdout == "", (kind, result.output)
        line = _one_line(result.stderr)
        assert "same file as the input" in line or "unknown plot format" in line, (kind, line)
    assert case.read_bytes() == template.read_bytes()
