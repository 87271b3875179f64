"""A private network namespace for one run of the UDP multicast bus.

The namespace has only a loopback interface, with multicast on and 224.0.0.0/4 routed to it,
so the bus's multicast traffic cannot leave the host. The nodes are started inside it with
``ip netns exec``; the namespace is deleted when the run ends (``with PrivateNetns()``).
"""

from __future__ import annotations

import itertools
import os
import subprocess

from hil.errors import NetnsError

PREFIX = "crane-hil-"
_counter = itertools.count()


def _ip(*args: str) -> None:
    try:
        subprocess.run(["ip", *args], check=True, capture_output=True, text=True)
    except FileNotFoundError as exc:
        raise NetnsError("the `ip` command (iproute2) is missing") from exc
    except subprocess.CalledProcessError as exc:
        raise NetnsError(f"ip {' '.join(args)}: {exc.stderr.strip()}") from exc


def list_namespaces() -> list[str]:
    """Names of this bench's namespaces that exist now (for leak checks)."""
    out = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    return [line.split()[0] for line in out.splitlines() if line.startswith(PREFIX)]


class PrivateNetns:
    """``with PrivateNetns() as ns: subprocess.Popen(ns.prefix + cmd)``."""

    def __init__(self):
        self.name = f"{PREFIX}{os.getpid()}-{next(_counter)}"
        self.prefix = ["ip", "netns", "exec", self.name]

    def __enter__(self) -> PrivateNetns:
        if os.geteuid() != 0:
            raise NetnsError("the private-namespace UDP bus needs root (ip netns add); "
                             "run as root, or use --bus virtual, or a vcan0 with --bus socketcan")
        _ip("netns", "add", self.name)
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

    def __exit__(self, *exc) -> None:
        self.delete()


def in_private_namespace() -> bool:
    """True when loopback is this process's only network interface: multicast sent here
    cannot reach any other host (the property the UDP bus needs, whoever made the namespace)."""
    import socket

    return [name for _, name in socket.if_nameindex()] == ["lo"]
