"""The master's CiA 301 services, on canopen's ``Network``: bringing a network up from its
network file, and scanning a bus (``crane-hil probe``).

``configure`` runs before the cyclic phase, with canopen's notifier reading the bus, in the
order of a Lely (ros2_canopen) master:

1. NMT reset communication to all nodes, waiting for every node's boot-up (listening starts
   before the reset is sent; ``master.boot_time``);
2. identity, every node before any is configured: device type 0x1000 (the profile must fit
   the node's role) and 0x1018, compared with the network file's ``vendor_id``,
   ``product_code``, ``revision_number``, ``serial_number`` where it gives them; in lockstep
   the drive's 0x2001 must be 1 (it steps once per SYNC);
3. configuration, per node, of what its EDS has: 0x1006 = 0, 0x1019 = the SYNC counter
   overflow, 0x1006 = the SYNC period (each only where present: CiA 301 makes them optional
   for a SYNC consumer); each PDO of the network file remapped in the order CiA 301
   prescribes (invalidate the COB-ID, transmission type, event timer, count 0, entries,
   count, validate); the heartbeat producer 0x1017 and, for a node with
   ``heartbeat_consumer: true``, its consumer of the master's heartbeat 0x1016 (master node
   id << 16 | ``master.heartbeat_producer`` x ``master.heartbeat_multiplier`` ms, in the entry
   Lely's dcfgen picks); the file's own SDO writes (sent even for an object the EDS lacks:
   the device's abort is the error);
4. read back: the units (0x6076, 0x608F, 0x6092, 0x6001, 0x6002), the max torque 0x6072 from
   the force limit (a drive without it: the master clips), the mode in effect 0x6061, the
   drive's own watchdog where it has the bench's objects for it (0x2002 SYNC loss, 0x2003
   RPDO timeout: the master's watchdog follows it, ``hil.control.timing``) and every PDO as
   the device now holds it, compiled into codecs;
5. NMT start; the heartbeats are consumed from then on (``hil.control.link.Watch``), and
   the master's own is sent (``hil.control.heartbeat``).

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
from hil.canopen.od import DRIVE_UNITS, ENCODER_UNITS, Scaling, consumer_heartbeat_sub
from hil.canopen.pdo import Pdo, compile_pdo, entry, mapped_variables
from hil.errors import NodeError

PROFILES = {"drive": 402, "encoder": 406}
IDENTITY = ((1, "vendor"), (2, "product"), (3, "revision"), (4, "serial"))
IDENTITY_KEYS = {"vendor": "vendor_id", "product": "product_code",
                 "revision": "revision_number", "serial": "serial_number"}
STEPS_PER_SYNC = 0x2001  # the bench's drive: 1 = it steps its plant once per SYNC
# the bench's drive: its watchdog, SYNC loss (periods of 0x1006) and RPDO timeout (SYNCs)
WATCHDOG_OBJECTS = (0x2002, 0x2003)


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
    # the drive has no max torque 0x6072: the master clips the target torque to this (per
    # mille), else None (the drive clips it)
    master_limit_permille: int | None = None
    # SYNCs the drive's own watchdog waits (the longer of 0x2002 and 0x2003); 0: none declared
    drive_watchdog_syncs: int = 0


class Master:
    """``with Master(raw_bus, network, event) as m: cfg = m.configure(period_s, limit_n)``."""

    def __init__(self, bus, network: Network, event: Callable[[str, str], None]):
        self.network = network
        self._event = event
        self.net = canopen.Network(bus)
        self.links: dict[str, NodeLink] = {}
        for name, params in network.nodes.items():
            remote = canopen.RemoteNode(params.node_id, str(network.eds_path(params)))
            remote.sdo.RESPONSE_TIMEOUT = network.sdo_timeout_ms(params) / 1000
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
            if value is not None and index not in link.remote.object_dictionary:
                # asked for by the network file, absent from the EDS: sent as 32 bits, and
                # the device's abort (0x06020000 if it lacks it) names what went wrong
                link.remote.sdo.download(index, sub, int(value).to_bytes(4, "little"))
                self._event("sdo", f"{what} = {value:#x} (not in its EDS)")
                return value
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
            waited = (f" (sdo_timeout_ms {self.network.sdo_timeout_ms(link.params)} of the "
                      "network file)" if isinstance(exc, SdoCommunicationError) else "")
            raise NodeError(f"{what}: SDO {'read' if value is None else 'write'} failed: "
                            f"{exc}{waited}") from exc

    # -- bring-up ----------------------------------------------------------------------
    def reset_and_wait_for_boot_ups(self) -> None:
        booted = {role: threading.Event() for role in self.links}
        for role, link in self.links.items():
            link.remote.nmt.add_heartbeat_callback(
                lambda state, ev=booted[role]: ev.set() if state == 0 else None)
        self.net.nmt.send_command(NMT_RESET_COMMUNICATION)  # to every node
        self._event("nmt", "reset communication (all nodes)")
        deadline = time.monotonic() + self.network.master.boot_time / 1000
        for role, ev in booted.items():
            if not ev.wait(max(0.0, deadline - time.monotonic())):
                link = self.links[role]
                raise NodeError(f"{link.name} (node {link.params.node_id}) sent no boot-up "
                                f"within {self.network.master.boot_time} ms of the NMT "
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
        if pdo.event_timer:
            self._sdo(link, comm, 5, pdo.event_timer)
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

    def _has(self, link: NodeLink, index: int, sub: int = 0) -> bool:
        """Whether the node's EDS has the object and it is writable: the master writes a
        communication object only where the device has it (CiA 301: 0x1006 and 0x1019 are
        optional for a SYNC consumer, 0x1016 and 0x1017 for every node)."""
        od = link.remote.object_dictionary
        if index not in od:
            return False
        obj = od[index]
        if hasattr(obj, "subindices"):
            if sub not in obj.subindices:
                return False
            obj = obj[sub]
        return "w" in obj.access_type

    def _check_identity(self, link: NodeLink) -> None:
        """Device type 0x1000 against the role and the EDS's, 0x1018 against the network file
        where it gives ``vendor_id``, ``product_code``, ``revision_number``, ``serial_number`` (as Lely's
        master checks a slave before it configures it)."""
        role, nid = link.params.role, link.params.node_id
        device_type = self._sdo(link, 0x1000, 0)
        if device_type & 0xFFFF != PROFILES[role]:
            raise NodeError(f"{link.name} (node {nid}) has device type 0x{device_type:08X}: "
                            f"profile {device_type & 0xFFFF}, not CiA {PROFILES[role]} as its "
                            f"role {role} needs")
        eds_type = link.remote.object_dictionary[0x1000].default
        if isinstance(eds_type, int) and device_type != eds_type:  # Lely: 0x1F84 from the DCF
            raise NodeError(f"{link.name} (node {nid}) has device type 0x{device_type:08X}, "
                            f"its EDS 0x{eds_type:08X}: another device than the EDS describes")
        link.identity = {n: self._sdo(link, 0x1018, s) for s, n in IDENTITY if
                         s <= 1 or self._readable(link, 0x1018, s)}
        self._event("identity", f"{link.name}: device type 0x{device_type:08X}, "
                    + ", ".join(f"{k} 0x{v:08X}" for k, v in link.identity.items()))
        for sub, name in IDENTITY:
            expected = getattr(link.params, IDENTITY_KEYS[name])
            if expected is not None and link.identity.get(name) != expected:
                raise NodeError(f"{link.name} (node {nid}) 0x1018:{sub} {name} is "
                                f"0x{link.identity.get(name, 0):08X}, the network file's "
                                f"{IDENTITY_KEYS[name]} 0x{expected:08X}: another device?")

    def _readable(self, link: NodeLink, index: int, sub: int) -> bool:
        obj = link.remote.object_dictionary.get(index)
        return obj is not None and sub in getattr(obj, "subindices", {})

    def _communication(self, link: NodeLink, period_s: float) -> None:
        """SYNC consumption (0x1006 off while 0x1019 is set, then the period), where the node
        has those objects; a node without them follows every SYNC it sees."""
        m = self.network.master
        if self._has(link, 0x1006):
            self._sdo(link, 0x1006, 0, 0)
        if self._has(link, 0x1019):
            self._sdo(link, 0x1019, 0, m.sync_overflow)
        if self._has(link, 0x1006):
            self._sdo(link, 0x1006, 0, round(period_s * 1e6))

    def _heartbeats(self, link: NodeLink) -> None:
        """The node's heartbeat producer 0x1017, and with ``heartbeat_consumer`` its consumer
        of the master's heartbeat 0x1016 (as Lely's master: the consumer time is the
        master's producer time x the master's ``heartbeat_multiplier``)."""
        p, m = link.params, self.network.master
        if self._has(link, 0x1017):
            self._sdo(link, 0x1017, 0, p.heartbeat_producer)
        elif p.heartbeat_producer:
            raise NodeError(f"{link.name} (node {p.node_id}) has no 0x1017 in its EDS: it "
                            f"cannot produce the heartbeat_producer {p.heartbeat_producer} ms "
                            "the network file asks for")
        if not p.heartbeat_consumer:
            return
        sub = consumer_heartbeat_sub(link.remote.object_dictionary, m.node_id)
        if sub is None:  # (netcheck refuses such a file before any process starts)
            raise NodeError(f"{link.name} (node {p.node_id}) has no free entry of 0x1016 in "
                            "its EDS: it cannot consume the master's heartbeat")
        self._sdo(link, 0x1016, sub, m.node_id << 16 | m.consumer_time_ms)

    def configure(self, period_s: float, force_limit_n: float,
                  lockstep: bool = False) -> Configured:
        """Brings the network up in the order of a Lely master: boot-up, identity, the
        configuration, NMT start (``lockstep``: only with a drive that steps per SYNC)."""
        m = self.network.master
        if m.sync_period is not None and abs(m.sync_period - period_s * 1e6) > 0.5:
            raise NodeError(f"network file: master.sync_period {m.sync_period} us differs "
                            f"from the scenario's controller.period_s {period_s} s")
        self.reset_and_wait_for_boot_ups()
        for link in self.links.values():
            self._check_identity(link)
        if lockstep:
            self._refuse_lockstep_unless_stepping(self.links["drive"])
        for link in self.links.values():
            self._communication(link, period_s)
            for kind in ("rpdo", "tpdo"):
                for number, pdo in sorted(getattr(link.params, kind).items()):
                    self._remap(link, kind, number, pdo)
            self._heartbeats(link)
            for w in link.params.sdo:
                self._sdo(link, w.index, w.sub_index, w.value)
        return self._read_back(force_limit_n)

    def _refuse_lockstep_unless_stepping(self, drive: NodeLink) -> None:
        """Lockstep time is the SYNC count: only a drive that steps its plant once per SYNC
        (0x2001 = 1, the bench's drive) runs it; one that integrates wall time would report a
        run that completed with a tracking far from MIL's."""
        nid = drive.params.node_id
        has = STEPS_PER_SYNC in drive.remote.object_dictionary
        value = self._sdo(drive, STEPS_PER_SYNC, 0) if has else None
        if value != 1:
            said = "has no 0x2001" if value is None else f"has 0x2001 = {value}"
            raise NodeError(f"lockstep refused: {drive.name} (node {nid}) {said} (steps per "
                            "SYNC = 1 in its EDS): it may not step once per SYNC; run it "
                            "in realtime")

    def _read_back(self, force_limit_n: float) -> Configured:
        """The units and the mode in effect, the max torque, every PDO as the devices hold
        it; then NMT start."""
        drive, enc = self.links["drive"], self.links["encoder"]
        scaling = Scaling.from_objects(
            {n: self._sdo(drive, i, s) for n, (i, s) in DRIVE_UNITS.items()},
            {n: self._sdo(enc, i, s) for n, (i, s) in ENCODER_UNITS.items()})
        drive_limits = self._has(drive, 0x6072)
        if drive_limits:
            self._sdo(drive, 0x6072, 0, scaling.force_limit_permille(force_limit_n))
        else:
            self._event("sdo", f"{drive.name} has no max torque 0x6072: the master clips the "
                        f"target torque to +-{force_limit_n:g} N itself")
        mode = self._sdo(drive, 0x6061, 0)
        watchdog = self._drive_watchdog_syncs(drive)
        for link in self.links.values():
            link.tpdos = self._read_pdos(link, "tpdo")
            link.rpdos = self._read_pdos(link, "rpdo")
        for link in self.links.values():
            link.remote.nmt.send_command(NMT_START)
            self._event("nmt", f"{link.name}: start")
        return Configured(scaling, drive, enc, mode,
                          None if drive_limits else scaling.force_limit_permille(force_limit_n),
                          watchdog)

    def _drive_watchdog_syncs(self, drive: NodeLink) -> int:
        """The SYNCs the drive's own watchdog waits, read by SDO as the configuration left them
        (0 = off): the longer of 0x2002 and 0x2003, for a drive whose EDS has the bench's
        manufacturer objects (0x2001 to 0x2003; on another drive those indices mean something
        else, or nothing); 0 when it has not."""
        od = drive.remote.object_dictionary
        if not all(i in od for i in (STEPS_PER_SYNC, *WATCHDOG_OBJECTS)):
            return 0
        return max(self._sdo(drive, i, 0) for i in WATCHDOG_OBJECTS)


def _bits(od, mapped) -> int:
    obj = od[mapped.index]
    var = obj[mapped.sub_index] if hasattr(obj, "subindices") else obj
    return len(var)
