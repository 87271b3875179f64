"""A stand-in for a real CiA 402 drive and CiA 406 encoder, built from canopen's ``LocalNode``
and the shipped EDS the way a user of that package would, independently of the bench's own
simulated devices: it boots PRE-OPERATIONAL with a boot-up message, answers SDO with
LocalNode's server, applies the PDO mappings the master leaves in its object dictionary, and
sends TPDOs on SYNC only. The physics is the crane FMU, one period per SYNC.

Deliberately plain: a dict state machine, ``set_data``/``get_data`` for every PDO object.
"""

from __future__ import annotations

import math
import struct
import threading
from pathlib import Path

import canopen

from hil.plant.fmu import CranePlant

ROOT = Path(__file__).resolve().parents[1] / "configs" / "canopen"
SW = {"SOD": 0x0250, "RTSO": 0x0231, "SO": 0x0233, "OE": 0x0237, "QS": 0x0217}


class LocalNodePlant:
    def __init__(self, bus, fmu, scenario):
        self.net = canopen.Network(bus)
        self.drive = canopen.LocalNode(1, str(ROOT / "crane_drive.eds"))
        self.enc = canopen.LocalNode(2, str(ROOT / "crane_encoder.eds"))
        self.sc = scenario
        self.period = scenario.controller.period_s
        self.plant = CranePlant(fmu, scenario.plant.fmu_start_values(), scenario.payload(0.0))
        self.lock = threading.Lock()
        self.state, self.operational, self.started, self.force = "SOD", False, False, 0.0
        self.pending: bytes | None = None
        self.rpdo: dict[int, list] = {}
        self.sdo_requests = 0
        for node in (self.drive, self.enc):
            self.net.add_node(node)
            self.net.unsubscribe(0, node.nmt.on_command)  # NMT: ours, with a boot-up
            node._write_callbacks.remove(node.nmt.on_write)
        self.drive.add_write_callback(self._on_write)
        self.drive.add_read_callback(self._on_read)
        self.enc.add_read_callback(self._on_read_encoder)
        self.net.subscribe(0x000, self._on_nmt)
        self.net.subscribe(0x080, self._on_sync)
        for node in (self.drive, self.enc):
            self.net.subscribe(0x600 + node.id, self._count_sdo)

    def start(self) -> None:
        self.net.connect()
        self._boot()
        self._stop = threading.Event()
        self._heartbeat = threading.Thread(target=self._produce_heartbeats, daemon=True)
        self._heartbeat.start()

    def stop(self) -> None:
        self._stop.set()
        self._heartbeat.join(1)
        self.net.disconnect()
        self.plant.close()

    def _produce_heartbeats(self) -> None:
        while not self._stop.wait(0.01):
            for node in (self.drive, self.enc):
                period = self._get(node, 0x1017) / 1000
                due = getattr(node, "_hb_due", 0.0)
                now = self._now()
                if period and now >= due:
                    node._hb_due = now + period
                    state = 0x05 if self.operational else 0x7F
                    self.net.send_message(0x700 + node.id, bytes((state,)))

    @staticmethod
    def _now() -> float:
        import time

        return time.monotonic()

    def _count_sdo(self, can_id, data, ts):
        self.sdo_requests += 1

    def _boot(self) -> None:
        self.operational = False
        for node in (self.drive, self.enc):
            self.net.send_message(0x700 + node.id, b"\x00")

    def _on_nmt(self, can_id, data, ts):
        command, target = data[0], data[1]
        with self.lock:
            if command in (0x81, 0x82) and target in (0, 1):
                for node in (self.drive, self.enc):
                    for index in [i for i in node.data_store if 0x1000 <= i < 0x2000]:
                        del node.data_store[index]
                self._boot()
            elif command == 0x01 and target in (0, 1):
                self.operational = True
                rx = self._get(self.drive, 0x1400, 1) & 0x7FF
                self.net.subscribe(rx, self._on_rpdo)
            elif command in (0x02, 0x80):
                self.operational = False

    @staticmethod
    def _get(node, index, sub=0):
        obj = node.object_dictionary[index]
        var = obj[sub] if hasattr(obj, "subindices") else obj
        return var.decode_raw(node.get_data(index, sub))

    def _mapping(self, node, index):
        return [(e >> 16, (e >> 8) & 0xFF, e & 0xFF)
                for e in (self._get(node, index, s)
                          for s in range(1, self._get(node, index, 0) + 1))]

    # -- the CiA 402 objects ----------------------------------------------------------
    def _on_write(self, index, subindex, od, data):
        if index == 0x6040:
            cw = int.from_bytes(data, "little")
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

    def _on_read(self, index, subindex, od):
        x = self.plant.outputs()[0]
        return {0x6041: SW[self.state], 0x6064: round(x / 1e-6),
                0x6061: self._get_stored(0x6060), 0x6077: round(self.force / 0.1)}.get(index)

    def _get_stored(self, index):
        data = self.drive.data_store.get(index, {}).get(0)
        return int.from_bytes(data, "little", signed=True) if data else 0

    def _on_read_encoder(self, index, subindex, od):
        if index == 0x6004:
            unit = 2 * math.pi / 2 ** 22
            return round(self.plant.outputs()[1] / unit) % 2 ** 22
        return None

    # -- PDOs -------------------------------------------------------------------------
    def _on_rpdo(self, can_id, data, ts):
        with self.lock:
            self.pending = bytes(data)  # synchronous RPDO: acts at the next SYNC

    def _apply_rpdo(self, data: bytes) -> None:
        pos = 0
        for index, sub, bits in self._mapping(self.drive, 0x1600):
            self.drive.set_data(index, sub, data[pos:pos + bits // 8])
            pos += bits // 8

    def _tpdo(self, node, cob_id):
        data = b"".join(node.get_data(i, s)[: b // 8] for i, s, b in self._mapping(node, 0x1A00))
        self.net.send_message(cob_id, data)

    def _on_sync(self, can_id, data, ts):
        with self.lock:
            if not self.operational:
                return
            if self.started:
                self.plant.step(self.period, self.force, 0.0, 0.0, self.sc.payload(0.0))
            if self.pending is not None:
                self._apply_rpdo(self.pending)
                self.pending = None
            enabled = self.state == "OE" and self._get_stored(0x6060) == 10
            self.started = self.started or enabled
            target = struct.unpack("<h", self.drive.get_data(0x6071, 0))[0]
            limit = self._get(self.drive, 0x6072)
            self.force = max(-limit, min(limit, target)) * 0.1 if enabled else 0.0
            self._tpdo(self.drive, self._get(self.drive, 0x1800, 1) & 0x7FF)
            self._tpdo(self.enc, self._get(self.enc, 0x1800, 1) & 0x7FF)
