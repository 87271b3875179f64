"""CAN transports: one bus config, one way to open it, whatever the backend.

``configs/bus/*.yaml``: ``socketcan`` (vcan0, or a real can0), ``udp_multicast`` (inside a
private network namespace the bench creates, see netns.py) and python-can ``virtual`` (one
process, threads). The nodes see a ``hil.bus.base.NodeBus`` that ``open_bus`` builds:
python-can's bus with the node's own frames filtered out (the UDP multicast bus delivers a
sender's frames back to it), wire-timed and with faults where asked.

``bitrate`` on socketcan is documentation (a real interface's bitrate is set with ``ip link``);
on the emulated buses (virtual, udp_multicast) it makes ``recv`` deliver each frame
as a CAN bus at that bitrate would: after its exact wire time, queued and arbitrated lowest
identifier first (``timeline.py``). Without it they deliver as fast as the host can.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from controller.params import rule
from hil.bus.base import CanBus, NodeBus, SocketCanBus, classical_frame
from hil.bus.faults import with_faults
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
    def send_frame(cob_id: int, data: bytes, more: bool = False) -> None:
        send(classical_frame(cob_id, data))
    return send_frame


def _open_python_can(cfg: BusConfig, wire_timed: bool):
    """python-can's bus of ``cfg``, its receive buffer grown; refuses the UDP multicast bus
    outside a private network namespace."""
    import can

    kwargs: dict = {"interface": cfg.interface, "channel": cfg.channel}
    if cfg.interface == "udp_multicast":
        kwargs.update(port=cfg.port, hop_limit=1, fd=False)
    elif cfg.interface == "virtual":
        # the wire timeline needs the node's own frames: they take their slots
        kwargs.update(receive_own_messages=wire_timed)
    if cfg.interface == "socketcan":
        _check_socketcan(cfg.channel)
    if cfg.private_netns or cfg.interface == "udp_multicast":
        from hil.bus.netns import in_private_namespace

        if not in_private_namespace():
            raise BusError(f"refusing to open {cfg.name} outside a private network "
                           "namespace (its multicast must not reach the host's network): "
                           "use `crane-hil run`, which creates one, or `ip netns exec`")
    try:
        bus = can.Bus(**kwargs)
    except (OSError, can.CanError, ValueError) as exc:
        raise BusError(f"cannot open CAN bus {cfg.name}: {exc}") from exc
    try:
        _grow_receive_buffer(bus, cfg.interface)
    except BaseException:
        bus.shutdown()
        raise
    return bus


def open_bus(cfg: BusConfig, own_ids: Iterable[int] = frozenset(), *,
             precise_delivery: bool = True, node: str | None = None, faults: Sequence = (),
             now: Callable[[], float] | None = None, on_event=None) -> NodeBus:
    """The bus of one node, every layer built here (``hil.bus.base``):

    - the transport: ``UdpBus`` (python-can's UDP multicast socket, its fast path), else
      ``SocketCanBus`` on SocketCAN (its lockstep RPDO confirmed before the next frame), else
      ``CanBus`` (python-can's bus);
    - with ``cfg.wire_timed``, a ``WireTimedBus`` over it (the transport then keeps the
      node's own frames: they take their slots on the timeline); ``precise_delivery=False``
      (the logger) lets frames come a sleep's wake-up later instead of spinning for the exact
      time, timestamps unchanged;
    - with frame faults of ``faults`` acting on ``node``, a ``FaultyBus`` over that, in the
      node's time ``now()`` (``hil.bus.faults.with_faults``).

    ``own_ids``: the identifiers the node sends, dropped on receive."""
    raw = _open_python_can(cfg, cfg.wire_timed)
    own = frozenset(own_ids)
    transport_own = frozenset() if cfg.wire_timed else own
    if cfg.interface == "udp_multicast":  # python-can's socket, read and written directly
        from hil.bus.udp import UdpBus

        try:
            bus: NodeBus = UdpBus(raw, transport_own, cfg, tagged=cfg.wire_timed)
        except BaseException:
            raw.shutdown()
            raise
    else:
        transport = SocketCanBus if cfg.interface == "socketcan" else CanBus
        bus = transport(raw, transport_own, cfg)
    if cfg.wire_timed:
        bus = WireTimedBus(bus, cfg.bitrate, own, spin_s=200e-6 if precise_delivery else 0.0)
    if node is not None and faults:
        bus = with_faults(bus, node, faults, now, on_event)
    return bus


RECEIVE_BUFFER_BYTES = 8 << 20


def _grow_receive_buffer(bus, interface: str) -> None:
    """A node that falls behind for a moment (the logger, a loaded machine) must not lose
    frames in the kernel: the default socket buffer holds ~200 KB, under 0.3 s of a lockstep
    run."""
    import socket

    sock = _receive_socket(bus, interface)
    if sock is None:
        return  # the virtual bus has no socket
    force = getattr(socket, "SO_RCVBUFFORCE", None)
    try:  # root may exceed net.core.rmem_max
        sock.setsockopt(socket.SOL_SOCKET, force if force and os.geteuid() == 0
                        else socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
    except OSError:
        pass


SO_MEMINFO = 55  # (Linux; missing from Python's socket module): the socket's memory counters
SK_MEMINFO_DROPS = 8  # ... of which the last, sk_drops: what its full receive buffer dropped


def kernel_drops(bus) -> int | None:
    """How many frames the kernel dropped for ``bus``'s socket because its receive buffer
    was full (``sk_drops``, from ``SO_MEMINFO``: the ``drops`` column of
    ``/proc/self/net/udp`` for a UDP socket, and the same count for a SocketCAN one); None
    where the bus has no socket (virtual) or the kernel does not say."""
    import socket

    cfg = getattr(bus, "cfg", None)
    if cfg is None or cfg.interface == "virtual" or getattr(bus, "python_can", None) is None:
        return None
    sock = _receive_socket(bus.python_can, cfg.interface)
    try:
        info = sock.getsockopt(socket.SOL_SOCKET, SO_MEMINFO, 4 * (SK_MEMINFO_DROPS + 1))
    except (OSError, AttributeError):
        return None
    if len(info) < 4 * (SK_MEMINFO_DROPS + 1):
        return None
    return struct.unpack_from("=I", info, 4 * SK_MEMINFO_DROPS)[0]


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


def frame_maker(bus) -> Callable[[int, bytes], Callable[[], None]]:
    """How a node makes a sender of one frame in advance (``NodeBus.frame``; a test's bus
    with ``send`` alone: a message through it)."""
    if isinstance(bus, NodeBus):
        return bus.frame
    send = message_sender(bus.send)
    return lambda cob_id, data: partial(send, cob_id, data)


def frame_sender(bus) -> Callable[[int, bytes], None]:
    """How a node sends a classical data frame on ``bus``: its ``send_frame`` (a ``NodeBus``,
    on the UDP bus without a ``can.Message``), else a message through ``bus.send`` (a test's
    bus with ``send`` alone)."""
    return bus.send_frame if isinstance(bus, NodeBus) else message_sender(bus.send)
