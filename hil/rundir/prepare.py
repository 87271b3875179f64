"""Preparing a run directory before anything runs: usable, writable, room left, one writer.

``prepare_run_dir(path)`` is called by every command that writes a run directory, before the
scenario runs, so that a bad ``--out`` is one ``error: ...`` line at once, not a traceback
after the run:

1. ``path`` is a directory, or is created with its parents (``mkdir -p``);
2. it has at least ``MIN_FREE_MIB`` free (a HIL run of the paper's 10 s with its recording
   writes about 53 MB; the nodes reserve the space their own data need besides);
3. a probe file can be created, written and deleted in it (root passes permission checks, so
   only writing shows a read-only mount or a full disk);
4. it is locked: ``DIR/.lock`` is held with ``flock`` until the process exits (or
   ``release_run_dir``). A whole run (``crane-hil run``, ``mil``) holds it exclusively, so a
   second run into the same directory fails at once. A node alone (``crane-hil drive``,
   ``controller``: ``node=``) holds it shared, plus ``DIR/.NODE.lock`` exclusively: a drive
   and a controller started by hand may share a directory, two drives may not. A node whose
   parent process holds the exclusive lock is that run's own (the orchestrator's children)
   and runs under it. The kernel drops the lock of a process that died, so a stale
   ``.lock`` file is simply taken over;
5. the results of a previous run are removed (``RunDir.results``, or ``node_results`` for a
   node alone); files the bench does not write are left alone.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

from hil.errors import RunDirError
from hil.rundir.schema import NODES, RunDir

MIN_FREE_MIB = 64
_MIB = 1 << 20
_PROBE_BYTES = 4096  # one page: an empty file fits on a full disk, a page does not

# Locks this process holds: (directory, lock file name) -> (file descriptor, exclusive).
_held: dict[tuple[Path, str], tuple[int, bool]] = {}


def prepare_run_dir(path: str | Path, *, node: str | None = None,
                    min_free_mib: float = MIN_FREE_MIB) -> RunDir:
    """Checks, locks and clears the run directory ``path`` (steps above); raises RunDirError
    with a one-line message. ``node``: the directory of one node run alone (``drive`` or
    ``controller``), which leaves the other node's files alone."""
    if node is not None and node not in NODES:
        raise ValueError(f"node must be one of {', '.join(NODES)}, not {node!r}")
    rd = RunDir(path)
    where = f"run directory {rd.path}"
    if rd.path.exists() and not rd.path.is_dir():
        raise RunDirError(f"{where}: exists and is not a directory")
    try:
        rd.path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunDirError(f"{where}: cannot create it: {_reason(exc)}") from exc
    _check_free_space(rd, where, min_free_mib)
    _probe_write(rd, where)
    if _lock(rd, where, node):
        _clear(rd, where, rd.results() if node is None else rd.node_results(node))
    return rd


def release_run_dir(path: str | Path) -> None:
    """Releases the locks this process holds on ``path`` (process exit does it too)."""
    key = RunDir(path).path.resolve()
    for held in [k for k in _held if k[0] == key]:
        os.close(_held.pop(held)[0])


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def _check_free_space(rd: RunDir, where: str, min_free_mib: float) -> None:
    try:
        st = os.statvfs(rd.path)
    except OSError as exc:
        raise RunDirError(f"{where}: cannot read its free space: {_reason(exc)}") from exc
    free = st.f_bavail * st.f_frsize
    if free < min_free_mib * _MIB:
        raise RunDirError(f"{where}: {free / _MIB:.1f} MiB free, a run needs at least "
                          f"{min_free_mib:g} MiB")


def _probe_write(rd: RunDir, where: str) -> None:
    probe = None
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-probe-", dir=rd.path)
        try:
            os.write(fd, b"\0" * _PROBE_BYTES)
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError as exc:
        raise RunDirError(f"{where}: cannot write in it: {_reason(exc)}") from exc
    finally:
        if probe is not None:
            Path(probe).unlink(missing_ok=True)


def _try_flock(path: Path, exclusive: bool) -> int | None:
    """A descriptor of ``path`` locked exclusively or shared; None if another holds it."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)  # not inherited by child processes
    try:
        fcntl.flock(fd, (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    except OSError:
        os.close(fd)
        raise
    return fd


def _holder_pid(path: Path) -> int | None:
    try:
        return int(path.read_text().strip() or "x")
    except (OSError, ValueError):
        return None


def _lock(rd: RunDir, where: str, node: str | None) -> bool:
    """Takes the locks of step 4; False when the directory is a parent's or this process's
    run that a node writes under (nothing to clear: the run did)."""
    key = rd.path.resolve()
    own = _held.get((key, rd.lock.name))
    if own is not None and own[1]:  # this process's own whole run holds it
        return node is None
    if own is not None and node is not None and (key, rd.node_lock(node).name) in _held:
        return True  # this process's node alone, again
    try:
        fd = _try_flock(rd.lock, exclusive=node is None)
    except OSError as exc:
        raise RunDirError(f"{where}: cannot lock it: {_reason(exc)}") from exc
    if fd is None:
        if node is not None and _holder_pid(rd.lock) == os.getppid():
            return False  # a node of the run our parent process holds the lock for
        raise RunDirError(f"{where}: in use by another run (it holds {rd.lock}); wait for "
                          "it to end or choose another directory")
    try:
        if node is None:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        node_fd = None if node is None else _try_flock(rd.node_lock(node), exclusive=True)
    except OSError as exc:
        os.close(fd)
        raise RunDirError(f"{where}: cannot lock it: {_reason(exc)}") from exc
    if node is not None:
        if node_fd is None:
            os.close(fd)
            raise RunDirError(f"{where}: another {node} writes its files here (it holds "
                              f"{rd.node_lock(node)})")
        _held[(key, rd.node_lock(node).name)] = (node_fd, True)
    _held[(key, rd.lock.name)] = (fd, node is None)
    return True


def _clear(rd: RunDir, where: str, files: list[Path]) -> None:
    for path in files:
        try:
            path.unlink(missing_ok=True)
        except OSError as exc:
            raise RunDirError(f"{where}: cannot remove the previous run's {path.name}: "
                              f"{_reason(exc)}") from exc
