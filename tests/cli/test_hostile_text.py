"""Issue 26, hostile text: what a case name, a key or a file name holds reaches no terminal,
table, figure or report raw.

Every string from a file or the command line is shown through one sanitiser
(``tetherdrag_cli.errors.printable``: control and format characters as their escape text) on
its way out: the consoles of ``commands/console.py`` (no rich markup, no emoji codes, no raw
control character), every error line, the figures (no mathtext), the JUnit report (XML 1.0
text), the CSV tables. And ``validate``'s folder walk reports every folder and file it cannot
search or read, in one line each, instead of a traceback or a silent skip.
"""

from __future__ import annotations

import json
import os
import socket
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import CASES, run, run_process, write

EXAMPLE = (CASES / "note-worked-example.toml").read_text()

#: Terminal escapes (clear the screen, a bell, an OSC title), a carriage return, a line break,
#: the right-to-left override and a C1 control: none may reach a terminal raw.
ESCAPES = "x\u001b[2Jcleared\u0007\u001b]0;title\u0007\r\nnext\u202e\u009b"
RAW = ("\x1b", "\x07", "\r", "\u202e", "\x9b")
#: Rich markup, an emoji code and a link: shown as written.
MARKUP = ("[/]", "[bold red]x[/bold red]", ":smile: [link=file:///etc/passwd]y[/link]", "[")


def case_named(tmp_path: Path, name: str, file_name: str = "case.toml") -> Path:
    """The worked example under another ``name`` (a TOML basic string: escapes as \\uXXXX)."""
    escaped = "".join(c if c.isprintable() and c not in '"\\' else f"\\u{ord(c):04x}" for c in name)
    path = tmp_path / file_name
    path.write_text(EXAMPLE.replace('name = "note-worked-example"', f'name = "{escaped}"'))
    return path


#: Each command that shows a case name, with the options that keep it short.
COMMANDS = {
    "evaluate": ("evaluate",),
    "check": ("check",),
    "convergence": ("convergence", "-s", "1,2,4"),
    "validate": ("validate",),
}


def _run_command(command: str, case: Path) -> tuple[int, str, str]:
    if command == "cd":
        result = run("cd", "--case", str(case))
    else:
        result = run(*COMMANDS[command], str(case))
    return result.exit_code, result.stdout, result.stderr


@pytest.mark.parametrize("command", [*COMMANDS, "cd"])
def test_class_control_characters_of_a_case_name_are_shown_escaped(tmp_path: Path, command: str) -> None:
    """Issue 26: "Terminal escapes in a case name (name = "x\\u001b[2Jcleared") reach the terminal
    raw from evaluate, check and convergence (validate escapes them)." """
    code, stdout, stderr = _run_command(command, case_named(tmp_path, ESCAPES))
    assert code == 0, stderr
    for raw in RAW:
        assert raw not in stdout + stderr, (raw, stdout)
    if command != "validate":  # validate's table shows the file, not the name
        # the whole name on one line: its line break is the text \n too
        assert "x\\x1b[2Jcleared\\x07\\x1b]0;title\\x07\\r\\nnext\\u202e\\x9b" in stdout


@pytest.mark.parametrize("command", [*COMMANDS, "cd"])
@pytest.mark.parametrize("name", MARKUP)
def test_class_rich_markup_in_a_case_name_is_shown_as_written(
    tmp_path: Path, command: str, name: str
) -> None:
    """Issue 26: "a case `name` with rich markup (`[/]`)" ends in a traceback; every string from a
    file reaches the terminal through one sanitiser, rich markup never interpreted."""
    code, stdout, stderr = _run_command(command, case_named(tmp_path, name))
    assert code == 0, stderr
    assert "Traceback" not in stderr and "MarkupError" not in stderr
    if command != "validate":
        assert name in stdout  # as written: no markup applied, no emoji, no link


def test_class_keys_and_values_from_a_file_are_one_printable_line(tmp_path: Path) -> None:
    """Issue 26: every string from a file (case name, file names, dataset names, CSV headers,
    keys) that reaches the terminal goes through one sanitiser: an unknown key that holds
    escapes and a line break, and a value of 1 MB, are one bounded, printable line."""
    for extra, needle in (
        ('"\\u001b[2J\\nkey" = 1', "[wind] \\x1b[2J\\nkey: unknown key"),
        (f'profile = "{"z" * 1_000_000}"', "[wind] profile: unknown value 'zzz"),
    ):
        text = EXAMPLE.replace('profile = "uniform"\n', "" if "profile" in extra else 'profile = "uniform"\n')
        path = tmp_path / "case.toml"
        path.write_text(text.replace("[wind]\n", f"[wind]\n{extra}\n"))
        result = run("evaluate", str(path))
        assert result.exit_code == 2
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0], lines
        assert len(lines[0]) < 400 and "\x1b" not in lines[0]


