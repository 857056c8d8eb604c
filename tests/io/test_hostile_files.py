"""Issue 26, hostile files: what a reader's error message quotes, and what it refuses to read.

The readers (case files, wind CSV files, awebox exports, through ``io/inputs.py``) refuse what
is not a regular file of data by its kind, before reading: a FIFO (without blocking), a socket,
a directory, a device, a file of the kernel's /proc or /sys (``/proc/self/environ`` holds the
process's environment, tokens included). A message names the file, the key and the line, and
quotes an input's text only as a bounded, sanitised excerpt (``errors.excerpt``): never the
contents of a file that is not a table.
"""

from __future__ import annotations

import os
import re
import socket
import sys
from pathlib import Path

import pytest
from conftest import CASES, run_process
from input_files import write_export

from tetherdrag_cli.errors import InputError
from tetherdrag_cli.io import inputs
from tetherdrag_cli.io.awebox_csv import read_awebox_csv
from tetherdrag_cli.io.case import load_case

#: Longest case name (io/case.py's MAX_NAME_CHARS, as docs/case-format.md gives it).
MAX_NAME_CHARS = 200

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc and /sys are Linux's")

#: A case in a table wind read from ``FILE`` (replaced by each test).
TABLE_CASE = (CASES / "table-wind-main-tether.toml").read_text()
#: The same, its wind file named by its absolute path (the case may be written anywhere).
TABLE_CASE_ANYWHERE = TABLE_CASE.replace("profiles/", f"{CASES}/profiles/")
#: Text that a file which is no wind table may hold, and fragments of it no message may quote.
NOT_TABLES = {
    "passwd": ("root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1::/usr/sbin:/sbin/nologin\n", "root:x"),
    "environment": ("API_TOKEN=tok-5ecret-4fa1\0HOME=/root\0", "5ecret"),
    "key": ("-----BEGIN OPENSSH PRIVATE KEY-----\nb3BlbnNzaC1rZXktdjEAAAAA\n", "b3BlbnNz"),
    "one word": ("GITHUB_TOKEN_ghp_k3yk3yk3y\n", "k3yk3y"),
}


def wind_case(tmp_path: Path, wind_file: str | Path) -> Path:
    """The table-wind case with ``[wind] file`` pointing at ``wind_file``."""
    path = tmp_path / "case.toml"
    path.write_text(TABLE_CASE.replace("profiles/log-law-5ms-z0-0.1.csv", str(wind_file)))
    return path


def refusal(path: Path) -> str:
    with pytest.raises(InputError) as info:
        load_case(path)
    message = str(info.value)
    assert "\n" not in message
    return message


@pytest.mark.parametrize("kind", NOT_TABLES)
def test_class_a_wind_file_that_is_not_a_table_is_never_quoted(tmp_path: Path, kind: str) -> None:
    """Issue 26: "An error message quotes what a `[wind] file` points to: `file = "/etc/passwd"`
    prints `got 'root:x:0:0:root:/root:/bin/bash'` [...] Quote the key, the line number and the
    problem, never the contents of a file that is not a table." """
    text, secret = NOT_TABLES[kind]
    (tmp_path / "wind.csv").write_text(text)
    message = refusal(wind_case(tmp_path, "wind.csv"))
    assert secret not in message
    assert message.startswith(
        f"{tmp_path}/case.toml: [wind] file: {tmp_path}/wind.csv: row 1: header must be"
    )
    assert message.endswith("not a header of column names (1 field(s)): not a wind table")


def test_class_a_wrong_header_of_a_table_is_quoted(tmp_path: Path) -> None:
    """Issue 26: a table's own header (column names) is still quoted, so a misspelt column is
    found at once; a data cell only as a bounded excerpt, its escapes shown escaped."""
    (tmp_path / "wind.csv").write_text("height,sped\n0,1\n10,2\n")
    assert refusal(wind_case(tmp_path, "wind.csv")).endswith("row 1: header must be 'height,speed' or "
                                                          "'height,wind_x,wind_y,wind_z', got 'height,sped'")  # fmt: skip
    (tmp_path / "wind.csv").write_text(f"height,speed\n0,1\n10,2\x1b[2J{'9' * 100_000}\n")
    message = refusal(wind_case(tmp_path, "wind.csv"))
    assert re.search(
        r"row 3: speed: must be a number, got '2\\x1b\[2J9+\.\.\.' \(100005 characters\)$", message
    )
    assert len(message) < 300 and "\x1b" not in message


