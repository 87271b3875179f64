"""The controller's view of the configured plant devices: which PDO carries what, in SI units.

``PlantLink`` is built from what the master read back from the devices
(``hil.canopen.master.Configured``): the drive's TPDO with the statusword 0x6041 and the
position 0x6064, the encoder's TPDO with the position value 0x6004, the drive's RPDO with the
controlword 0x6040 and the target torque 0x6071. Values are converted through the object
dictionary's units (``Scaling``). A TPDO that also maps 0x2000 echoes the SYNC counter, which
tells a stale TPDO from a fresh one.

``Watch`` is the heartbeat and EMCY consumer: the time each node was last heard, its NMT
state (and when it changed: a node that stopped sending PDOs because a foreign NMT command
stopped or reset it said so in its heartbeat or boot-up, which is the cause to report, not
the silence that followed), and the EMCYs it sent. ``drain`` empties the receive queue of TPDOs that came too late.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

from hil.canopen.cia301 import INITIALISING, NMT_STATE_NAMES, OPERATIONAL
from hil.canopen.cia402 import MODE_CST
from hil.canopen.master import Configured, NodeLink
from hil.canopen.pdo import Pdo
from hil.errors import FrameError, NodeError, StopRun

_EMCY = struct.Struct("<HB5s")
NAN = float("nan")


def _pdo_with(link: NodeLink, pdos: list[Pdo], index: int, what: str) -> Pdo:
    for pdo in pdos:
        if index in pdo.indices:
            return pdo
    raise NodeError(f"{link.name} (node {link.params.node_id}) maps 0x{index:04X} ({what}) "
                    "in none of its PDOs: check the network file's mapping")


class PlantLink:
    def __init__(self, cfg: Configured, sync_overflow: int):
        s = cfg.scaling
        self.scaling = s
        drive, enc = cfg.drive, cfg.encoder
        self.tpdo = _pdo_with(drive, drive.tpdos, 0x6064, "position actual value")
        self.enc = _pdo_with(enc, enc.tpdos, 0x6004, "position value")
        self.rpdo = _pdo_with(drive, drive.rpdos, 0x6071, "target torque")
        if 0x6041 not in self.tpdo.indices or 0x6040 not in self.rpdo.indices:
            raise NodeError(f"{drive.name}: the statusword 0x6041 must share a TPDO with "
                            "0x6064, and the controlword 0x6040 the RPDO with 0x6071")
        self.tpdo_id, self.enc_id, self.rpdo_id = (self.tpdo.cob_id, self.enc.cob_id,
                                                   self.rpdo.cob_id)
        ti, ei = self.tpdo.indices, self.enc.indices

        self._angle = ei.index(0x6004)
        self._tpdo_echo = ti.index(0x2000) if 0x2000 in ti else None
        # drive_values(data, counter): (statusword, x [m], applied force [N], fresh)
        self.drive_values = _drive_reader(self.tpdo, s, self._tpdo_echo)
        self._enc_echo = ei.index(0x2000) if 0x2000 in ei else None
        self.tpdo_decode, self.enc_decode = self.tpdo.codec.decode, self.enc.codec.decode
        self.m_per_inc = s.position_m_per_increment
        self.n_per_pm = s.force_n_per_permille
        self.nodes = {drive.params.node_id: drive, enc.params.node_id: enc}
        self.rpdo_data = _rpdo_encoder(self.rpdo, self.n_per_pm, cfg.master_limit_permille)
        # The SYNC of tick i is syncs[i % slots]: (its data, the counter its TPDOs echo). The
        # counter (CiA 301: 1..overflow) advances with every tick, also the ones skipped, so
        # the drive counts a skipped tick as a lost SYNC slot; overflow 0: SYNC without data.
        # A table, so that the 1 kHz path builds no bytes object for its SYNC.
        self.slots = sync_overflow or 1
        self.syncs = tuple((bytes((c,)), c) for c in range(1, sync_overflow + 1)) or ((b"", 0),)
        self.sync_senders: tuple = ()  # each slot's SYNC ready to go on one bus (ready_syncs)

    def ready_syncs(self, make) -> None:
        """Each slot's SYNC made ready to send, once (``make``: ``hil.bus.transport.
        frame_maker`` of the bus): ``sync_senders[i % slots]()`` sends the SYNC of tick i."""
        self.sync_senders = tuple(make(0x080, data) for data, _ in self.syncs)

    @property
    def checks_counter(self) -> bool:
        return self._tpdo_echo is not None or self._enc_echo is not None

    def angle(self, data: bytes, counter: int) -> tuple[float, bool]:
        """(phi [rad], fresh) of the encoder's TPDO."""
        v = self.enc_decode(data)
        fresh = self._enc_echo is None or v[self._enc_echo] == counter
        return self.scaling.angle_rad(v[self._angle]), fresh