def test_class_file_names_on_the_command_line_are_shown_escaped(tmp_path: Path) -> None:
    """Issue 26: "Include file NAMES with escapes/newlines given on the command line": in the
    warnings, the messages, the "wrote" lines and the tables."""
    weird = "n\u001b[2J\nx\u202e"
    case = tmp_path / f"{weird}.toml"
    case.write_text(EXAMPLE)  # a real file: its name is a path, not TOML text
    csv_out = tmp_path / f"out{weird}.csv"
    result = run("convergence", str(case), "-s", "1,2", "--csv", str(csv_out))
    assert result.exit_code == 0, result.stderr
    lines = result.stderr.strip().splitlines()
    # every line is a whole message: a warning naming the file, or "wrote" the CSV
    assert all(line.startswith(("warning: ", "wrote ")) for line in lines), lines
    assert any("n\\x1b[2J\\nx\\u202e.toml" in line for line in lines)
    assert lines[-1].endswith("outn\\x1b[2J\\nx\\u202e.csv")
    for raw in RAW:
        assert raw not in result.stdout + result.stderr
    missing = run("evaluate", str(tmp_path / "gone\u001b[2J\u0007.toml"))
    assert missing.exit_code == 2 and missing.stderr.count("\n") == 1
    assert "gone\\x1b[2J\\x07.toml: file not found" in missing.stderr
    table = run("validate", str(case))
    assert "n\\x1b[2J\\nx\\u202e.toml" in table.stdout and "\x1b" not in table.stdout


def test_class_an_undecodable_file_name_is_shown_by_its_escape(tmp_path: Path) -> None:
    """Issue 26: file names given on the command line reach the terminal through the sanitiser;
    a name that is not UTF-8 (byte 0xff, a lone surrogate in Python) is printed as ``\\udcff``
    on stdout (a table) and written in the files' attributes, never a UnicodeEncodeError."""
    name = os.fsdecode(b"case\xff.toml")
    (tmp_path / name).write_text(EXAMPLE)
    result = run_process("validate", name, cwd=tmp_path, env={"PYTHONIOENCODING": "utf-8"})
    assert result.returncode == 0, result.stderr
    assert "case\\udcff.toml" in result.stdout and "Traceback" not in result.stderr
    out = os.fsdecode(b"t\xff.h5")
    traj = run_process(
        "trajectory", CASES.parent / "tests" / "data" / "awebox-single-kite.csv", "--case", name,
        "--out", out, cwd=tmp_path, env={"PYTHONIOENCODING": "utf-8"},
    )  # fmt: skip
    assert traj.returncode == 0, traj.stderr
    assert traj.stderr.strip().splitlines()[-1] == "wrote t\\udcff.h5"


@pytest.mark.parametrize("name", ["a $\\frac$ b", "x\u001b[2J\u0007y"])
def test_class_figure_titles_from_a_file_are_text_not_mathtext(tmp_path: Path, name: str) -> None:
    """Issue 26: every string from a file that reaches a figure title goes through one sanitiser:
    a case name with a '$' is no mathtext (a parse error ended the drawing in a traceback), its
    control characters no missing glyphs."""
    case = case_named(tmp_path, name)
    for args, figure in (
        (("convergence", str(case), "-s", "1,2,4", "--plot"), tmp_path / "conv.png"),
        (("cd", "--case", str(case), "--plot"), tmp_path / "cd.png"),
    ):
        result = run(*args, str(figure))
        assert result.exit_code == 0, result.stderr
        assert "Traceback" not in result.stderr and "Glyph" not in result.stderr
        assert figure.read_bytes().startswith(b"\x89PNG")


def _xml_char(c: str) -> bool:
    """XML 1.0's ``Char`` production."""
    n = ord(c)
    return n in (0x9, 0xA, 0xD) or 0x20 <= n <= 0xD7FF or 0xE000 <= n <= 0xFFFD or 0x10000 <= n <= 0x10FFFF


