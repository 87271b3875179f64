"""CAN transports: one bus config, one way to open it, whatever the backend.

``configs/bus/*.yaml``: ``socketcan`` (vcan0, or a real can0), ``udp_multicast`` (inside a
private network namespace the bench creates, see netns.py) and python-can ``virtual`` (one
process, threads). The nodes see a ``NodeBus``: python-can's bus with the node's own frames
filtered out (the UDP multicast bus delivers a sender's frames back to it).

``bitrate`` on socketcan is documentation (a real interface's bitrate is set with ``ip link``);
on the emulated buses (virtual, udp_multicast) it makes ``NodeBus.recv`` deliver each frame
as a CAN bus at that bitrate would: after its exact wire time, queued and arbitrated lowest
identifier first (``timeline.py``). Without it they deliver as fast as the host can.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from controller.params import rule
from hil.bus.timeline import WireTimedBus
from hil.config.loader import load_yaml
from hil.errors import BusError, internal
from hil.paths import BUS_CONFIGS as BUS_DIR


EMULATED = ("virtual", "udp_multicast")  # buses whose timing the bench makes (bitrate)
MAX_CLASSICAL_BITRATE = 1_000_000


@dataclass(frozen=True)
class BusConfig:
    interface: str = rule("in", ("socketcan", "udp_multicast", "virtual"), default="virtual")
    channel: str = "crane-hil"
    port: int = 43113  # udp_multicast only
    # socketcan: documentation (set with `ip link`); virtual, udp_multicast: wire-timed
    bitrate: int | None = None
    # udp_multicast needs it (check): the nodes run in a network namespace of their own
    private_netns: bool = False

    @property
    def name(self) -> str:
        return f"{self.interface}:{self.channel}"

    @property
    def wire_timed(self) -> bool:
        """Frames take their wire time at ``bitrate`` (emulated buses with a bitrate)."""
        return self.bitrate is not None and self.interface in EMULATED

    def check(self) -> list[str]:
        problems = []
        if self.private_netns and self.interface != "udp_multicast":
            problems.append("private_netns is only for interface udp_multicast")
        if self.interface == "udp_multicast" and not self.private_netns:
            problems.append("private_netns (=false) must be true for interface udp_multicast: "
                            "its multicast must stay in a private network namespace, never "
                            "on the host's network")
        if self.bitrate is not None:
            if self.bitrate <= 0:
                problems.append(f"bitrate (={self.bitrate}) must be > 0")
            elif self.wire_timed and self.bitrate > MAX_CLASSICAL_BITRATE:
                problems.append(f"bitrate (={self.bitrate}) must be <= "
                                f"{MAX_CLASSICAL_BITRATE} (classical CAN) on {self.interface}")
        return problems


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


def message_sender(send: Callable) -> Callable[[int, bytes], None]:
    """``send_frame(cob_id, data)`` over a bus's ``send(msg)``: a classical data frame."""
    import can

    def send_frame(cob_id: int, data: bytes) -> None:
        send(can.Message(arbitration_id=cob_id, data=data, is_extended_id=False))
    return send_frame


class NodeBus:
    """A python-can bus for one node: ``recv`` drops the frames whose IDs the node sends.

    With ``cfg.wire_timed``, ``recv`` is ``WireTimedBus.recv`` (``self.wire``): frames come
    at their virtual end of frame; ``precise_delivery=False`` (the logger) lets them come a
    sleep's wake-up later instead of spinning for the exact time, timestamps unchanged."""

    def __init__(self, cfg: BusConfig, own_ids: frozenset[int] = frozenset(), *,
                 precise_delivery: bool = True):
        import can

        self.cfg = cfg
        self.wire: WireTimedBus | None = None
        self._own_ids = frozenset(own_ids)
        kwargs: dict = {"interface": cfg.interface, "channel": cfg.channel}
        if cfg.interface == "udp_multicast":
            kwargs.update(port=cfg.port, hop_limit=1, fd=False)
        elif cfg.interface == "virtual":
            # the wire timeline needs the node's own frames: they take their slots
            kwargs.update(receive_own_messages=cfg.wire_timed)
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
        self.send_frame = message_sender(self.bus.send)
        self.frames = None
        if cfg.interface == "udp_multicast":  # python-can's socket, read and written directly
            from hil.bus.udp import UdpFrames

            self.frames = UdpFrames(self.bus, frozenset() if cfg.wire_timed else self._own_ids)
            self._recv, self.send = self.frames.recv, self.frames.send
            self.send_frame = self.frames.send_frame
            if not cfg.wire_timed:
                self.recv = self.frames.recv  # it drops the own frames before unpacking them
        if cfg.wire_timed:
            self.wire = WireTimedBus(self.frames or self.bus, cfg.bitrate, self._own_ids,
                                     spin_s=200e-6 if precise_delivery else 0.0)
            self.recv = self.wire.recv  # over the method: without a bitrate, recv is as it was

    @property
    def own_ids(self) -> frozenset[int]:
        return self._own_ids

    @own_ids.setter
    def own_ids(self, ids: frozenset[int]) -> None:
        self._own_ids = frozenset(ids)
        if self.wire is not None:
            self.wire.own_ids = self._own_ids
        elif self.frames is not None:
            self.frames.own_ids = self._own_ids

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
        import socket

        if not hasattr(socket, "AF_CAN"):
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
        own = self._own_ids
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


def frame_sender(bus) -> Callable[[int, bytes], None]:
    """How a node sends a classical data frame on ``bus``: a ``NodeBus``'s ``send_frame`` (on
    the UDP bus without a ``can.Message``), else a message through ``bus.send`` (a python-can
    bus, or a wrapper such as the fault injector's, which must see every frame)."""
    return bus.send_frame if isinstance(bus, NodeBus) else message_sender(bus.send)
