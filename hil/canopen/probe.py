"""``crane-hil probe``: what CANopen nodes are on a bus, and what they say about themselves.

The first command to run before pointing the controller at a real drive. It listens for
heartbeats and boot-ups, asks every node id for its device type 0x1000 by SDO (canopen's
``NodeScanner.search``), then reads from each node that answered: the device type and its
profile, the identity 0x1018, the device name 0x1008, the heartbeat time 0x1017, for a CiA 402
drive the supported modes 0x6502, the mode 0x6061, the rated torque 0x6076 and the max torque
0x6072, and the communication and mapping parameters of PDOs 1..4 in both directions. It
needs no EDS: every read is a plain SDO upload, and an object a node lacks is left out.

A bus may carry anything: an answer canopen cannot parse (too short, an unknown command, a
value of the wrong length) counts as no answer, and the table says how many a node gave.
"""

from __future__ import annotations

import struct
import time
from dataclasses import dataclass, field

import canopen
from canopen.sdo import SdoAbortedError, SdoCommunicationError

PROFILES = {301: "CiA 301 generic", 401: "CiA 401 I/O", 402: "CiA 402 drive",
            404: "CiA 404 measuring", 406: "CiA 406 encoder", 410: "CiA 410 inclinometer"}
MODES = {0: "pp", 1: "vl", 2: "pv", 3: "tq", 5: "hm", 6: "ip", 7: "csp", 8: "csv", 9: "cst"}
NMT = {0x00: "boot-up", 0x04: "STOPPED", 0x05: "OPERATIONAL", 0x7F: "PRE-OPERATIONAL"}
KNOWN = {0x6040: "controlword", 0x6041: "statusword", 0x6060: "mode", 0x6061: "mode display",
         0x6064: "position actual", 0x606C: "velocity actual", 0x6071: "target torque",
         0x6077: "torque actual", 0x607A: "target position", 0x60FF: "target velocity",
         0x6004: "position value", 0x2000: "SYNC counter echo", 0x603F: "error code"}


@dataclass
class Pdo:
    kind: str
    number: int
    cob_id: int
    valid: bool
    transmission: int
    entries: list[tuple[int, int, int]]

    def text(self) -> str:
        tt = self.transmission
        when = ("every SYNC" if tt == 1 else f"every {tt} SYNCs" if 1 < tt <= 240 else
                "acyclic sync" if tt == 0 else "event-driven")
        objs = ", ".join(f"0x{i:04X}:{s} {KNOWN.get(i, '')}".rstrip() + f" ({b} bit)"
                         for i, s, b in self.entries)
        state = "" if self.valid else " [disabled]"
        return f"{self.kind}{self.number} 0x{self.cob_id:03X} {when}{state}: {objs or '-'}"


@dataclass
class NodeInfo:
    node_id: int
    nmt: str = "?"
    values: dict[str, str] = field(default_factory=dict)
    pdos: list[Pdo] = field(default_factory=list)
    malformed: int = 0  # SDO answers that could not be parsed


# What canopen's SDO client raises on an answer it cannot parse: struct.error on a frame
# shorter than its header, ValueError/KeyError/IndexError on fields out of their range.
_GARBLED = (struct.error, ValueError, KeyError, IndexError)


def _read(node, index: int, sub: int = 0, size: int | None = None) -> bytes | None:
    """Object (index, sub) by SDO upload; None if the node aborts, does not answer, answers
    something that cannot be parsed (counted on ``node.malformed``) or, with ``size``, a
    value of another length."""
    try:
        data = node.sdo.upload(index, sub)
    except (SdoAbortedError, SdoCommunicationError):
        return None
    except _GARBLED:
        node.malformed = getattr(node, "malformed", 0) + 1
        return None
    if size is not None and len(data) != size:
        node.malformed = getattr(node, "malformed", 0) + 1
        return None
    return data


def _u(data: bytes | None) -> int | None:
    return None if data is None else int.from_bytes(data, "little")


def _pdos(node, kind: str) -> list[Pdo]:
    base = 0x1800 if kind == "TPDO" else 0x1400
    out = []
    for n in range(1, 5):
        cob = _u(_read(node, base + n - 1, 1))
        if cob is None:
            continue
        tt = _u(_read(node, base + n - 1, 2)) or 0
        count = _u(_read(node, base + 0x200 + n - 1, 0)) or 0
        entries = []
        for s in range(1, min(count, 8) + 1):
            e = _u(_read(node, base + 0x200 + n - 1, s)) or 0
            entries.append((e >> 16, (e >> 8) & 0xFF, e & 0xFF))
        out.append(Pdo(kind, n, cob & 0x7FF, not cob & 0x80000000, tt, entries))
    return out


