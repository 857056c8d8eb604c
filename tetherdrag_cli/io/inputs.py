"""Reading a text input file safely: regular files only, bounded in size, decoded with a BOM.

Every text input (case files, wind CSV files, awebox exports) is read through
:func:`read_input_text`, so that a FIFO, a socket, a device (``/dev/zero``), a directory, a file
of the kernel's ``/proc`` or ``/sys`` (``/proc/self/environ``: the process's environment), a
dangling link, an unreadable or an oversized file are all one
:class:`~tetherdrag_cli.errors.InputError` of the same form, and nothing blocks: the file is
opened with ``O_NONBLOCK`` and checked by its kind (:func:`check_kind`) with ``fstat`` on the
open descriptor (no window between the check and the read). A file whose bytes read differ from
its size is refused too. No message quotes what such a file holds.
"""

from __future__ import annotations

import contextlib
import os
import stat
from pathlib import Path

from ..errors import InputError
from ..system.files import read_at_most

#: Largest case file (TOML) and wind CSV file accepted [bytes]: 10 MiB, far above any real case
#: (the largest table, 100 000 points, takes about 4 MB).
MAX_CASE_BYTES = 10 * 1024 * 1024
#: Largest awebox CSV export accepted [bytes]: 2 GiB (it is read into memory whole).
MAX_EXPORT_BYTES = 2 * 1024 * 1024 * 1024


def read_input_bytes(path: str | Path, what: str, max_bytes: int) -> bytes:
    """The bytes of a regular file of at most ``max_bytes``.

    Parameters
    ----------
    path : str or Path
        The file.
    what : str
        What it should be, for messages (``"a case file"``).
    max_bytes : int
        The size limit [bytes].

    Raises
    ------
    InputError
        ``file not found``, ``dangling link``, ``is a directory``, ``not a regular file``,
        ``too large``, or ``cannot read (reason)``, naming the file.

    Examples
    --------
    >>> try:
    ...     read_input_bytes("/dev/zero", "a case file", MAX_CASE_BYTES)
    ... except InputError as exc:
    ...     print(exc)
    /dev/zero: not a regular file (a character device), not a case file
    """
    source = str(path)
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except ValueError:  # a NUL character: no file has that name
        raise InputError(source, "", f"not a file name (holds a NUL character), not {what}") from None
    except FileNotFoundError:
        if p.is_symlink():
            raise InputError(source, "", f"dangling link (to {os.readlink(p)})") from None
        raise InputError(source, "", "file not found") from None
    except IsADirectoryError:
        raise InputError(source, "", f"is a directory, not {what}") from None
    except OSError as exc:
        with contextlib.suppress(OSError):  # a socket refuses to open (ENXIO): named by its kind
            check_kind(source, os.stat(p), what)
        raise InputError(source, "", f"cannot read ({exc.strerror})") from None
    try:
        info = os.fstat(fd)
        check_kind(source, info, what)
        if info.st_size > max_bytes:
            raise InputError(source, "", f"too large ({info.st_size} bytes; at most {max_bytes} for {what})")
        data = read_at_most(fd, max_bytes)
        size = len(data)
        if size > max_bytes:  # grew while being read
            raise InputError(source, "", f"too large (more than {max_bytes} bytes for {what})")
        if size != info.st_size:  # a pseudo file (/proc, /sys: size 0 or 4096), or one being written
            raise InputError(
                source,
                "",
                f"not a file of stored data: {info.st_size} bytes by its size, {size} read "
                f"(a file of the kernel, or one being written), not {what}",
            )
        return data
    except OSError as exc:
        raise InputError(source, "", f"cannot read ({exc.strerror})") from None
    finally:
        os.close(fd)


#: The kernel's pseudo file systems: their "regular" files (``/proc/self/environ``,
#: ``/sys/...``) hold the process's or the machine's state, never a user's data.
PSEUDO_FILE_SYSTEMS = ("/proc", "/sys")


def check_kind(source: str, info: os.stat_result, what: str) -> None:
    """Refuse, by its kind and before any byte is read, what is not a regular file of data.

    ``info`` is the ``fstat`` of the open file (no window between this check and the read). A
    directory, a FIFO, a socket, a character or block device, and a regular file of the
    kernel's ``/proc`` or ``/sys`` (on the device those folders live on, or below them once
    links are resolved) are refused in one line naming ``source``; nothing of the file is quoted.

    Raises
    ------
    InputError
        ``is a directory``, ``not a regular file (a FIFO)`` and so on, or ``a file of the
        kernel's /proc``.
    """
    if stat.S_ISDIR(info.st_mode):
        raise InputError(source, "", f"is a directory, not {what}")
    if not stat.S_ISREG(info.st_mode):
        raise InputError(source, "", f"not a regular file ({file_kind(info.st_mode)}), not {what}")
    real = os.path.realpath(source)
    for folder in PSEUDO_FILE_SYSTEMS:
        try:
            device = os.stat(folder).st_dev
        except OSError:  # no such folder here
            continue
        if info.st_dev == device or real.startswith(folder + os.sep):
            raise InputError(source, "", f"a file of the kernel's {folder}, not {what}")


def file_kind(mode: int, other: str = "not a file") -> str:
    """What a file that is not a regular file or a directory is, by its ``st_mode``: ``a FIFO``,
    ``a character device``, ``a block device``, ``a socket``, else ``other``."""
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return other


def read_input_text(path: str | Path, what: str, max_bytes: int = MAX_CASE_BYTES) -> str:
    """:func:`read_input_bytes` decoded as UTF-8, a leading byte-order mark (BOM) dropped.

    Raises
    ------
    InputError
        As :func:`read_input_bytes`, or ``not UTF-8 text (reason at byte N)``.
    """
    data = read_input_bytes(path, what, max_bytes)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(str(path), "", f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
