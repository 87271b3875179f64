"""A standard CiA 402 cyclic-synchronous-torque drive and CiA 406 encoder the bench never saw,
on canopen's ``LocalNode``, from EDS files written for the tests (``write_eds``:
``tests/data/foreign_drive.eds``, ``tests/data/foreign_encoder.eds``): node ids chosen by the
caller (3 and 4 in the tests), PDO transmission type 255 and heartbeat 0 by default, default
mappings unlike the bench's (drive TPDO1 statusword only, RPDO1 controlword only), and none of
the bench drive's optional objects (no 0x1006, 0x1019, 0x1016, 0x1029, 0x6007, 0x6072,
0x605A, 0x603F, no manufacturer objects: nothing says it steps once per SYNC).

LocalNode answers SDO only: it sends no TPDO on SYNC and applies no RPDO, so the devices carry
a small PDO engine of their own (``PdoEngine``: synchronous RPDOs act at the next SYNC,
synchronous TPDOs go every n-th SYNC, from the mappings the master left in the object
dictionary), NMT with a boot-up and the CiA 301 reset of the communication objects, and a
heartbeat producer by 0x1017. The physics is the project's crane FMU (``CranePlant``), stepped
on each SYNC by the wall time since the previous one, as a physical drive integrates: the
tracking of a real-time run is compared with the MIL run's, whose time is exact.

    python tests/foreign_devices.py CHANNEL PORT DRIVE_ID ENCODER_ID SCENARIO FMU SECONDS
"""

from __future__ import annotations

import contextlib
import math
import os
import struct
import sys
import threading
import time
from pathlib import Path

import canopen

DATA = Path(__file__).resolve().parent / "data"
# statusword by state (CiA 402 Table 30, bit 12 set in CST OPERATION ENABLED, bit 9 remote)
SW = {"SOD": 0x0250, "RTSO": 0x0231, "SO": 0x0233, "OE": 0x1237, "QS": 0x0217}
RATED_FORCE_MN = 50_000          # 1 per mille = 0.05 N
INCREMENTS, FEED_UM = 4096, 2000  # 4096 increments per 2 mm of travel
ENC_UNITS = 1 << 16               # 16-bit single turn


def _var(index, sub, name, dtype, access, default, mappable=0):
    head = f"[{index:04X}]" if sub is None else f"[{index:04X}sub{sub:X}]"
    return (f"{head}\nParameterName={name}\nObjectType=0x7\nDataType={dtype:#06x}\n"
            f"AccessType={access}\nDefaultValue={default}\nPDOMapping={mappable}\n")


def _record(index, name, subs):
    out = [f"[{index:04X}]\nParameterName={name}\nObjectType=0x9\nSubNumber={len(subs) + 1}\n",
           _var(index, 0, "Highest sub-index supported", 5, "ro", max(s[0] for s in subs))]
    return out + [_var(index, *s) for s in subs]


def _pdo(comm, mapping, kind, entries):
    subs = [(1, "COB-ID", 7, "rw", f"$NODEID+{0x180 if kind == 't' else 0x200:#x}"),
            (2, "Transmission type", 5, "rw", 255)]
    if kind == "t":
        subs += [(3, "Inhibit time", 6, "rw", 0), (5, "Event timer", 6, "rw", 0)]
    maps = [(i, f"Mapped object {i}", 7, "rw", entries[i - 1] if i <= len(entries) else 0)
            for i in range(1, 9)]
    return (_record(comm, "PDO communication parameter", subs)
            + [f"[{mapping:04X}]\nParameterName=PDO mapping\nObjectType=0x9\nSubNumber=9\n",
               _var(mapping, 0, "Number of mapped objects", 5, "rw", len(entries))]
            + [_var(mapping, *m) for m in maps])