def _drive_reader(tpdo: Pdo, s, echo: int | None) -> Callable[[bytes, int], tuple]:
    """``drive_values(data, counter)``: (statusword, x [m], applied force [N], fresh) of the
    drive's TPDO. The applied force is 0x6077's, 0 whenever the TPDO maps 0x6061 (mode of
    operation display) and shows a mode other than cyclic synchronous torque (a drive applies
    no force outside it), NaN when it maps no 0x6077 (``hil.control.applied``)."""
    ti, decode, m_per_inc, n_per_pm = (tpdo.indices, tpdo.codec.decode,
                                       s.position_m_per_increment, s.force_n_per_permille)
    sw, pos = ti.index(0x6041), ti.index(0x6064)
    torque = ti.index(0x6077) if 0x6077 in ti else None
    mode = ti.index(0x6061) if 0x6061 in ti else None

    def drive_values(data: bytes, counter: int) -> tuple[int, float, float, bool]:
        v = decode(data)
        applied = (NAN if torque is None else 0.0 if mode is not None and v[mode] != MODE_CST
                   else v[torque] * n_per_pm)
        return v[sw], v[pos] * m_per_inc, applied, echo is None or v[echo] == counter
    return drive_values


def _rpdo_encoder(rpdo: Pdo, n_per_permille: float,
                  limit_permille: int | None = None) -> Callable[[int, float], bytes]:
    """``rpdo_data(controlword, force_n)``: the RPDO's frame data, the other mapped objects 0.
    The link knows the mapping and the units, so the conversion of newtons into the target
    torque's per mille is compiled into the RPDO's encoder (``MessageCodec.bound_encoder``):
    one call from the law's force to the frame's bytes, nothing built per cycle.
    ``limit_permille``: a drive without max torque 0x6072 gets its target torque clipped to
    that here."""
    order = rpdo.indices
    torque = "force_n / _n_per_permille" if limit_permille is None else \
        "max(-_limit, min(_limit, round(force_n / _n_per_permille)))"
    values = tuple("controlword" if i == 0x6040 else torque if i == 0x6071 else "0"
                   for i in order)
    return rpdo.codec.bound_encoder(("controlword", "force_n"), values,
                                    {"_n_per_permille": n_per_permille,
                                     "_limit": limit_permille})


