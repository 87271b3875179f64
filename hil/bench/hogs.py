"""CPU hogs for the loaded real-time row: busy loops at ``nice 19``, one per CPU.

The real-time loops run at SCHED_FIFO; a task of the normal class, at any nice level, must
not get their CPU while they want it. The row ``1 kHz, 2 CPU hogs`` (``hil.bench.realtime``)
runs the 1 kHz loop with one hog pinned to each of the loops' CPUs to show that it holds
(ticks on stale or missing data, watchdog trips); the node's other processes (writers,
recorder, logger: SCHED_OTHER at nice 0) share the CPUs with the hogs at 1024 : 15 weights.

A hog is a process of its own (``python -m hil.bench.hogs CPU``) that asks the kernel to
kill it when its parent dies (``PR_SET_PDEATHSIG``), so a bench killed outright leaves no
hog behind (the signal comes when the thread that started the hog ends: start them from the
thread that runs the row); ``cpu_hogs`` kills them when its block ends, whatever ended it.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from hil.errors import CraneHilError

NICE = 19
PR_SET_PDEATHSIG = 1


def _die_with_parent(parent_pid: int) -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG)")
    if os.getppid() != parent_pid:  # the parent died before the request
        os._exit(0)


def hog(cpu: int | None, parent_pid: int) -> None:
    """Spin forever at ``NICE`` on ``cpu`` (None: anywhere); dies with ``parent_pid``."""
    _die_with_parent(parent_pid)
    os.nice(NICE - os.nice(0))
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    while True:
        pass


def start_hog(cpu: int | None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hil.bench.hogs",
                             "" if cpu is None else str(cpu), str(os.getpid())],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)


def cpu_seconds(pid: int) -> float:
    """The CPU time [s] a process has had (user + system, ``/proc/PID/stat``)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def niceness(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[16])


def _wait_niced(proc: subprocess.Popen, timeout_s: float = 10.0) -> None:
    """Until the hog runs at ``NICE`` (it renices itself once started)."""
    end = time.monotonic() + timeout_s
    while niceness(proc.pid) != NICE:
        if proc.poll() is not None or time.monotonic() > end:
            raise CraneHilError(f"a CPU hog did not start at nice {NICE} (exit {proc.poll()})")
        time.sleep(0.01)


@contextmanager
def cpu_hogs(count: int = 2) -> Iterator[list[subprocess.Popen]]:
    """``count`` hogs, the k-th pinned to the k-th CPU this process may use (round robin);
    killed and reaped when the block ends, by an exception too."""
    cpus = sorted(os.sched_getaffinity(0))
    procs: list[subprocess.Popen] = []
    try:
        for k in range(count):
            procs.append(start_hog(cpus[k % len(cpus)]))
        for p in procs:
            _wait_niced(p)
        yield procs
    finally:
        for p in procs:
            p.kill()
        for p in procs:
            p.wait()


if __name__ == "__main__":
    hog(int(sys.argv[1]) if sys.argv[1] else None, int(sys.argv[2]))