def test_class_a_csv_cell_of_200000_characters_is_one_line(tmp_path: Path) -> None:
    """Issue 26: "a CSV cell of 200,000 characters" ends in a traceback (the csv module's field
    limit); it is one line naming the file, the key and the row, in a wind file and an export."""
    (tmp_path / "wind.csv").write_text(f"height,speed\n0,1\n10,{'7' * 200_000}\n")
    assert refusal(wind_case(tmp_path, "wind.csv")).endswith(
        "wind.csv: row 3: not a CSV row (field larger than field limit (131072))"
    )
    cells = {"time": ["0.0", "1.0"], "x_q10_0": ["1" * 100_000, "2"]}
    write_export(tmp_path / "export.csv", cells)
    with pytest.raises(InputError) as info:
        read_awebox_csv(tmp_path / "export.csv")
    assert len(str(info.value)) < 300


def test_class_awebox_cells_are_quoted_as_bounded_excerpts(tmp_path: Path) -> None:
    """Issue 26: no error message of any reader (awebox CSV included) quotes more than a bounded,
    sanitised excerpt of content."""
    cells = {"time": ["0.0", "1.0"], "x_q10_0": ["1", "bad\x1b]0;x\x07" + "y" * 50]}
    write_export(tmp_path / "export.csv", cells)
    with pytest.raises(InputError, match=r"column x_q10_0, row 3: not a number: 'bad\\x1b\]0;x\\x07y+\.\.\.' "
                                         r"\(59 characters\)$"):  # fmt: skip
        read_awebox_csv(tmp_path / "export.csv")
    # A cell longer than any number (100 characters) is refused by its length, nothing quoted.
    cells["x_q10_0"][1] = "bad\x1b]0;x\x07" + "y" * 5000
    write_export(tmp_path / "export.csv", cells)
    with pytest.raises(
        InputError, match=r"column x_q10_0, row 3: a cell of 5009 characters \(a number takes at most 100\)$"
    ):
        read_awebox_csv(tmp_path / "export.csv")


@linux_only
@pytest.mark.parametrize(
    "target", ["/proc/self/environ", "/proc/self/status", "/sys/kernel/mm/transparent_hugepage/enabled"]
)
def test_class_kernel_files_are_refused_by_kind(tmp_path: Path, target: str) -> None:
    """Issue 26: "`file = "/proc/self/environ"` under `validate --junit` puts the whole process
    environment, tokens included, on stderr and into the JUnit XML"; special files (/proc, /dev,
    ...) as a data file are refused by kind before reading."""
    if not Path(target).exists():
        pytest.skip(f"no {target} here")
    folder = target.split("/")[1]
    assert refusal(wind_case(tmp_path, target)).endswith(f"[wind] file: {target}: a file of the kernel's /{folder}, "
                                                         "not a CSV file")  # fmt: skip
    for reader in (load_case, read_awebox_csv):
        with pytest.raises(InputError, match=rf"^{target}: a file of the kernel's /{folder}, not an? "):
            reader(target)  # type: ignore[operator]
    link = tmp_path / "innocent.csv"
    link.symlink_to(target)
    assert refusal(wind_case(tmp_path, link)).endswith(f"a file of the kernel's /{folder}, not a CSV file")


@linux_only
def test_class_the_environment_reaches_no_report(tmp_path: Path) -> None:
    """Issue 26: `file = "/proc/self/environ"` under `validate --junit`: no token on stderr or in
    the JUnit XML (a CI artifact); one line naming the case file and the key, exit code 2."""
    case = wind_case(tmp_path, "/proc/self/environ")
    report = tmp_path / "report.xml"
    token = "tok-3c6b2e91-not-for-ci-logs"
    result = run_process("validate", case, "--junit", report, env={"TETHERDRAG_TEST_TOKEN": token})
    assert result.returncode == 2
    assert token not in result.stdout + result.stderr + report.read_text()
    (line,) = [x for x in result.stderr.splitlines() if x.startswith("Error:")]
    assert (
        line
        == f"Error: {case}: [wind] file: /proc/self/environ: a file of the kernel's /proc, not a CSV file"
    )