def probe(bus, only: int | None = None, listen_s: float = 1.0) -> list[NodeInfo]:
    """Scans ``bus`` (a python-can bus without echo of its own frames)."""
    net = canopen.Network(bus)
    net.connect()
    try:
        states = _listen(net, only, listen_s)
        found = sorted(set(net.scanner.nodes) | set(states))
        if only is not None:
            found = [n for n in found if n == only] or [only]
        infos = []
        for nid in found:
            node = canopen.RemoteNode(nid, canopen.ObjectDictionary())
            node.sdo.RESPONSE_TIMEOUT = 0.5
            net.add_node(node)
            info = _node_info(node, NMT.get(states.get(nid), "no heartbeat"))
            info.malformed = getattr(node, "malformed", 0)
            infos.append(info)
        return infos
    finally:
        if net.notifier is not None:
            net.notifier.stop(1.0)
            net.notifier = None


def _listen(net, only: int | None, listen_s: float) -> dict[int, int]:
    """Asks every node id (or ``only``) for its device type and listens ``listen_s`` for the
    answers and for heartbeats; returns the NMT state each heartbeat said, by node id."""
    states: dict[int, int] = {}

    def heard(can_id, data, ts):
        if len(data) == 1:
            states[can_id - 0x700] = data[0]

    for nid in range(1, 128):
        net.subscribe(0x700 + nid, heard)
    if only is None:
        net.scanner.search()
    else:
        net.send_message(0x600 + only, b"\x40\x00\x10\x00\x00\x00\x00\x00")
    time.sleep(listen_s)
    return states


def _node_info(node, nmt: str) -> NodeInfo:
    """What one node says of itself (CiA 301 objects, a drive's CiA 402 ones, its PDOs)."""
    info = NodeInfo(node.id, nmt)
    device = _u(_read(node, 0x1000))
    if device is None:
        info.values["device type"] = "no SDO answer"
        return info
    profile = device & 0xFFFF
    info.values["device type"] = (f"0x{device:08X} "
                                  f"({PROFILES.get(profile, f'profile {profile}')})")
    ident = [_u(_read(node, 0x1018, s)) for s in (1, 2, 3, 4)]
    info.values["identity"] = ", ".join(
        f"{k} 0x{v:08X}" for k, v in zip(("vendor", "product", "revision", "serial"),
                                         ident) if v is not None)
    name = _read(node, 0x1008)
    if name is not None:
        info.values["name"] = name.decode(errors="replace").rstrip("\0")
    hb = _u(_read(node, 0x1017))
    if hb is not None:
        info.values["heartbeat"] = f"{hb} ms" if hb else "off"
    if profile == 402:
        info.values.update(_drive_values(node))
    info.pdos = _pdos(node, "TPDO") + _pdos(node, "RPDO")
    return info


def _drive_values(node) -> dict[str, str]:
    """A CiA 402 drive's supported modes 0x6502, mode 0x6061, rated and max torque."""
    values = {}
    modes = _u(_read(node, 0x6502))
    if modes is not None:
        values["supported modes"] = ", ".join(
            m for bit, m in MODES.items() if modes >> bit & 1) or "none"
    mode = _read(node, 0x6061, size=1)  # INTEGER8
    if mode is not None:
        values["mode"] = str(struct.unpack("<b", mode[:1])[0])
    for index, what in ((0x6076, "rated torque"), (0x6072, "max torque")):
        v = _u(_read(node, index))
        if v is not None:
            values[what] = f"{v}" + (" mN(m)" if index == 0x6076 else " per mille")
    return values


def table(infos: list[NodeInfo], bus_name: str) -> str:
    if not infos:
        return f"no CANopen node answered on {bus_name}"
    lines = []
    for info in infos:
        lines.append(f"node {info.node_id}  ({info.nmt})")
        lines += [f"  {k:<16} {v}" for k, v in info.values.items()]
        lines += [f"  {p.text()}" for p in info.pdos]
        if info.malformed:
            lines.append(f"  {'malformed':<16} {info.malformed} SDO answers could not be parsed")
    return "\n".join(lines)
