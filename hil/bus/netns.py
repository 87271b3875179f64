"""A private network namespace for one run of the UDP multicast bus.

The namespace has only a loopback interface, with multicast on and 224.0.0.0/4 routed to it,
so the bus's multicast traffic cannot leave the host. The nodes are started inside it with
``ip netns exec``; the namespace is deleted when the run ends (``with PrivateNetns()``).

Its name, ``crane-hil-PID-N``, carries the pid of the process that made it. A run killed
with SIGKILL cannot delete its namespace, so every ``PrivateNetns`` first deletes the
stale ones (``stale_namespaces``): those whose pid is no process any more, and those with
this process's own pid that this process did not make (a dead run had the pid before: the
name it left would collide, "File exists"). A namespace whose pid is another live process
is never touched: it may be a run going on now. (Runs that share ``/run/netns`` must share
the PID namespace too, as they do on one machine or in one container.)
"""

from __future__ import annotations

import itertools
import os
import re
import subprocess
from pathlib import Path

from hil.errors import NetnsError

PREFIX = "crane-hil-"
_NAME = re.compile(rf"{re.escape(PREFIX)}(\d+)-(\d+)")
_counter = itertools.count()
_made: set[str] = set()  # the namespaces this process made and has not deleted


def _ip(*args: str) -> None:
    try:
        subprocess.run(["ip", *args], check=True, capture_output=True, text=True)
    except FileNotFoundError as exc:
        raise NetnsError("the `ip` command (iproute2) is missing") from exc
    except subprocess.CalledProcessError as exc:
        raise NetnsError(f"ip {' '.join(args)}: {exc.stderr.strip()}") from exc


def list_namespaces() -> list[str]:
    """Names of this bench's namespaces that exist now (for leak checks)."""
    try:
        out = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    except FileNotFoundError:
        return []  # no iproute2: no namespace either (PrivateNetns says what is missing)
    return [line.split()[0] for line in out.splitlines() if line.startswith(PREFIX)]


def creator_pid(name: str) -> int | None:
    """The pid in a bench namespace's name ``crane-hil-PID-N``; None for any other name."""
    match = _NAME.fullmatch(name)
    return int(match.group(1)) if match else None


def process_alive(pid: int, proc: Path = Path("/proc")) -> bool:
    """A process with this pid exists and is not a zombie (a dead run not yet reaped)."""
    try:
        stat = (proc / str(pid) / "stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[-1].split()[:1] != ["Z"]


def stale_namespaces(names: list[str], own_pid: int | None = None,
                     alive=process_alive) -> list[str]:
    """The bench namespaces among ``names`` that a dead run left: the pid in the name is
    no live process, or is ``own_pid`` (this process's) but this process did not make it."""
    own = os.getpid() if own_pid is None else own_pid
    stale = []
    for name in names:
        pid = creator_pid(name)
        if pid is None:
            continue  # not named by the bench: not ours to judge
        if (name not in _made) if pid == own else not alive(pid):
            stale.append(name)
    return stale


def delete_stale() -> list[str]:
    """Deletes the namespaces dead runs left (``stale_namespaces``); returns their names."""
    stale = stale_namespaces(list_namespaces())
    for name in stale:
        # another run may be deleting it at the same moment: whoever comes second fails
        subprocess.run(["ip", "netns", "delete", name], capture_output=True)
    return stale


class PrivateNetns:
    """``with PrivateNetns() as ns: subprocess.Popen(ns.prefix + cmd)``; ``ns.deleted``:
    the stale namespaces of dead runs it deleted first."""

    def __init__(self):
        self.name = f"{PREFIX}{os.getpid()}-{next(_counter)}"
        self.prefix = ["ip", "netns", "exec", self.name]
        self.deleted: list[str] = []

    def __enter__(self) -> PrivateNetns:
        if os.geteuid() != 0:
            raise NetnsError("the private-namespace UDP bus needs root (ip netns add); "
                             "run as root, or use --bus virtual, or a vcan0 with --bus socketcan")
        self.deleted = delete_stale()
        _made.add(self.name)  # before it exists: another thread's delete_stale spares it
        try:
            _ip("netns", "add", self.name)
        except NetnsError:
            _made.discard(self.name)
            raise
        try:
            _ip("-n", self.name, "link", "set", "lo", "up")
            _ip("-n", self.name, "link", "set", "lo", "multicast", "on")
            _ip("-n", self.name, "route", "add", "224.0.0.0/4", "dev", "lo")
        except NetnsError:
            self.delete()
            raise
        return self

    def delete(self) -> None:
        subprocess.run(["ip", "netns", "delete", self.name], capture_output=True)
        _made.discard(self.name)

    def __exit__(self, *exc) -> None:
        self.delete()


def in_private_namespace() -> bool:
    """True when loopback is this process's only network interface: multicast sent here
    cannot reach any other host (the property the UDP bus needs, whoever made the namespace)."""
    import socket

    return [name for _, name in socket.if_nameindex()] == ["lo"]
