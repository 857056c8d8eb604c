"""Whether a place may hold code that this process runs: the rules ssh applies to its keys.

A cache of machine code is code. It is trusted no more than the place it lives in: a file is
read only when it, its directory and every directory above are out of other users' reach.

- The file: a regular file (not a symbolic link, FIFO or device), owned by the running user or
  root, writable by neither its group nor others. It is opened without following a link and
  checked on the open descriptor, so that the bytes read are those of the file checked.
- Its directory: owned by the running user or root, writable by neither group nor others (a
  world-writable sticky directory such as ``/tmp`` is refused too: anyone may put a file there).
- Every directory above: owned by the running user or root, and writable by group or others
  only if sticky (then nobody else can rename or replace what is in it).

Root may change everything anyway, so what root owns is trusted, as ssh trusts it.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from .files import read_at_most

#: Mode bits that let the group or others write.
SHARED_WRITE = stat.S_IWGRP | stat.S_IWOTH


class UntrustedPlace(OSError):
    """A file or directory that others may have written (its message says why)."""


def _owner_problem(info: os.stat_result) -> str:
    """Why the owner of ``info`` is not trusted (``""`` when it is the running user or root)."""
    if not hasattr(os, "geteuid"):  # pragma: no cover - POSIX only
        return ""
    user = os.geteuid()
    if info.st_uid in (user, 0):
        return ""
    return f"owned by uid {info.st_uid}, not by this user (uid {user}) or root"


def _mode_problem(info: os.stat_result, allow_sticky: bool) -> str:
    """Why the mode of ``info`` lets others write (``""`` when it does not)."""
    if not info.st_mode & SHARED_WRITE:
        return ""
    if allow_sticky and info.st_mode & stat.S_ISVTX:
        return ""
    who = "group and others" if info.st_mode & SHARED_WRITE == SHARED_WRITE else (
        "its group" if info.st_mode & stat.S_IWGRP else "others"
    )  # fmt: skip
    return f"writable by {who} (mode {stat.S_IMODE(info.st_mode):04o})"


def directory_problem(directory: Path) -> str:
    """Why files in ``directory`` are not to be trusted; ``""`` when they may be.

    A directory that does not exist yet is judged by the directories above it (it would be
    created by this process). Symbolic links on the way are followed: the directories checked
    are the real ones.

    Examples
    --------
    >>> import tempfile, pathlib, os
    >>> private = pathlib.Path(tempfile.mkdtemp())
    >>> directory_problem(private / "not-yet")
    ''
    >>> os.chmod(private, 0o777)
    >>> directory_problem(private).startswith("writable by group and others")
    True
    """
    real = Path(os.path.realpath(directory))
    for place in (real, *real.parents):
        first = place == real
        try:
            info = os.stat(place)
        except FileNotFoundError:
            continue
        except OSError as exc:
            return f"{place}: {exc.strerror or exc}"
        if not stat.S_ISDIR(info.st_mode):
            return f"{place}: not a directory"
        problem = _owner_problem(info) or _mode_problem(info, allow_sticky=not first)
        if problem:
            return problem if first else f"{place} is {problem}"
    return ""


def read_trusted(path: Path, limit: int) -> bytes:
    """The bytes of the file ``path`` if it is trusted (see the module's notes), at most ``limit``.

    Raises ``FileNotFoundError`` when there is no such file, :class:`UntrustedPlace` when it is
    not trusted or larger than ``limit`` bytes, ``OSError`` when it cannot be read.
    """
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
    try:
        fd = os.open(path, flags | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        if isinstance(exc, FileNotFoundError):
            raise
        if os.path.islink(path):
            raise UntrustedPlace(f"{path}: a symbolic link, not a file") from None
        raise
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise UntrustedPlace(f"{path}: not a regular file")
        problem = _owner_problem(info) or _mode_problem(info, allow_sticky=False)
        if problem:
            raise UntrustedPlace(f"{path}: {problem}")
        if info.st_size > limit:
            raise UntrustedPlace(f"{path}: larger than {limit} bytes")
        data = read_at_most(fd, limit)
    finally:
        os.close(fd)
    if len(data) > limit:
        raise UntrustedPlace(f"{path}: larger than {limit} bytes")
    return data


__all__ = ["SHARED_WRITE", "UntrustedPlace", "directory_problem", "read_trusted"]