class Watch:
    """Heartbeat and EMCY consumer for the plant's nodes."""

    def __init__(self, link: PlantLink, network, now: float, event,
                 time_s: Callable[[], float] = lambda: 0.0):
        self._event = event
        self._time_s = time_s  # the run's time [s] (the cycle's), for when a state changed
        self.changes: list[tuple[float, int, int]] = []  # (t [s], node id, NMT state)
        master = network.master
        self.names = {nid: n.name for nid, n in link.nodes.items()}
        self.limits = {nid: n.params.heartbeat_producer
                       * (n.params.heartbeat_multiplier or master.heartbeat_multiplier) / 1000
                       for nid, n in link.nodes.items()
                       if master.heartbeat_consumer and n.params.heartbeat_producer}
        self.last_seen = dict.fromkeys(self.limits, now)
        self.state = dict.fromkeys(self.names, 0x05)
        self._deadline = min((now + t for t in self.limits.values()), default=float("inf"))
        self.emcy: list[tuple[int, int, int]] = []  # (node id, code, register)

    def on_frame(self, cob_id: int, data: bytes, now: float) -> bool:
        """Heartbeats and EMCYs of the plant's nodes; False for any other frame, a
        ``FrameError`` for one on their COB-IDs that is none (``_check``)."""
        nid = cob_id & 0x7F
        if nid not in self.names:
            return False
        self._check(cob_id, data)
        if cob_id & 0x780 == 0x700:
            if nid in self.last_seen:
                self.last_seen[nid] = now
                self._deadline = min(t + self.limits[i] for i, t in self.last_seen.items())
            if data[0] != self.state[nid] or data[0] == INITIALISING:  # (every boot-up)
                self.state[nid] = data[0]
                self.changes.append((self._time_s(), nid, data[0]))
                self._event("nmt", f"{self.names[nid]} reports "
                                   f"{NMT_STATE_NAMES.get(data[0], hex(data[0]))}")
            return True
        if cob_id & 0x780 == 0x080:
            code, register, _ = _EMCY.unpack(data)
            self.emcy.append((nid, code, register))
            self._event("emcy", f"{self.names[nid]}: EMCY 0x{code:04X} (error register "
                                f"0x{register:02X})" + (" error reset" if code == 0 else ""))
            return True
        return False

    def _check(self, cob_id: int, data: bytes) -> None:
        """CiA 301: a heartbeat is 1 byte, an NMT state (a boot-up 0); an EMCY 8 bytes. A
        frame on a node's heartbeat ID that is no heartbeat does not count as the node heard
        (nor changes the state it reports)."""
        name = self.names[cob_id & 0x7F]
        if cob_id & 0x780 == 0x700 and (len(data) != 1 or data[0] not in NMT_STATE_NAMES):
            raise FrameError(f"heartbeat of {name}: {data.hex() or 'no data'}, not 1 byte with "
                             "an NMT state (CiA 301)", value=bytes(data))
        if cob_id & 0x780 == 0x080 and len(data) != 8:
            raise FrameError(f"EMCY of {name}: {len(data)} bytes (CiA 301: 8)",
                             value=bytes(data), allowed="8")

    def check(self, now: float) -> None:
        """Ends the run (``StopRun``, node_lost) when a node's heartbeat is overdue (the
        consumer time)."""
        if now <= self._deadline:
            return
        for nid, seen in self.last_seen.items():
            if now - seen > self.limits[nid]:
                raise StopRun("node_lost", f"heartbeat of {self.names[nid]} (node {nid}) lost: "
                              f"none for {(now - seen) * 1e3:.0f} ms (consumer time "
                              f"{self.limits[nid] * 1e3:.0f} ms)")

    def nmt_cause(self) -> str:
        """Why a node sends no PDO, as its NMT state said it (heartbeat, boot-up): the first
        node not OPERATIONAL, since when, and whether it booted (was reset) on the way; ""
        when every node is OPERATIONAL."""
        for nid, name in self.names.items():
            if self.state[nid] == OPERATIONAL:
                continue
            mine = [(t, s) for t, i, s in self.changes if i == nid]
            if not mine:
                return f"{name} reports {NMT_STATE_NAMES.get(self.state[nid], '?')}"
            t, s = mine[-1]
            boot = next((t for t, s in reversed(mine) if s == INITIALISING), None)
            said = (f"{name} was reset (NMT boot-up at t = {boot:.3f} s)" if boot is not None
                    else f"{name} left OPERATIONAL")
            if s != INITIALISING:
                said += (f", reports {NMT_STATE_NAMES.get(s, hex(s))} since t = {t:.3f} s "
                         "(NMT heartbeat)")
            return said + ": it sends no PDO"
        return ""

    def last_emcy(self) -> str:
        if not self.emcy:
            return ""
        nid, code, register = self.emcy[-1]
        return f"EMCY 0x{code:04X} from {self.names[nid]}"


def drain(bus, link: PlantLink, other: Callable, reject: Callable[[str, str], None]) -> int:
    """Reads what waits on ``bus`` without waiting: the plant's TPDOs are decoded (a
    malformed one goes to ``reject``) and dropped, every other frame goes to ``other``.
    Returns how many TPDOs were dropped."""
    dropped = 0
    decode = {link.tpdo_id: link.tpdo_decode, link.enc_id: link.enc_decode}
    while (msg := bus.recv(0.0)) is not None:
        if msg.arbitration_id in decode and not (msg.is_extended_id or msg.is_remote_frame
                                                 or msg.is_error_frame):
            try:
                decode[msg.arbitration_id](bytes(msg.data))
                dropped += 1
            except FrameError as exc:
                reject("malformed", str(exc))
        else:
            other(msg)
    return dropped