def test_class_a_junit_report_is_valid_xml_1_0(tmp_path: Path) -> None:
    """Issue 26: "A JUnit report carries control characters from a case name unescaped (invalid
    XML 1.0)." Every text and attribute, of a passing case, a case that cannot be read and a
    folder, parses with xml.etree and holds only characters of XML's Char production."""
    good = case_named(tmp_path, "n\u0001\u0008\u000b\u000c\u001b[2J\ufffe end")
    bad = tmp_path / "bad\u0002\u001b.toml"
    bad.write_text(EXAMPLE.replace("[wind]\n", '[wind]\n"\\u0003\\u001b" = 1\n'))
    report = tmp_path / "report.xml"
    result = run("validate", str(good), str(bad), "--junit", str(report))
    assert result.exit_code == 2, result.stderr
    root = ET.parse(report).getroot()  # raises on a character XML 1.0 does not allow
    texts = [t for e in root.iter() for t in (e.text or "", *e.attrib.values())]
    assert all(_xml_char(c) for t in texts for c in t)
    values = {p.get("value") for p in root.iter("property")}
    assert "n\\x01\\x08\\x0b\\x0c\\x1b[2J\\ufffe end" in values
    assert any("\\x03\\x1b: unknown key" in (e.get("message") or "") for e in root.iter("error"))


# --- validate's folder walk ------------------------------------------------------------------


@pytest.fixture
def deep_folder(tmp_path: Path) -> Iterator[Path]:
    """A folder 1100 levels deep (``d/d/d/...``) with a case file at the bottom, made and
    removed one level at a time through directory descriptors (shutil.rmtree recurses). In
    /dev/shm where there is one: removing 1100 folders takes ext4 about 4 s, tmpfs 3 ms."""
    shm = Path("/dev/shm")
    base = Path(tempfile.mkdtemp(dir=shm)) if shm.is_dir() and os.access(shm, os.W_OK) else tmp_path
    root = base / "deep"
    root.mkdir()
    fd = os.open(root, os.O_RDONLY)
    for _ in range(1100):
        os.mkdir("d", dir_fd=fd)
        below = os.open("d", os.O_RDONLY, dir_fd=fd)
        os.close(fd)
        fd = below
    with open(os.open("case.toml", os.O_WRONLY | os.O_CREAT, 0o644, dir_fd=fd), "w") as handle:
        handle.write(EXAMPLE)
    try:
        yield root
    finally:
        os.unlink("case.toml", dir_fd=fd)
        for _ in range(1100):
            parent = os.open("..", os.O_RDONLY, dir_fd=fd)
            os.close(fd)
            os.rmdir("d", dir_fd=parent)
            fd = parent
        os.close(fd)
        root.rmdir()
        if base != tmp_path:
            base.rmdir()


def _errors(stderr: str) -> list[str]:
    return [line for line in stderr.strip().splitlines() if not line.startswith("warning:")]


def test_class_a_folder_too_deep_is_one_line(deep_folder: Path) -> None:
    """Issue 26: "a folder 1100 levels deep to `validate`" ends in a traceback (RecursionError);
    the walk is iterative, with a documented depth (32 levels), and what is below is one line."""
    result = run("validate", str(deep_folder), "--json")
    assert result.exit_code == 2
    (line,) = _errors(result.stderr)
    assert line.startswith(f"Error: {deep_folder}/d/d/") and "more than 32 levels of folders" in line
    assert json.loads(result.stdout)["tests"]["errored"] == 1


def test_class_special_files_named_toml_in_a_folder_are_reported(tmp_path: Path) -> None:
    """Issue 26: "`validate` on a folder holding a FIFO named `*.toml` exits 0 (skipped
    silently)." A FIFO, a socket and a folder link loop are each one line; the good case still
    runs; the exit code is 2."""
    folder = tmp_path / "cases"
    (folder / "sub").mkdir(parents=True)
    (folder / "good.toml").write_text(EXAMPLE)
    os.mkfifo(folder / "fifo.toml")
    with socket.socket(socket.AF_UNIX) as server:
        server.bind(str(folder / "sub" / "socket.toml"))
        (folder / "sub" / "loop").symlink_to("..")
        result = run("validate", str(folder))
    assert result.exit_code == 2
    errors = _errors(result.stderr)
    assert sorted(errors) == [
        f"Error: {folder}/fifo.toml: not a regular file (a FIFO), not a case file",
        f"Error: {folder}/sub/loop: a link to a folder above it (a loop): not searched again",
        f"Error: {folder}/sub/socket.toml: not a regular file (a socket), not a case file",
    ]
    assert "5 passed, 0 failed, 3 errored" in result.stdout