def write_eds(path: Path, kind: str) -> None:
    """The EDS of the foreign drive (``kind`` drive) or encoder (``encoder``)."""
    drive = kind == "drive"
    objs = [_var(0x1000, None, "Device type", 7, "ro",
                 "0x00020192" if drive else "0x00010196"),
            _var(0x1001, None, "Error register", 5, "ro", 0),
            _var(0x1017, None, "Producer heartbeat time", 6, "rw", 0),
            *_record(0x1018, "Identity", [(1, "Vendor-ID", 7, "ro", "0x00000A5A"),
                                         (2, "Product code", 7, "ro", 402 if drive else 406),
                                         (3, "Revision number", 7, "ro", 1)])]
    if drive:
        objs += _pdo(0x1400, 0x1600, "r", ["0x60400010"])
        objs += _pdo(0x1800, 0x1A00, "t", ["0x60410010"])
        objs += [_var(0x6040, None, "Controlword", 6, "rw", 0, 1),
                 _var(0x6041, None, "Statusword", 6, "ro", 0, 1),
                 _var(0x6060, None, "Modes of operation", 2, "rw", 0),
                 _var(0x6061, None, "Modes of operation display", 2, "ro", 0),
                 _var(0x6064, None, "Position actual value", 4, "ro", 0, 1),
                 _var(0x6071, None, "Target torque", 3, "rw", 0, 1),
                 _var(0x6076, None, "Motor rated torque", 7, "ro", RATED_FORCE_MN),
                 _var(0x6077, None, "Torque actual value", 3, "ro", 0, 1),
                 *_record(0x608F, "Position encoder resolution",
                          [(1, "Encoder increments", 7, "ro", INCREMENTS),
                           (2, "Motor revolutions", 7, "ro", 1)]),
                 *_record(0x6092, "Feed constant", [(1, "Feed", 7, "ro", FEED_UM),
                                                    (2, "Shaft revolutions", 7, "ro", 1)]),
                 _var(0x6502, None, "Supported drive modes", 7, "ro", "0x00000200")]
    else:
        objs += _pdo(0x1800, 0x1A00, "t", ["0x60040020"])
        objs += [_var(0x6001, None, "Measuring units per revolution", 7, "ro", ENC_UNITS),
                 _var(0x6002, None, "Total measuring range", 7, "ro", ENC_UNITS),
                 _var(0x6004, None, "Position value", 7, "ro", 0, 1)]
    indices = sorted({int(o[1:5], 16) for o in objs if o.startswith("[") and "sub" not in
                      o.split("\n")[0]})
    head = (f"[FileInfo]\nFileName={path.name}\nFileVersion=1\nFileRevision=0\nEDSVersion=4.0\n"
            f"Description=A standard CiA {'402 CST drive' if drive else '406 encoder'} for "
            "crane-hil's tests\nCreatedBy=tests/foreign_devices.py\n\n[DeviceInfo]\n"
            "VendorName=test vendor\nVendorNumber=0x00000A5A\nProductName=foreign "
            f"{kind}\nProductNumber={402 if drive else 406}\nRevisionNumber=1\n"
            "BaudRate_1000=1\nSimpleBootUpSlave=1\nGranularity=8\n"
            f"NrOfRXPDO={1 if drive else 0}\nNrOfTXPDO=1\nLSS_Supported=0\n\n"
            "[MandatoryObjects]\nSupportedObjects=3\n1=0x1000\n2=0x1001\n3=0x1018\n\n"
            f"[OptionalObjects]\nSupportedObjects={len(indices) - 3}\n"
            + "".join(f"{n}=0x{i:04X}\n" for n, i in
                      enumerate((i for i in indices if i not in (0x1000, 0x1001, 0x1018)), 1))
            + "\n[ManufacturerObjects]\nSupportedObjects=0\n\n")
    path.write_text(head + "\n".join(objs))


