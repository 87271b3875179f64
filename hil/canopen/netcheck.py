"""A network file checked against its EDS files, completely, before any process starts.

What the master will do at start-up (``master.py``) is checked here on the object dictionaries
of the EDS files, so that a wrong file is one ``ConfigError`` listing every problem, each with
its file (exit 2), and not a ``KeyError`` after every process started:

- every EDS loads, and holds the objects the bench reads (CiA 301: device type 0x1000,
  vendor 0x1018:1; the drive's units and mode display 0x6061; the encoder's units), and
  where it has them, the optional ones the master writes are writable (SYNC period 0x1006,
  SYNC overflow 0x1019, heartbeat 0x1017, the drive's max torque 0x6072); a heartbeat
  producer time needs 0x1017, ``heartbeat_consumer: true`` a writable entry of 0x1016 for the
  master's heartbeat (chosen as Lely's dcfgen does: ``od.consumer_heartbeat_sub``);
- each PDO of the file has its communication and mapping objects (RPDO n: 0x1400 + n - 1 and
  0x1600 + n - 1, TPDO n: 0x1800 + n - 1 and 0x1A00 + n - 1), its mapped objects exist, an
  RPDO's are writable and a TPDO's readable, and they fit a classic CAN frame (<= 64 bits);
- each SDO write of the file names a writable object and a value its data type holds.
"""

from __future__ import annotations

from pathlib import Path

from hil.canopen.network import Network, NodeParams
from hil.canopen.od import DRIVE_UNITS, ENCODER_UNITS, consumer_heartbeat_sub, import_od
from hil.errors import ConfigError

CAN_PAYLOAD_BITS = 64  # a classic CAN frame's 8 data bytes
# (index, sub, what the master does with it) of every node, and by role
# (CiA 301 makes every other communication object optional: the master writes 0x1006, 0x1019,
# 0x1017 and the drive's 0x6072 only where the EDS has them, so those are judged only there)
COMMON_OBJECTS = ((0x1000, 0, "r"), (0x1018, 1, "r"))
ROLE_OBJECTS = {
    "drive": (*((i, s, "r") for i, s in DRIVE_UNITS.values()), (0x6061, 0, "r")),
    "encoder": tuple((i, s, "r") for i, s in ENCODER_UNITS.values()),
}
OPTIONAL_OBJECTS = {"": ((0x1006, 0, "w"), (0x1019, 0, "w"), (0x1017, 0, "w")),
                    "drive": ((0x6072, 0, "w"),)}
PDO_OBJECTS = {"rpdo": (0x1400, 0x1600, "w"), "tpdo": (0x1800, 0x1A00, "r")}


def _variable(od, index: int, sub: int):
    """The object (index, sub) of ``od``, or None if the EDS has none."""
    if index not in od:
        return None
    obj = od[index]
    if not hasattr(obj, "subindices"):
        return obj if sub == 0 else None
    return obj[sub] if sub in obj.subindices else None


def _access_problem(od, index: int, sub: int, access: str) -> str | None:
    """Why (index, sub) cannot be read ("r") or written ("w") by SDO or PDO, or None."""
    var = _variable(od, index, sub)
    if var is None:
        return f"0x{index:04X}:{sub} is not in its object dictionary"
    if access not in var.access_type and not (access == "r" and var.access_type == "const"):
        return (f"0x{index:04X}:{sub} ({var.name}) is {var.access_type}: the bench must "
                f"{'write' if access == 'w' else 'read'} it")
    return None


def _pdo_problems(od, kind: str, number: int, pdo) -> list[str]:
    comm, mapping, access = PDO_OBJECTS[kind]
    where = f"{kind}.{number}"
    missing = [f"{where}: 0x{base + number - 1:04X} is not in its object dictionary (no "
               f"{kind.upper()} {number})" for base in (comm, mapping)
               if base + number - 1 not in od]
    problems = missing + [f"{where}.mapping: {p}" for m in pdo.mapping
                          if (p := _access_problem(od, m.index, m.sub_index, access))]
    bits = sum(len(v) for m in pdo.mapping if (v := _variable(od, m.index, m.sub_index)))
    if bits > CAN_PAYLOAD_BITS:
        problems.append(f"{where}.mapping holds {bits} bits: a CAN frame carries at most "
                        f"{CAN_PAYLOAD_BITS}")
    return problems


def _sdo_problems(od, node: NodeParams) -> list[str]:
    problems = []
    for i, w in enumerate(node.sdo):
        if p := _access_problem(od, w.index, w.sub_index, "w"):
            problems.append(f"sdo[{i}]: {p}")
            continue
        try:
            _variable(od, w.index, w.sub_index).encode_raw(w.value)
        except (ValueError, TypeError, OverflowError):
            problems.append(f"sdo[{i}]: value {w.value} does not fit 0x{w.index:04X}:"
                            f"{w.sub_index}'s data type")
    return problems


def _heartbeat_problems(od, network: Network, node: NodeParams) -> list[str]:
    """0x1017 for a producer time, 0x1016 for the master's heartbeat a node consumes."""
    problems = []
    if node.heartbeat_producer and _variable(od, 0x1017, 0) is None:
        problems.append(f"heartbeat_producer {node.heartbeat_producer} ms, but 0x1017 is not "
                        "in its object dictionary: give 0")
    if node.heartbeat_consumer and consumer_heartbeat_sub(od, network.master.node_id) is None:
        why = ("is not in its object dictionary" if 0x1016 not in od else
               "has no writable entry free for the master's heartbeat")
        problems.append(f"heartbeat_consumer: true, but 0x1016 (consumer heartbeat time) {why}: "
                        "give false")
    return problems


def node_problems(network: Network, name: str, node: NodeParams) -> list[str]:
    """Every problem of one node against its EDS, each as ``EDS path: nodes.NAME...``."""
    path: Path = network.eds_path(node)
    try:
        od = import_od(network, node)
    except ConfigError as exc:
        return [f"{exc.source}: {p}" for p in exc.problems]
    needed = COMMON_OBJECTS + ROLE_OBJECTS.get(node.role, ())
    present = [o for o in OPTIONAL_OBJECTS[""] + OPTIONAL_OBJECTS.get(node.role, ())
               if _variable(od, o[0], o[1]) is not None]
    problems = [p for i, s, access in needed + tuple(present)
                if (p := _access_problem(od, i, s, access))]
    problems += _heartbeat_problems(od, network, node)
    for kind in PDO_OBJECTS:
        for number, pdo in sorted(getattr(node, kind).items()):
            problems += _pdo_problems(od, kind, number, pdo)
    problems += _sdo_problems(od, node)
    return [f"{path}: nodes.{name}: {p}" for p in problems]


def network_problems(network: Network) -> list[str]:
    """Every problem of every node of ``network`` against its EDS file."""
    return [p for name, node in network.nodes.items()
            for p in node_problems(network, name, node)]
