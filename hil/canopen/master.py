"""The master's CiA 301 services, on canopen's ``Network``: bringing a network up from its
network file, and scanning a bus (``crane-hil probe``).

``configure`` runs before the cyclic phase, with canopen's notifier reading the bus:

1. NMT reset communication to all nodes, waiting for every node's boot-up (listening starts
   before the reset is sent);
2. per node: device type 0x1000 (the profile must fit the node's role) and identity 0x1018;
   0x1006 = 0, 0x1019 = the SYNC counter overflow, 0x1006 = the SYNC period; each PDO of the
   network file remapped in the order CiA 301 prescribes (invalidate the COB-ID, transmission
   type, event timer, count 0, entries, count, validate); the heartbeat producer 0x1017; the
   file's own SDO writes; for the drive the max torque 0x6072 from the force limit;
3. read back: the mode in effect 0x6061, the units (0x6076, 0x608F, 0x6092, 0x6001, 0x6002)
   and every PDO as the device now holds it, compiled into codecs;
4. NMT start.

Then the notifier stops and the controller's loop reads the bus itself (``hil.control``).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import canopen
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from hil.canopen.cia301 import NMT_RESET_COMMUNICATION, NMT_START, PDO_INVALID
from hil.canopen.network import Network, NodeParams, pdo_cob_id
from hil.canopen.od import DRIVE_UNITS, ENCODER_UNITS, Scaling
from hil.canopen.pdo import Pdo, compile_pdo, entry, mapped_variables
from hil.errors import NodeError

PROFILES = {"drive": 402, "encoder": 406}
SDO_TIMEOUT_S = 1.0  # canopen's default 0.3 s is short for an emulated guest


@dataclass
class NodeLink:
    """A configured node, as the master sees it."""

    name: str
    params: NodeParams
    remote: canopen.RemoteNode
    tpdos: list[Pdo] = field(default_factory=list)
    rpdos: list[Pdo] = field(default_factory=list)
    identity: dict[str, int] = field(default_factory=dict)


@dataclass
class Configured:
    scaling: Scaling
    drive: NodeLink
    encoder: NodeLink
    mode_display: int


class Master:
    """``with Master(raw_bus, network, event) as m: cfg = m.configure(period_s, limit_n)``."""

    def __init__(self, bus, network: Network, event: Callable[[str, str], None]):
        self.network = network
        self._event = event
        self.net = canopen.Network(bus)
        self.links: dict[str, NodeLink] = {}
        for name, params in network.nodes.items():
            remote = canopen.RemoteNode(params.node_id, str(network.eds_path(params)))
            remote.sdo.RESPONSE_TIMEOUT = SDO_TIMEOUT_S
            self.net.add_node(remote)
            self.links[params.role] = NodeLink(name, params, remote)

    def __enter__(self) -> Master:
        self.net.connect()  # with a bus given: only canopen's notifier starts
        return self

    def __exit__(self, *exc) -> None:
        if self.net.notifier is not None:
            self.net.notifier.stop(1.0)  # the bus stays open: the loop reads it next
            self.net.notifier = None

    # -- SDO ---------------------------------------------------------------------------
    def _sdo(self, link: NodeLink, index: int, sub: int, value: int | None = None):
        what = f"{link.name} (node {link.params.node_id}) 0x{index:04X}:{sub}"
        try:
            var = link.remote.sdo[index]
            if not isinstance(link.remote.object_dictionary[index],
                              canopen.objectdictionary.ODVariable):
                var = var[sub]
            if value is None:
                return var.raw
            var.raw = value
            self._event("sdo", f"{what} = {value:#x}" if isinstance(value, int)
                        else f"{what} = {value!r}")
            return value
        except SdoAbortedError as exc:
            raise NodeError(f"{what}: SDO {'read' if value is None else 'write'} aborted: "
                            f"{exc}") from exc
        except (SdoCommunicationError, KeyError) as exc:
            raise NodeError(f"{what}: SDO {'read' if value is None else 'write'} failed: "
                            f"{exc}") from exc

    # -- bring-up ----------------------------------------------------------------------
    def reset_and_wait_for_boot_ups(self) -> None:
        booted = {role: threading.Event() for role in self.links}
        for role, link in self.links.items():
            link.remote.nmt.add_heartbeat_callback(
                lambda state, ev=booted[role]: ev.set() if state == 0 else None)
        self.net.nmt.send_command(NMT_RESET_COMMUNICATION)  # to every node
        self._event("nmt", "reset communication (all nodes)")
        deadline = time.monotonic() + self.network.master.boot_timeout_ms / 1000
        for role, ev in booted.items():
            if not ev.wait(max(0.0, deadline - time.monotonic())):
                link = self.links[role]
                raise NodeError(f"{link.name} (node {link.params.node_id}) sent no boot-up "
                                f"within {self.network.master.boot_timeout_ms} ms of the NMT "
                                "reset communication: is it on the bus, with this node id?")
            self._event("nmt", f"{self.links[role].name}: boot-up")

    def _remap(self, link: NodeLink, kind: str, number: int, pdo) -> None:
        comm = (0x1800 if kind == "tpdo" else 0x1400) + number - 1
        mapping = comm + 0x200
        cob_id = pdo_cob_id(kind, number, link.params.node_id, pdo.cob_id)
        od = link.remote.object_dictionary
        variables = mapped_variables(od, [entry(m.index, m.sub_index, _bits(od, m))
                                          for m in pdo.mapping], f"{link.name} {kind} {number}")
        self._sdo(link, comm, 1, cob_id | PDO_INVALID)
        self._sdo(link, comm, 2, pdo.transmission)
        if pdo.event_timer_ms:
            self._sdo(link, comm, 5, pdo.event_timer_ms)
        self._sdo(link, mapping, 0, 0)
        for i, v in enumerate(variables, 1):
            self._sdo(link, mapping, i, entry(v.index, v.sub, v.bits))
        self._sdo(link, mapping, 0, len(variables))
        if pdo.enabled:
            self._sdo(link, comm, 1, cob_id)

    def _read_pdos(self, link: NodeLink, kind: str) -> list[Pdo]:
        """Every valid PDO of the device as it holds it now (by SDO)."""
        base = 0x1800 if kind == "tpdo" else 0x1400
        od = link.remote.object_dictionary
        out = []
        for comm in sorted(i for i in od.indices if base <= i < base + 0x200):
            cob = self._sdo(link, comm, 1)
            count = self._sdo(link, comm + 0x200, 0)
            if cob & PDO_INVALID or not count:
                continue
            number = comm - base + 1
            name = f"{link.name.upper()}_{kind.upper()}{number}"
            entries = [self._sdo(link, comm + 0x200, s) for s in range(1, count + 1)]
            variables = mapped_variables(od, entries, name)
            out.append(compile_pdo(name, number, cob & 0x7FF, self._sdo(link, comm, 2),
                                   variables, saturate=frozenset(v.name for v in variables)))
        return out

    def configure(self, period_s: float, force_limit_n: float) -> Configured:
        m = self.network.master
        if m.sync_period is not None and abs(m.sync_period - period_s * 1e6) > 0.5:
            raise NodeError(f"network file: master.sync_period {m.sync_period} us differs "
                            f"from the scenario's controller.period_s {period_s} s")
        self.reset_and_wait_for_boot_ups()
        for role, link in self.links.items():
            device_type = self._sdo(link, 0x1000, 0)
            if device_type & 0xFFFF != PROFILES[role]:
                raise NodeError(f"{link.name} (node {link.params.node_id}) has device type "
                                f"0x{device_type:08X}: profile {device_type & 0xFFFF}, not "
                                f"CiA {PROFILES[role]} as its role {role} needs")
            link.identity = {n: self._sdo(link, 0x1018, s) for s, n in
                             ((1, "vendor"), (2, "product"), (3, "revision"), (4, "serial"))}
            self._event("identity", f"{link.name}: device type 0x{device_type:08X}, "
                        + ", ".join(f"{k} 0x{v:08X}" for k, v in link.identity.items()))
            self._sdo(link, 0x1006, 0, 0)
            self._sdo(link, 0x1019, 0, m.sync_overflow)
            self._sdo(link, 0x1006, 0, round(period_s * 1e6))
            for kind in ("rpdo", "tpdo"):
                for number, pdo in sorted(getattr(link.params, kind).items()):
                    self._remap(link, kind, number, pdo)
            self._sdo(link, 0x1017, 0, link.params.heartbeat_producer)
            for w in link.params.sdo:
                self._sdo(link, w.index, w.sub_index, w.value)
        drive, enc = self.links["drive"], self.links["encoder"]
        scaling = Scaling.from_objects(
            {n: self._sdo(drive, i, s) for n, (i, s) in DRIVE_UNITS.items()},
            {n: self._sdo(enc, i, s) for n, (i, s) in ENCODER_UNITS.items()})
        self._sdo(drive, 0x6072, 0, scaling.force_limit_permille(force_limit_n))
        mode = self._sdo(drive, 0x6061, 0)
        for link in self.links.values():
            link.tpdos = self._read_pdos(link, "tpdo")
            link.rpdos = self._read_pdos(link, "rpdo")
        for link in self.links.values():
            link.remote.nmt.send_command(NMT_START)
            self._event("nmt", f"{link.name}: start")
        return Configured(scaling, drive, enc, mode)


def _bits(od, mapped) -> int:
    obj = od[mapped.index]
    var = obj[mapped.sub_index] if hasattr(obj, "subindices") else obj
    return len(var)
