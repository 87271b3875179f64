"""canopen's own master (canopen 2.4.1, unmodified) driving the simulated drive, as a user of
that package would: usable in-process (``run_master(bus, ...)``) or as a script inside a
network namespace (``python tests/canopen_client.py INTERFACE CHANNEL PORT FORCES OUT``).

What it does, in order, with the shipped EDS: NMT reset communication and the boot-up, SDO
reads of 0x1000 and 0x1018, ``tpdo.read()`` and ``rpdo.read()``, TPDO1 made synchronous with
``PdoMap.save()``, ``setup_402_state_machine()``, mode CST through ``op_mode``, NMT
OPERATIONAL, ``node.state = 'OPERATION ENABLED'`` with its ``SyncProducer`` running, then
one SYNC per step (``sync.transmit()``) with the step's target torque sent by RPDO before it,
reading the position from TPDO1 after each SYNC; finally Disable voltage.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

import canopen

ROOT = Path(__file__).resolve().parents[1]
EDS = str(ROOT / "configs" / "canopen" / "crane_drive.eds")


def _until_quiet(tpdo, quiet_s: float = 0.3, limit_s: float = 10.0) -> None:
    """Until no TPDO1 came for ``quiet_s``: the TPDOs of the producer's last SYNCs are in (a
    slow host, the emulated guest, may still be answering SYNCs queued well before)."""
    end = time.monotonic() + limit_s
    with tpdo.receive_condition:
        while time.monotonic() < end:
            before = tpdo.timestamp
            if not tpdo.receive_condition.wait_for(lambda: tpdo.timestamp != before, quiet_s):
                return
    raise AssertionError(f"TPDO1 still coming {limit_s} s after the SYNC producer stopped")


def run_master(bus, forces_permille: list[int], node_id: int = 1,
               sync_period_s: float = 0.005) -> dict:
    """``sync_period_s``: the period of canopen's ``SyncProducer`` while the drive is
    enabled (an emulated guest's drive needs longer than 5 ms a SYNC)."""
    net = canopen.Network(bus)
    net.connect()
    try:
        node = canopen.BaseNode402(node_id, EDS)
        net.add_node(node)
        booted = threading.Event()
        node.nmt.add_heartbeat_callback(lambda state: booted.set() if state == 0 else None)
        node.nmt.state = "RESET COMMUNICATION"
        assert booted.wait(5), "no boot-up after NMT reset communication"
        out = {"device_type": node.sdo[0x1000].raw,
               "identity": [node.sdo[0x1018][s].raw for s in (1, 2, 3, 4)],
               "nmt_after_boot": node.nmt.state}
        node.tpdo.read()
        node.rpdo.read()
        out["tpdo1"] = [v.name for v in node.tpdo[1].map]
        out["rpdo1"] = [v.name for v in node.rpdo[1].map]
        node.tpdo[1].trans_type = 1  # on every SYNC
        node.tpdo[1].save()
        node.setup_402_state_machine()
        node.op_mode = "CYCLIC SYNCHRONOUS TORQUE"
        out["mode_display"] = node.sdo[0x6061].raw
        node.nmt.state = "OPERATIONAL"
        net.sync.start(sync_period_s)
        try:
            node.state = "OPERATION ENABLED"
        finally:
            net.sync.stop()
        tpdo = node.tpdo[1]
        _until_quiet(tpdo)
        out["state"] = node.state
        positions = []
        for f in forces_permille:
            node.rpdo[1]["Target torque"].raw = f
            node.rpdo[1].transmit()
            with tpdo.receive_condition:  # the TPDO may come before a wait would start
                before = tpdo.timestamp
                net.sync.transmit()
                assert tpdo.receive_condition.wait_for(
                    lambda: tpdo.timestamp != before, 2.0), "no TPDO1 after SYNC"
            positions.append(tpdo["Position actual value"].raw)
        out["positions"] = positions
        node.rpdo[1]["Target torque"].raw = 0
        node.rpdo[1]["Controlword"].raw = 0x00  # Disable voltage
        node.rpdo[1].transmit()
        net.sync.transmit()
        time.sleep(0.05)
        return out
    finally:
        net.disconnect()


if __name__ == "__main__":
    import can

    from hil.bus.echo import EchoFreeBus

    interface, channel, port, forces, out_path = sys.argv[1:6]
    kwargs = {"interface": interface, "channel": channel}
    if interface == "udp_multicast":
        kwargs.update(port=int(port), hop_limit=1, fd=False)
    raw = can.Bus(**kwargs)
    bus = EchoFreeBus(raw) if interface == "udp_multicast" else raw
    result = run_master(bus, json.loads(forces))
    Path(out_path).write_text(json.dumps(result))