def test_class_a_case_file_link_loop_given_to_validate_is_one_line(tmp_path: Path) -> None:
    """Issue 26 (validate's folder walk, found in the integrator's hostile round): a case-file
    argument that is a link to itself (a loop) or a link in a folder loop was a traceback
    (pathlib's ``RuntimeError: Symlink loop``); it is one errored line, exit code 2, the good
    case still run."""
    (tmp_path / "loop.toml").symlink_to("loop.toml")
    (tmp_path / "a.toml").symlink_to("b.toml")
    (tmp_path / "b.toml").symlink_to("a.toml")
    good = write(tmp_path, EXAMPLE, "good.toml")
    result = run("validate", str(tmp_path / "loop.toml"), str(tmp_path / "a.toml"), good)
    assert result.exit_code == 2 and "Traceback" not in result.output
    errors = _errors(result.stderr)
    assert len(errors) == 2 and all("cannot read (Too many levels of symbolic links)" in e for e in errors), (
        errors
    )
    assert "0 failed, 2 errored" in result.stdout


def test_class_an_unreadable_folder_is_reported(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 26 (validate's folder walk): an unreadable subfolder is reported in one line and
    the exit code is 2, never 0 with its case files skipped. (Root reads every folder, so the
    refusal is the operating system's, raised by os.scandir here.)"""
    folder = tmp_path / "cases"
    (folder / "locked").mkdir(parents=True)
    (folder / "locked" / "hidden-case.toml").write_text(EXAMPLE)
    (folder / "good.toml").write_text(EXAMPLE)
    real_scandir = os.scandir

    def scandir(path: object = ".") -> object:
        if Path(str(path)).name == "locked":
            raise PermissionError(13, os.strerror(13), str(path))
        return real_scandir(path)  # type: ignore[arg-type]

    monkeypatch.setattr(os, "scandir", scandir)
    result = run("validate", str(folder))
    assert result.exit_code == 2
    assert _errors(result.stderr) == [
        f"Error: {folder}/locked: cannot search this folder (Permission denied)"
    ]


def test_class_a_progress_label_from_a_case_name_is_shown_as_written(monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 26: "a case `name` with rich markup (`[/]`)" ends in a traceback: also in the label of
    convergence's progress bar on a terminal (rich's progress columns read markup)."""
    import io

    from tetherdrag_cli.commands import console, convergence_report

    screen = io.StringIO()
    terminal = console.make_console(stderr=True).__class__(file=screen, force_terminal=True, width=100)
    monkeypatch.setattr(console, "make_console", lambda stderr=False: terminal)
    monkeypatch.setattr(convergence_report, "PROGRESS_DELAY", 0.0)
    with convergence_report.LazyProgress.shown(2, True) as progress:
        assert progress is not None
        step = progress("[/] x\u001b[2J")
        step(1, 2)
        step(2, 2)
    assert "[/] x\\x1b[2J" in screen.getvalue()


def _strings(value: object) -> list[str]:
    if isinstance(value, str):
        return [value]
    if isinstance(value, dict):
        return [s for k, v in value.items() for s in (*_strings(k), *_strings(v))]
    if isinstance(value, list):
        return [s for v in value for s in _strings(v)]
    return []


@pytest.mark.parametrize("command", ["evaluate", "check", "validate"])
def test_class_json_strings_from_a_file_are_printable(tmp_path: Path, command: str) -> None:
    """Issue 26: every string from a file (case name, file names, ...) that reaches JSON goes
    through the one sanitiser: every string of the JSON printable, the name as its escapes."""
    case = case_named(tmp_path, ESCAPES, file_name="case\u001b[1m.toml")
    result = run(command, str(case), "--json")
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    strings = _strings(data)
    assert all(s.isprintable() for s in strings)
    assert f"{tmp_path}/case\\x1b[1m.toml" in strings
    if command != "validate":
        assert "x\\x1b[2Jcleared\\x07\\x1b]0;title\\x07\\r\\nnext\\u202e\\x9b" in strings