class PdoEngine:
    """What LocalNode lacks: PDOs by the mappings in its object dictionary."""

    def __init__(self, node: canopen.LocalNode):
        self.node = node
        self.pending: dict[int, bytes] = {}
        self.sync_count = 0
        self.tpdos: list = []
        self.rpdo_plan: dict = {}
        od = node.object_dictionary
        self.tpdo_comms = [i for i in sorted(od.indices) if 0x1800 <= i < 0x1A00]
        self.rpdo_comms = [i for i in sorted(od.indices) if 0x1400 <= i < 0x1600]

    def get(self, index, sub=0):
        obj = self.node.object_dictionary[index]
        var = obj[sub] if hasattr(obj, "subindices") else obj
        return var.decode_raw(self.node.get_data(index, sub))

    def _mapping(self, index):
        return [(e >> 16, (e >> 8) & 0xFF, e & 0xFF) for e in
                (self.get(index, s) for s in range(1, self.get(index, 0) + 1))]

    def rpdo_ids(self) -> dict[int, int]:
        return {self.get(c, 1) & 0x7FF: c for c in self.rpdo_comms if not self.get(c, 1) >> 31}

    def on_rpdo(self, comm: int, data: bytes) -> None:
        if self.rpdo_plan[comm][0] <= 240:
            self.pending[comm] = data  # synchronous: acts at the next SYNC
        else:
            self.apply(comm, data)

    def apply(self, comm: int, data: bytes) -> None:
        pos = 0
        for index, sub, n in self.rpdo_plan[comm][1]:
            self.node.set_data(index, sub, data[pos:pos + n])
            pos += n

    def apply_pending(self) -> None:
        for comm, data in self.pending.items():
            self.apply(comm, data)
        self.pending.clear()

    def plan(self) -> None:
        """The valid TPDOs as the master left them, fixed at NMT start (a mapping changes in
        PRE-OPERATIONAL only): (COB-ID, transmission type, mapped (index, sub, bytes))."""
        self.tpdos = [(self.get(c, 1) & 0x7FF, self.get(c, 2),
                       [(i, s, b // 8) for i, s, b in self._mapping(c + 0x200)])
                      for c in self.tpdo_comms if not self.get(c, 1) >> 31]
        self.rpdo_plan = {c: (self.get(c, 2), [(i, s, b // 8) for i, s, b in
                                               self._mapping(c + 0x200)])
                          for c in self.rpdo_comms if not self.get(c, 1) >> 31}

    def tpdos_on_sync(self, send) -> None:
        self.sync_count += 1
        for cob_id, trans, entries in self.tpdos:
            if 1 <= trans <= 240 and self.sync_count % trans == 0:
                send(cob_id, b"".join(self.node.get_data(i, s)[:n] for i, s, n in entries))


class ForeignDevices:
    """The drive and the encoder on one canopen ``Network``, stepping a ``CranePlant``."""

    def __init__(self, bus, drive_id: int, encoder_id: int, plant, scenario):
        self.net = canopen.Network(bus)
        self.drive = canopen.LocalNode(drive_id, str(DATA / "foreign_drive.eds"))
        self.enc = canopen.LocalNode(encoder_id, str(DATA / "foreign_encoder.eds"))
        self.pdo = {n.id: PdoEngine(n) for n in (self.drive, self.enc)}
        self.plant, self.sc = plant, scenario
        self.lock = threading.Lock()
        self.state, self.operational, self.force_n, self.last_sync = "SOD", False, 0.0, None
        self.started = False  # from the first SYNC in OPERATION ENABLED, CST
        self.stop = threading.Event()
        for node in (self.drive, self.enc):
            self.net.add_node(node)
            self.net.unsubscribe(0, node.nmt.on_command)  # NMT: ours, with a boot-up
            node._write_callbacks.remove(node.nmt.on_write)
        self.drive.add_write_callback(self._on_write)
        self.drive.add_read_callback(self._on_read)
        self.enc.add_read_callback(self._on_read_encoder)
        self.net.subscribe(0x000, self._on_nmt)
        self.net.subscribe(0x080, self._on_sync)

    def run(self, seconds: float) -> None:
        self.net.connect()
        self._boot()
        end = time.monotonic() + seconds
        due = {n.id: 0.0 for n in (self.drive, self.enc)}
        while not self.stop.wait(0.005) and time.monotonic() < end:
            for node in (self.drive, self.enc):  # heartbeat producer, 0x1017 ms
                period_s, now = self.pdo[node.id].get(0x1017) / 1000, time.monotonic()
                if period_s and now >= due[node.id]:
                    due[node.id] = now + period_s
                    self.net.send_message(0x700 + node.id,
                                          bytes((0x05 if self.operational else 0x7F,)))
        self.net.disconnect()

    def _boot(self) -> None:
        self.operational = False
        for node in (self.drive, self.enc):
            self.net.send_message(0x700 + node.id, b"\x00")

    def _on_nmt(self, can_id, data, ts):
        command, target = data[0], data[1]
        ids = (0, self.drive.id, self.enc.id)
        with self.lock:
            if command in (0x81, 0x82) and target in ids:
                for node in (self.drive, self.enc):  # CiA 301: communication objects reset
                    for index in [i for i in node.data_store if 0x1000 <= i < 0x2000]:
                        del node.data_store[index]
                self._boot()
            elif command == 0x01 and target in ids:
                self.operational = True
                for engine in self.pdo.values():
                    engine.plan()
                for cob, comm in self.pdo[self.drive.id].rpdo_ids().items():
                    self.net.subscribe(cob, lambda i, d, t, c=comm: self._on_rpdo(c, d))
            elif command in (0x02, 0x80) and target in ids:
                self.operational = False

    def _on_rpdo(self, comm, data):
        with self.lock:
            self.pdo[self.drive.id].on_rpdo(comm, bytes(data))

    def _on_write(self, index, subindex, od, data):
        if index == 0x6040:
            self._controlword(int.from_bytes(data, "little"))

    def _controlword(self, cw: int) -> None:
        """CiA 402 Table 27, the transitions a master uses."""
        s = self.state
        if not cw & 0x02:
            self.state = "SOD"
        elif not cw & 0x04:
            self.state = "QS" if s == "OE" else "SOD"
        elif cw & 0x0F == 0x06:
            self.state = "RTSO"
        elif cw & 0x0F == 0x07 and s in ("RTSO", "OE"):
            self.state = "SO"
        elif cw & 0x0F == 0x0F and s in ("RTSO", "SO", "QS"):
            self.state = "OE"

    def _mode(self) -> int:
        data = self.drive.data_store.get(0x6060, {}).get(0)
        return int.from_bytes(data, "little", signed=True) if data else 0

    def _on_read(self, index, subindex, od):
        return {0x6041: SW[self.state], 0x6061: self._mode(),
                0x6064: round(self.plant.outputs()[0] * INCREMENTS / (FEED_UM * 1e-6)),
                0x6077: round(self.force_n / (RATED_FORCE_MN / 1e6))}.get(index)

    def _on_read_encoder(self, index, subindex, od):
        if index == 0x6004:
            return round(self.plant.outputs()[1] / (2 * math.pi / ENC_UNITS)) % ENC_UNITS
        return None

    def _on_sync(self, can_id, data, ts):
        with self.lock:
            now, prev = time.monotonic(), self.last_sync
            self.last_sync = now
            if not self.operational:
                return
            drive = self.pdo[self.drive.id]
            if prev is not None and self.started:  # the wall time since the last SYNC
                dt = min(now - prev, 0.05)
                self.plant.step(dt, self.force_n, 0.0, 0.0, self.sc.payload(0.0))
            drive.apply_pending()
            enabled = self.state == "OE" and self._mode() == 10
            self.started = self.started or enabled
            target = struct.unpack("<h", self.drive.get_data(0x6071, 0))[0]
            self.force_n = target * RATED_FORCE_MN / 1e6 if enabled else 0.0
            for engine in self.pdo.values():
                engine.tpdos_on_sync(self.net.send_message)


def main(argv: list[str]) -> None:
    import can

    from hil.bus.echo import EchoFreeBus
    from hil.config.scenario import load_scenario
    from hil.plant.fmu import open_plant

    channel, port, drive_id, enc_id, scenario, fmu, seconds = argv
    sc = load_scenario(scenario)
    raw = can.Bus(interface="udp_multicast", channel=channel, port=int(port), hop_limit=1,
                  fd=False)
    plant = open_plant(sc, fmu)
    # a drive's firmware runs at real-time priority: SCHED_FIFO 60 (the bench drive's), here
    # inherited by canopen's notifier thread, which runs the PDO engine (at a load of 7 on 2
    # cores, as SCHED_OTHER it answered 2,970 of 4,061 SYNCs, in bursts up to 67 ms late)
    with contextlib.suppress(PermissionError, OSError, AttributeError):
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(60))
    devices = ForeignDevices(EchoFreeBus(raw), int(drive_id), int(enc_id), plant, sc)
    print("ready", flush=True)
    try:
        devices.run(float(seconds))
    finally:
        plant.close()


if __name__ == "__main__":
    main(sys.argv[1:])
