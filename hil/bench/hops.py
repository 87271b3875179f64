"""The floor of a lockstep cycle over UDP: the same four hops, and nothing else.

A lockstep cycle over the UDP bus is SYNC to the drive, its two TPDOs back, the RPDO to the
drive; the controller sends the RPDO with the next SYNC, the drive its two TPDOs in one go
(``hil.bus.base``: ``more``). This benchmark runs the same datagrams between two processes
in the same kind of private network namespace, on buses opened as the nodes open theirs
(``open_bus``: the same socket, the same receive path, the same sends), with no plant, no law,
no codec, no recording and no logger: a "master" that sends the SYNC and waits for both
TPDOs, a "device" that answers each SYNC with them. Its cycles per second are what lockstep
could reach on this machine, now; ``crane-hil bench`` gives the lockstep run's ratio to it.

``python -m hil.bench.hops device|master BUS.yaml CYCLES`` is one side (in the namespace);
``hop_floor(cycles)`` runs both and returns the master's JSON line.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SYNC, TPDO_DRIVE, TPDO_ENCODER, RPDO, STOP = 0x080, 0x181, 0x182, 0x201, 0x000
# the data lengths of configs/crane.dbc: SYNC 1 (the counter), DRIVE_TPDO1 8,
# ENCODER_TPDO1 4, DRIVE_RPDO1 4
SYNC_DATA, DRIVE_DATA, ENCODER_DATA, RPDO_DATA = b"\x01", bytes(8), bytes(4), bytes(4)
WARMUP = 200  # cycles before the clock starts (caches, the first wake-ups)


def device(bus) -> int:
    """Answers every SYNC with the two TPDOs, in one go, until the master's STOP frame."""
    bus.own_ids = frozenset({TPDO_DRIVE, TPDO_ENCODER})
    answered = 0
    while True:
        msg = bus.recv(10.0)
        if msg is None or msg.arbitration_id == STOP:
            return answered
        if msg.arbitration_id == SYNC:
            bus.send_frame(TPDO_DRIVE, DRIVE_DATA, True)
            bus.send_frame(TPDO_ENCODER, ENCODER_DATA)
            answered += 1


def master(bus, cycles: int) -> dict:
    """``cycles`` rounds of SYNC, both TPDOs, RPDO (sent with the next SYNC); the rate of
    those after ``WARMUP``."""
    bus.own_ids = frozenset({SYNC, RPDO, STOP})
    t0 = 0.0
    for k in range(WARMUP + cycles):
        if k == WARMUP:
            t0 = time.perf_counter()
        bus.send_frame(SYNC, SYNC_DATA)
        got = 0
        while got < 2:
            msg = bus.recv(5.0)
            if msg is None:
                raise RuntimeError(f"hop floor: no TPDO from the device at cycle {k}")
            got += msg.arbitration_id in (TPDO_DRIVE, TPDO_ENCODER)
        bus.send_frame(RPDO, RPDO_DATA, True)
    wall = time.perf_counter() - t0
    bus.send_frame(STOP, b"\x00\x00")
    return {"cycles": cycles, "wall_s": wall, "cycles_per_s": cycles / wall,
            "us_per_cycle": 1e6 * wall / cycles}


def hop_floor(cycles: int, bus_name: str = "udp_multicast") -> dict:
    """Both sides in a private namespace of their own; the master's figures."""
    from hil.bus.netns import PrivateNetns
    from hil.bus.transport import resolve_bus
    from hil.config.loader import dump_yaml

    with tempfile.TemporaryDirectory() as tmp, PrivateNetns() as ns:
        cfg_path = Path(tmp) / "bus.yaml"
        dump_yaml(resolve_bus(bus_name), cfg_path)
        command = [*ns.prefix, sys.executable, "-m", "hil.bench.hops"]
        dev = subprocess.Popen([*command, "device", str(cfg_path), "0"],
                               stdout=subprocess.PIPE, text=True)
        try:
            if dev.stdout.readline().strip() != "ready":
                raise RuntimeError("hop floor: the device did not start")
            out = subprocess.run([*command, "master", str(cfg_path), str(cycles)],
                                 capture_output=True, text=True, timeout=60 + cycles * 0.01)
            if out.returncode != 0:
                raise RuntimeError(f"hop floor: the master failed: {out.stderr.strip()}")
            dev.wait(timeout=15)
        finally:
            if dev.poll() is None:
                dev.kill()
                dev.wait()
    return json.loads(out.stdout.strip().splitlines()[-1])


def _main(role: str, cfg_path: str, cycles: int) -> None:
    from hil.bus.transport import open_bus, resolve_bus
    from hil.cycle import try_realtime
    from hil.runs.processes import REALTIME

    priority, cpu = REALTIME["drive" if role == "device" else "controller"]
    try_realtime(priority=priority, cpu=cpu)  # as the nodes of a lockstep run
    with open_bus(resolve_bus(cfg_path)) as bus:
        if role == "device":
            print("ready", flush=True)
            device(bus)
        else:
            print(json.dumps(master(bus, cycles)), flush=True)


if __name__ == "__main__":
    _main(sys.argv[1], sys.argv[2], int(sys.argv[3]))
