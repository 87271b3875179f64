"""``configs/crane.dbc`` from the network file, so BLF logs decode with cantools in SI units.

The DBC describes the frames the network carries once the master configured it: SYNC (with
its counter when ``master.sync_overflow`` > 0), NMT, and per node its EMCY, heartbeat and
every enabled PDO of the network file, with one signal per mapped object. A signal carries
the object's raw integer scaled to SI where the object dictionary defines a unit (force in N
from per mille of the rated force, position in m from increments, angle in rad from measuring
units, unsigned modulo the range). ``tests/test_canopen.py`` checks that the committed file
is what this module generates; ``crane-hil dbc`` writes it.

The hot path does not read the DBC: the nodes compile their codecs from the PDO mapping
(``pdo.py``).
"""

from __future__ import annotations

import cantools
from cantools.database.can import Database, Message, Node, Signal
from cantools.database.conversion import BaseConversion

from hil.canopen.network import Network, pdo_cob_id
from hil.canopen.od import Scaling, import_od, scaling_of
from hil.canopen.pdo import DATA_TYPES, signal_name

MASTER = "MASTER"


def _units(scaling: Scaling) -> dict[int, tuple[float, str, str]]:
    """Object index -> (factor, unit, comment) of the objects with an SI unit."""
    force = (scaling.force_n_per_permille, "N",
             "force in N: per mille of the rated force 0x6076")
    return {0x6071: force, 0x6077: force, 0x6072: force,
            0x6064: (scaling.position_m_per_increment, "m",
                     "trolley position in m: encoder increments (0x608F, 0x6092)"),
            0x6004: (scaling.angle_rad_per_unit, "rad", _angle_comment(scaling))}


def _signed_angle_bits(scaling: Scaling) -> int:
    """n when the encoder's range 0x6002 is 2^n (0: it is not, the value stays unsigned)."""
    r = scaling.angle_range_units
    return r.bit_length() - 1 if r > 1 and r & (r - 1) == 0 else 0


def _angle_comment(scaling: Scaling) -> str:
    n = _signed_angle_bits(scaling)
    what = "rope angle in rad: CiA 406 position value 0x6004, measuring units"
    if n:
        return (f"{what} modulo 2^{n} (0x6002), its low {n} bits read as signed (two's "
                "complement): a negative angle is negative")
    return (f"{what} unsigned modulo {scaling.angle_range_units} (0x6002): values above "
            "half the range are negative angles")


def _signal(name: str, start: int, bits: int, signed: bool, receivers: list[str],
            comment: str, factor: float = 1.0, unit: str = "") -> Signal:
    lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)
    return Signal(name, start, bits, "little_endian", signed,
                  conversion=BaseConversion.factory(scale=factor, offset=0),
                  minimum=float(f"{lo * factor:.12g}"), maximum=float(f"{hi * factor:.12g}"),
                  unit=unit, comment=comment,
                  receivers=receivers)


def database(network: Network) -> Database:
    scaling = scaling_of(network)
    units = _units(scaling)
    all_nodes = sorted(name.upper() for name in network.nodes)
    m = network.master
    messages = []
    sync = [_signal("sync_counter", 0, 8, False, all_nodes,
                    f"CiA 301 SYNC counter 1..{m.sync_overflow} (0x1019)")] \
        if m.sync_overflow else []
    messages.append(Message(0x080, "SYNC", 1 if sync else 0, sync, senders=[MASTER],
                            comment="CiA 301 SYNC: starts each cycle."))
    messages.append(Message(0x000, "NMT", 2, [
        _signal("command", 0, 8, False, all_nodes, "NMT command: 0x01 start, 0x02 stop, "
                "0x80 pre-operational, 0x81 reset node, 0x82 reset communication"),
        _signal("node_id", 8, 8, False, all_nodes, "addressed node, 0 = all")],
        senders=[MASTER], comment="CiA 301 NMT node control."))
    for name, node in network.nodes.items():
        me = name.upper()
        od = import_od(network, node)
        messages.append(Message(0x80 + node.node_id, f"{me}_EMCY", 8, [
            _signal("error_code", 0, 16, False, [MASTER], "emergency error code (0: reset)"),
            _signal("error_register", 16, 8, False, [MASTER], "error register 0x1001"),
            _signal("manufacturer", 24, 40, False, [MASTER], "manufacturer-specific")],
            senders=[me], comment=f"CiA 301 EMCY of {name} (node {node.node_id})."))
        messages.append(Message(0x700 + node.node_id, f"{me}_HEARTBEAT", 1, [
            _signal("nmt_state", 0, 8, False, [MASTER], "0 boot-up, 4 stopped, "
                    "5 operational, 127 pre-operational")],
            senders=[me], comment=f"CiA 301 heartbeat / boot-up of {name}."))
        for kind, pdos in (("tpdo", node.tpdo), ("rpdo", node.rpdo)):
            for number, pdo in sorted(pdos.items()):
                if not pdo.enabled or not pdo.mapping:
                    continue
                signals, bit = [], 0
                rx = [MASTER] if kind == "tpdo" else [me]
                for obj in pdo.mapping:
                    var = od[obj.index]
                    var = var[obj.sub_index] if hasattr(var, "subindices") else var
                    bits, signed = DATA_TYPES[var.data_type]
                    factor, unit, what = units.get(obj.index, (1.0, "", ""))
                    comment = f"0x{obj.index:04X}:{obj.sub_index} {var.name}" + \
                        (f": {what}" if what else "")
                    width = bits
                    if obj.index == 0x6004 and 0 < (n := _signed_angle_bits(scaling)) < bits:
                        width, signed = n, True  # the signed angle; the bits above are 0
                    signals.append(_signal(signal_name(var.name), bit, width, signed, rx,
                                           comment, factor, unit))
                    bit += bits
                cob = pdo_cob_id(kind, number, node.node_id, pdo.cob_id)
                messages.append(Message(
                    cob, f"{me}_{kind.upper()}{number}", (bit + 7) // 8, signals,
                    senders=[me if kind == "tpdo" else MASTER],
                    comment=f"{kind.upper()} {number} of {name} (node {node.node_id}), "
                            f"transmission type {pdo.transmission}."))
    nodes = [Node(MASTER, "the controller: CANopen master, SYNC producer")]
    nodes += [Node(name.upper(), f"{name}: node {n.node_id}, {n.dcf}")
              for name, n in network.nodes.items()]
    return Database(sorted(messages, key=lambda msg: msg.frame_id), nodes,
                    version="crane-hil 2")


def cycle_frames(network: Network) -> list[tuple[int, int]]:
    """(COB-ID, DLC) of the frames of one cycle: SYNC and every PDO sent at each SYNC
    (transmission type 1..240; counted once per cycle, the worst case); for the bus-load
    check before a run (``hil.bus.load.check_bitrate``)."""
    db = database(network)
    per_cycle = {0x080}
    for node in network.nodes.values():
        for kind, pdos in (("tpdo", node.tpdo), ("rpdo", node.rpdo)):
            per_cycle |= {pdo_cob_id(kind, n, node.node_id, p.cob_id) for n, p in pdos.items()
                          if p.enabled and p.mapping and p.transmission <= 240}
    return [(m.frame_id, m.length) for m in db.messages if m.frame_id in per_cycle]


def dbc_text(network: Network) -> str:
    return database(network).as_dbc_string().replace("\r\n", "\n")


def load_dbc_text(text: str) -> Database:
    return cantools.database.load_string(text, database_format="dbc")
