"""CAN transports: one bus config, one way to open it, whatever the backend.

``configs/bus/*.yaml``: ``socketcan`` (vcan0, or a real can0), ``udp_multicast`` (inside a
private network namespace the bench creates, see netns.py) and python-can ``virtual`` (one
process, threads). The nodes see a ``NodeBus``: python-can's bus with the node's own frames
filtered out (the UDP multicast bus delivers a sender's frames back to it).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from controller.params import rule
from hil.config.loader import load_yaml
from hil.errors import BusError, internal
from hil.paths import BUS_CONFIGS as BUS_DIR


@dataclass(frozen=True)
class BusConfig:
    interface: str = rule("in", ("socketcan", "udp_multicast", "virtual"), default="virtual")
    channel: str = "crane-hil"
    port: int = 43113  # udp_multicast only
    bitrate: int | None = None  # socketcan on real hardware: documented, set with `ip link`
    # udp_multicast needs it (check): the nodes run in a network namespace of their own
    private_netns: bool = False

    @property
    def name(self) -> str:
        return f"{self.interface}:{self.channel}"

    def check(self) -> list[str]:
        if self.private_netns and self.interface != "udp_multicast":
            return ["private_netns is only for interface udp_multicast"]
        if self.interface == "udp_multicast" and not self.private_netns:
            return ["private_netns (=false) must be true for interface udp_multicast: its "
                    "multicast must stay in a private network namespace, never on the host's "
                    "network"]
        return []


def vcan0_exists() -> bool:
    return Path("/sys/class/net/vcan0").exists()


def resolve_bus(name_or_path: str | None) -> BusConfig:
    """A bus config from a name in configs/bus (``udp_multicast``), a YAML path, or the
    default: vcan0 if it exists, else the private-namespace UDP bus."""
    if name_or_path is None:
        name_or_path = "socketcan" if vcan0_exists() else "udp_multicast"
    path = Path(name_or_path)
    if not path.suffix:
        path = BUS_DIR / f"{name_or_path}.yaml"
        if not path.exists():
            known = ", ".join(sorted(p.stem for p in BUS_DIR.glob("*.yaml")))
            raise BusError(f"unknown bus {name_or_path!r} (known: {known}, or a YAML path)")
    return load_yaml(BusConfig, path)


def _receive_socket(bus, interface: str):
    """The OS socket under a python-can bus (None for the virtual bus). For udp_multicast it is
    an internal of python-can (``bus._multicast._socket``): the one place that reads it,
    failing with the python-can version if it moves, rather than silently keeping the small
    default buffer."""
    import socket

    import can

    if interface == "virtual":
        return None
    if interface == "udp_multicast":
        sock = getattr(getattr(bus, "_multicast", None), "_socket", None)
        what = "UdpMulticastBus._multicast._socket"
    else:
        sock = getattr(bus, "socket", None)
        what = "SocketcanBus.socket"
    if not isinstance(sock, socket.socket):
        raise internal("python-can", can.__version__, what)
    return sock


class NodeBus:
    """A python-can bus for one node: ``recv`` drops the frames whose IDs the node sends."""

    def __init__(self, cfg: BusConfig, own_ids: frozenset[int] = frozenset()):
        import can

        self.cfg = cfg
        self.own_ids = own_ids
        kwargs: dict = {"interface": cfg.interface, "channel": cfg.channel}
        if cfg.interface == "udp_multicast":
            kwargs.update(port=cfg.port, hop_limit=1, fd=False)
        elif cfg.interface == "virtual":
            kwargs.update(receive_own_messages=False)
        if cfg.interface == "socketcan":
            self._check_socketcan(cfg.channel)
        if cfg.private_netns or cfg.interface == "udp_multicast":
            from hil.bus.netns import in_private_namespace

            if not in_private_namespace():
                raise BusError(f"refusing to open {cfg.name} outside a private network "
                               "namespace (its multicast must not reach the host's network): "
                               "use `crane-hil run`, which creates one, or `ip netns exec`")
        try:
            self.bus = can.Bus(**kwargs)
        except (OSError, can.CanError, ValueError) as exc:
            raise BusError(f"cannot open CAN bus {cfg.name}: {exc}") from exc
        try:
            self._grow_receive_buffer()
        except BaseException:
            self.bus.shutdown()
            raise
        self._recv = self.bus.recv
        self.send = self.bus.send

    RECEIVE_BUFFER_BYTES = 8 << 20

    def _grow_receive_buffer(self) -> None:
        """A node that falls behind for a moment (the logger, a loaded machine) must not lose
        frames in the kernel: the default socket buffer holds ~200 KB, under 0.3 s of a
        lockstep run."""
        import socket

        sock = _receive_socket(self.bus, self.cfg.interface)
        if sock is None:
            return  # the virtual bus has no socket
        force = getattr(socket, "SO_RCVBUFFORCE", None)
        try:  # root may exceed net.core.rmem_max
            sock.setsockopt(socket.SOL_SOCKET, force if force and os.geteuid() == 0
                            else socket.SO_RCVBUF, self.RECEIVE_BUFFER_BYTES)
        except OSError:
            pass

    @staticmethod
    def _check_socketcan(channel: str) -> None:
        if not hasattr(__import__("socket"), "AF_CAN"):
            raise BusError("this Python/kernel has no AF_CAN sockets: SocketCAN is unavailable")
        iface = Path("/sys/class/net") / channel
        if not iface.exists():
            raise BusError(f"CAN interface {channel} does not exist (for vcan: modprobe vcan && "
                           f"ip link add dev {channel} type vcan && ip link set up {channel})")
        state = (iface / "operstate").read_text().strip() if (iface / "operstate").exists() else ""
        flags = int((iface / "flags").read_text(), 16) if (iface / "flags").exists() else 1
        if state == "down" or not flags & 1:
            raise BusError(f"CAN interface {channel} is down (ip link set up {channel})")

    def recv(self, timeout: float | None):
        """The next frame not sent by this node, or None after ``timeout`` seconds."""
        own = self.own_ids
        if not own:
            return self._recv(timeout)
        import time

        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            msg = self._recv(timeout)
            if msg is None or msg.arbitration_id not in own:
                return msg
            if deadline is not None:
                timeout = max(0.0, deadline - time.monotonic())

    def shutdown(self) -> None:
        self.bus.shutdown()

    def __enter__(self) -> NodeBus:
        return self

    def __exit__(self, *exc) -> None:
        self.shutdown()

