"""Reading a text input (io/inputs.py) in this process: every kind of file it refuses.

The command-line tests (tests/cli/test_input_honesty.py, tests/io/test_batch_inputs.py) show the
same refusals through a process of their own; here each branch is reached directly. The
expected messages are the forms the module documents (``not a regular file (kind), not what``,
``too large (...)``, ``cannot read (reason)``, ``not UTF-8 text (reason at byte N)``); each
reason is the operating system's text for its error number (``os.strerror``) or Python's for
the decoding error, and the kinds are those of :mod:`stat`'s file types.
"""

from __future__ import annotations

import errno
import os
import stat
import sys
from pathlib import Path

import pytest

from tetherdrag_cli.errors import InputError
from tetherdrag_cli.io import inputs
from tetherdrag_cli.io.inputs import MAX_CASE_BYTES, read_input_bytes, read_input_text

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc is Linux's")


def test_a_fifo_without_a_writer_is_refused_without_blocking(tmp_path: Path) -> None:
    # O_NONBLOCK: opening a FIFO's reading end returns at once, and fstat names it.
    fifo = tmp_path / "case.toml"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match=r"case\.toml: not a regular file \(a FIFO\), not a case file$"):
        read_input_bytes(fifo, "a case file", MAX_CASE_BYTES)


@pytest.mark.parametrize(
    ("mode", "kind"),
    [
        (stat.S_IFIFO, "a FIFO"),
        (stat.S_IFCHR, "a character device"),
        (stat.S_IFBLK, "a block device"),
        (stat.S_IFSOCK, "a socket"),
        (stat.S_IFLNK, "not a file"),  # fstat never gives a link: the catch-all
    ],
)
def test_every_kind_of_file_is_named(mode: int, kind: str) -> None:
    # A block device or a socket cannot be opened here as a test runs (no device; a socket
    # refuses open with ENXIO), so the naming of the kinds is held directly.
    assert inputs.file_kind(mode | 0o644) == kind


@linux_only
def test_a_file_that_grows_while_read_is_too_large(monkeypatch: pytest.MonkeyPatch) -> None:
    # /proc files are regular with st_size 0, so only the read finds the ~1 kB of the status.
    # They are refused by their kind first (tests/io/test_hostile_files.py); with that check
    # left out here, the read's own bound is what is tested.
    monkeypatch.setattr(inputs, "PSEUDO_FILE_SYSTEMS", ())
    with pytest.raises(InputError, match=r"too large \(more than 10 bytes for a wind file\)$"):
        read_input_bytes("/proc/self/status", "a wind file", 10)


@linux_only
def test_a_read_error_is_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    # Reading /proc/self/mem at offset 0 (an unmapped address) fails with EIO (the kind check
    # that refuses /proc left out, as above).
    monkeypatch.setattr(inputs, "PSEUDO_FILE_SYSTEMS", ())
    reason = os.strerror(errno.EIO)
    with pytest.raises(InputError, match=rf"/proc/self/mem: cannot read \({reason}\)$"):
        read_input_bytes("/proc/self/mem", "a case file", MAX_CASE_BYTES)


def test_text_that_is_not_utf8_is_refused(tmp_path: Path) -> None:
    # 0xff never starts a UTF-8 sequence: Python's reason "invalid start byte", at byte 3.
    path = tmp_path / "case.toml"
    path.write_bytes(b"a =\xff 1\n")
    with pytest.raises(InputError, match=r"not UTF-8 text \(invalid start byte at byte 3\)$"):
        read_input_text(path, "a case file")


def test_a_byte_order_mark_is_dropped(tmp_path: Path) -> None:
    path = tmp_path / "case.toml"
    path.write_bytes(b"\xef\xbb\xbfname = 'x'\n")
    assert read_input_text(path, "a case file") == "name = 'x'\n"