def test_class_special_files_as_a_wind_file_are_refused_without_blocking(tmp_path: Path) -> None:
    """Issue 26: special files (/proc, /dev, FIFOs, directories, sockets) as a data file are
    refused by kind before reading (a FIFO must not hang)."""
    os.mkfifo(tmp_path / "fifo.csv")
    (tmp_path / "folder.csv").mkdir()
    with socket.socket(socket.AF_UNIX) as server:
        server.bind(str(tmp_path / "socket.csv"))
        for name, why in (
            ("fifo.csv", "not a regular file (a FIFO), not a CSV file"),
            ("socket.csv", "not a regular file (a socket), not a CSV file"),
            ("folder.csv", "is a directory, not a CSV file"),
            ("/dev/zero", "not a regular file (a character device), not a CSV file"),
            ("nul\0.csv", "not a file name (holds a NUL character), not a CSV file"),
        ):
            assert refusal(wind_case(tmp_path, name.replace("\0", "\\u0000"))).endswith(f": {why}"), name


@linux_only
def test_class_a_file_whose_bytes_differ_from_its_size_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 26 (special files as a data file are refused): a "regular" file whose size says 0 or
    4096 whatever it holds (a pseudo file system the kind check does not know, like a cgroup
    file) is refused after the read, its bytes never quoted. /proc/self/status stands in for
    one, with the check that knows /proc left out."""
    monkeypatch.setattr(inputs, "PSEUDO_FILE_SYSTEMS", ())
    with pytest.raises(InputError, match=r"^/proc/self/status: not a file of stored data: 0 bytes by its size, "
                                         r"\d+ read \(a file of the kernel, or one being written\), not a case file$"):  # fmt: skip
        load_case("/proc/self/status")


def test_class_toml_strings_are_quoted_bounded_and_escaped(tmp_path: Path) -> None:
    """Issue 26: every string from a file (keys, values) reaches a message through one
    sanitiser and as a bounded excerpt; a case `name` is a label of at most 200 characters."""
    path = tmp_path / "case.toml"
    path.write_text(
        TABLE_CASE_ANYWHERE.replace('profile = "table"', f'profile = "tab\\u001b[2J{"l" * 100_000}"')
    )
    message = refusal(path)
    assert message.startswith(f"{path}: [wind] profile: unknown value 'tab\\x1b[2Jlll")
    assert "...' (100007 characters); expected one of" in message and len(message) < 400
    named = 'name = "table-wind-main-tether"'
    path.write_text(TABLE_CASE_ANYWHERE.replace(named, f'name = "{"n" * (MAX_NAME_CHARS + 1)}"'))
    assert refusal(path) == f"{path}: name: must be at most 200 characters (a label), got 201"
    path.write_text(TABLE_CASE_ANYWHERE.replace(named, f'name = "{"n" * MAX_NAME_CHARS}"'))
    assert load_case(path).name == "n" * MAX_NAME_CHARS


def test_class_an_error_line_is_bounded_whatever_a_key_holds(tmp_path: Path) -> None:
    """Issue 26: no error message quotes more than a bounded, sanitised excerpt: an unknown key of
    100,000 characters with escapes (TOML allows any quoted key) is one short line."""
    path = tmp_path / "case.toml"
    key = "\\u001b]0;t\\u0007" + "k" * 100_000
    path.write_text(TABLE_CASE_ANYWHERE.replace("[wind]\n", f'[wind]\n"{key}" = 1\n'))
    message = refusal(path)
    assert message.startswith(f"{path}: [wind] \\x1b]0;t\\x07kkk") and len(message) < 400
    assert "\x1b" not in message and "\x07" not in message
