"""The rules of docs/outputs.md held on io/outputs.py's functions directly, in this process.

tests/io/test_outputs.py runs the commands (many in a process of their own, where signals and
exit codes are the point); here the library's branches that no command reaches on this
machine: two outputs that are one file, an ancestor that is a dangling link, a
directory the process may not write, a rename that fails at commit, a write in a thread that
is not the main one. The expected messages are the forms docs/outputs.md gives
(``cannot write FILE (reason)``, ``no space left writing FILE; nothing written``, two outputs
that are one file refused); the reasons are the operating system's (``os.strerror``).
"""

from __future__ import annotations

import errno
import os
import threading
from pathlib import Path

import pytest

from tetherdrag_cli.io import outputs
from tetherdrag_cli.io.outputs import (
    OutputError,
    Transaction,
    atomic_file,
    atomic_path,
    check_directory,
    check_output,
    current_umask,
    refuse_aliases,
)


def listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_two_outputs_that_are_one_file_are_refused(tmp_path: Path) -> None:
    # docs/outputs.md: "as are two outputs that are one file" (here a path and a link to it).
    csv = tmp_path / "r.csv"
    csv.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(csv)
    with pytest.raises(OutputError, match=r"link\.csv and .*r\.csv \(--csv\) are the same file"):
        refuse_aliases([("--csv", csv), ("--plot", link)], [])
    with pytest.raises(OutputError, match=r"link\.csv and .*r\.csv are the same file; give distinct"):
        refuse_aliases([csv, link], [])
    assert csv.read_text() == "old"


def test_an_ancestor_that_is_a_dangling_link(tmp_path: Path) -> None:
    (tmp_path / "figures").symlink_to(tmp_path / "gone")
    target = tmp_path / "figures" / "run" / "a.png"
    with pytest.raises(OutputError, match=r"figures is a dangling link$"):
        check_output(target, "--plot", figure=True)


def test_check_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # An existing writable folder is taken as it is; one the process may not write is refused.
    assert check_directory(tmp_path, "--plot-dir") == tmp_path
    assert check_directory(tmp_path / "new" / "deeper", "--plot-dir") == tmp_path / "new" / "deeper"
    assert listing(tmp_path) == []  # checking creates nothing (docs/outputs.md, Directories)
    # The tests may run as root, whom os.access lets write anywhere: the access check answers no.
    monkeypatch.setattr(os, "access", lambda path, mode: False)
    with pytest.raises(OutputError, match=r"cannot write into .*: the directory is not writable$"):
        check_directory(tmp_path, "--plot-dir")


def test_the_umask_without_proc(monkeypatch: pytest.MonkeyPatch) -> None:
    # Where /proc/self/status cannot be read, the umask is read by setting it and back.
    def no_proc(*args: object, **kwargs: object) -> None:
        raise OSError(errno.ENOENT, os.strerror(errno.ENOENT))

    previous = os.umask(0o027)
    try:
        monkeypatch.setattr(outputs, "open", no_proc, raising=False)
        assert current_umask() == 0o027
        assert os.umask(0o027) == 0o027  # unchanged by the reading
    finally:
        os.umask(previous)


def test_atomic_path_writes_by_name(tmp_path: Path) -> None:
    target = tmp_path / "deep" / "r.h5"
    with atomic_path(target, "--out") as temporary:
        assert temporary.parent == target.parent and temporary.name.endswith(".part")
        temporary.write_bytes(b"hdf5")
    assert target.read_bytes() == b"hdf5" and listing(target.parent) == ["r.h5"]


@pytest.mark.parametrize(
    ("error", "message"),
    [
        (RuntimeError("HDF5 could not close the file"), r"cannot write .*r\.h5 \(HDF5 could not close"),
        (
            OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)),
            r"no space left writing .*r\.h5; nothing written$",
        ),
        (
            OSError(errno.EACCES, os.strerror(errno.EACCES)),
            rf"\({os.strerror(errno.EACCES)}\); nothing written$",
        ),
    ],
)
def test_a_failure_while_writing_by_name(tmp_path: Path, error: Exception, message: str) -> None:
    target = tmp_path / "r.h5"
    target.write_bytes(b"old")
    with pytest.raises(OutputError, match=message), atomic_path(target, "--out") as temporary:
        temporary.write_bytes(b"half")
        raise error
    assert target.read_bytes() == b"old" and listing(tmp_path) == ["r.h5"]


def test_an_output_error_inside_the_block_passes_unchanged(tmp_path: Path) -> None:
    refused = OutputError("x", "--csv", "refused inside")
    for writer in (atomic_file, atomic_path):
        with pytest.raises(OutputError) as caught, writer(tmp_path / "r.csv", option="--csv"):
            raise refused
        assert caught.value is refused
    assert listing(tmp_path) == []


def test_a_rename_that_fails_at_commit_leaves_nothing(tmp_path: Path) -> None:
    # A directory (not empty) appears where the file is to go: os.replace fails with EISDIR,
    # after the first file was renamed; the second file's temporary is removed.
    first, second = tmp_path / "a.csv", tmp_path / "b.csv"
    with pytest.raises(OutputError, match=rf"cannot write .*b\.csv \({os.strerror(errno.EISDIR)}\)"):
        with Transaction() as tx:
            with tx.file(first, "w") as fh:
                fh.write("a")
            with tx.file(second, "w") as fh:
                fh.write("b")
            second.mkdir()
            (second / "inside").write_text("")
    assert listing(tmp_path) == ["a.csv", "b.csv"] and second.is_dir()


def test_a_write_outside_the_main_thread(tmp_path: Path) -> None:
    # Signals can be held only in the main thread; elsewhere the write goes on without holding.
    target = tmp_path / "r.csv"
    errors: list[BaseException] = []

    def write() -> None:
        try:
            with atomic_file(target, "w") as fh:
                fh.write("from a thread")
        except BaseException as exc:  # pragma: no cover - shown by the assertion below
            errors.append(exc)

    thread = threading.Thread(target=write)
    thread.start()
    thread.join(timeout=60)
    assert errors == [] and target.read_text() == "from a thread"
