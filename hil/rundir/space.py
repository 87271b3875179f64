"""Disk space for what a run writes at its end, held from its start, and writes that a full
disk cannot leave half done.

A run that fills its disk must still end with every row it measured readable and a summary
that says why it failed. The tables (``NODE.arrow``) are preallocated by their writers
(``writer.reserve``); what is written once at the end (a node's final ``NODE.json``, the
run's ``signals.csv`` and ``summary.json``) has its room held by a ``Reservation``: a hidden
preallocated file, deleted just before those files are written so that its blocks are theirs.
Every file is written beside its name and renamed into place (``write_atomic``): a write that
fails leaves the previous file (or none), never a file cut short nor a ``*.tmp``.
"""

from __future__ import annotations

import errno
import os
import shutil
from collections.abc import Iterable
from pathlib import Path

from hil.errors import DiskSpaceError, RunDirError

# Errors that say the disk (or the user's quota, or the file size limit) is full.
FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def is_full(exc: OSError) -> bool:
    return exc.errno in FULL


def reserve(fd: int, nbytes: int, what: str, path: Path) -> None:
    """Reserves ``nbytes`` for the file ``fd`` (``path``), or raises DiskSpaceError."""
    try:
        os.posix_fallocate(fd, 0, nbytes)
        return
    except OSError as exc:
        if exc.errno not in (errno.EOPNOTSUPP, errno.EINVAL):  # ENOSPC, EDQUOT, EFBIG, ...
            free = free_bytes(path.parent)
            raise DiskSpaceError(
                f"not enough disk space for the {what} in {path.parent}: it needs "
                f"{_mb(nbytes)}, {_mb(free)} free ({exc.strerror})") from exc
    free = free_bytes(path.parent)  # a file system without fallocate: check at least
    if free < nbytes:
        raise DiskSpaceError(f"not enough disk space for the {what} in {path.parent}: it "
                             f"needs {_mb(nbytes)}, {_mb(free)} free")


def free_bytes(path: Path) -> int:
    try:
        return shutil.disk_usage(path).free
    except OSError:
        return 0


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB"


FALLOC_FL_KEEP_SIZE = 1  # linux/falloc.h


def hold_appends(fd: int, nbytes: int) -> None:
    """Allocates ``nbytes`` past the end of the file ``fd`` without changing its size, so
    that appends up to then find room on a disk that fills (``fallocate(2)`` with
    ``FALLOC_FL_KEEP_SIZE``; nothing where the file system cannot: appends then compete for
    what is free). A full disk raises DiskSpaceError."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    if libc.fallocate(fd, FALLOC_FL_KEEP_SIZE, ctypes.c_int64(0), ctypes.c_int64(nbytes)) == 0:
        return
    err = ctypes.get_errno()
    if err in FULL:
        raise DiskSpaceError(f"not enough disk space: {_mb(nbytes)} held for a log file "
                             f"({os.strerror(err)})")


class Reservation:
    """``nbytes`` held in the hidden file ``DIR/.NAME.reserve`` from ``hold()`` (at once
    unless ``held=False``) until ``release()`` (or the end of its ``with`` block, whatever
    happened in it)."""

    def __init__(self, directory: Path, name: str, nbytes: int, what: str, *,
                 held: bool = True):
        self.path = Path(directory) / f".{name}.reserve"
        self.nbytes, self.what = nbytes, what
        if held:
            self.hold()

    def hold(self) -> None:
        """Allocates the room, or raises DiskSpaceError (no file left behind)."""
        fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o644)
        try:
            reserve(fd, self.nbytes, self.what, self.path)
        except BaseException:
            os.close(fd)
            self.path.unlink(missing_ok=True)
            raise
        os.close(fd)

    def __enter__(self) -> Reservation:
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def release(self) -> None:
        """The held blocks go back to the file system (for the files written next)."""
        self.path.unlink(missing_ok=True)


def write_atomic(path: Path, data: bytes | Iterable[bytes]) -> None:
    """``data`` (bytes, or its pieces in order, so a large text is never whole in memory)
    into ``path`` by a rename: the file is complete or as it was. Raises DiskSpaceError on a
    full disk, RunDirError on any other failure, one line each."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o644)
        try:
            for piece in [data] if isinstance(data, bytes | bytearray) else data:
                view = memoryview(piece)
                while view:
                    view = view[os.write(fd, view):]
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        error = DiskSpaceError if is_full(exc) else RunDirError
        raise error(f"cannot write {path.name} in {path.parent}: {exc.strerror}") from exc
