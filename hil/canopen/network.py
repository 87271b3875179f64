"""The network file: the CANopen network the controller drives, in the shape of the bus files of
ros2_canopen and Lely's ``dcfgen``.

    master:
      node_id: 127
      sync_overflow: 240          # SYNC counter 1..240 (0: SYNC without counter)
      heartbeat_consumer: true
      heartbeat_multiplier: 3     # consumer time = producer time x this
    nodes:
      drive:                      # the node's name
        node_id: 1
        dcf: crane_drive.eds      # relative to this file
        role: drive               # which part of the bench: drive or encoder
        heartbeat_producer: 100   # ms, written to 0x1017
        sdo: [{index: 0x6060, sub_index: 0, value: 10}]
        rpdo: {1: {enabled: true, cob_id: auto, transmission: 1,
                   mapping: [{index: 0x6040, sub_index: 0}, {index: 0x6071, sub_index: 0}]}}
        tpdo: {1: {...}}

``tpdo`` and ``rpdo`` are seen from the node (its transmit and receive PDOs), as in those
tools. ``cob_id: auto`` is the predefined connection set (TPDO n: 0x180 + 0x100 (n - 1) + id,
RPDO n: 0x200 + 0x100 (n - 1) + id). The master applies the file at start-up (``master.py``);
the simulated devices only ever learn it through the bus, as a real drive would.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from controller.params import rule
from hil.config.loader import read_yaml
from hil.errors import ConfigError
from hil.paths import CONFIGS

DEFAULT_NETWORK = "canopen/crane.yaml"
ROLES = ("drive", "encoder")
UNSIGNED16 = 0xFFFF  # 0x1017 (heartbeat, ms) and a PDO's event timer (ms) are UNSIGNED16
MAX_BOOT_TIMEOUT_MS = 600_000  # 10 min: a node that has not booted by then will not


def _at_most(values: dict[str, tuple[int, int]]) -> list[str]:
    return [f"{name} (={v}) must be <= {bound}" for name, (v, bound) in values.items()
            if v > bound]


@dataclass(frozen=True)
class MasterParams:
    node_id: int = rule("in", range(1, 128), default=127)
    # µs; when given it must equal the scenario's controller.period_s
    sync_period: int | None = None
    sync_overflow: int = rule("in", (0, *range(2, 241)), default=240)
    heartbeat_consumer: bool = True
    heartbeat_multiplier: float = rule(">=", 1.0, default=3.0)
    boot_timeout_ms: int = rule(">", 0, default=5000)

    def check(self) -> list[str]:
        bounds = {"boot_timeout_ms": (self.boot_timeout_ms, MAX_BOOT_TIMEOUT_MS)}
        if self.sync_period is not None:  # 0x1006 is UNSIGNED32, in us
            bounds["sync_period"] = (self.sync_period, 0xFFFFFFFF)
        return _at_most(bounds)


@dataclass(frozen=True)
class MappedObject:
    index: int = rule(">=", 0x1000, default=0x6040)
    sub_index: int = rule(">=", 0, default=0)

    def check(self) -> list[str]:
        return _at_most({"index": (self.index, 0xFFFF), "sub_index": (self.sub_index, 0xFF)})


@dataclass(frozen=True)
class PdoParams:
    enabled: bool = True
    cob_id: str | int = "auto"
    transmission: int = rule("in", (*range(0, 241), 254, 255), default=1)
    event_timer_ms: int = rule(">=", 0, default=0)
    mapping: tuple[MappedObject, ...] = ()

    def check(self) -> list[str]:
        return _at_most({"event_timer_ms": (self.event_timer_ms, UNSIGNED16)})


@dataclass(frozen=True)
class SdoWrite:
    index: int = rule(">=", 0x1000, default=0x1000)
    sub_index: int = rule(">=", 0, default=0)
    value: int = 0

    def check(self) -> list[str]:
        return _at_most({"index": (self.index, 0xFFFF), "sub_index": (self.sub_index, 0xFF)})


@dataclass(frozen=True)
class NodeParams:
    node_id: int = rule("in", range(1, 128), default=1)
    dcf: str = ""
    role: str = rule("in", ROLES, default="drive")
    heartbeat_producer: int = rule(">=", 0, default=100)
    sdo: tuple[SdoWrite, ...] = ()
    rpdo: dict[int, PdoParams] = field(default_factory=dict)
    tpdo: dict[int, PdoParams] = field(default_factory=dict)

    def check(self) -> list[str]:
        problems = [f"dcf (={self.dcf!r}) must name an EDS file"] if not self.dcf else []
        problems += _at_most({"heartbeat_producer": (self.heartbeat_producer, UNSIGNED16)})
        for kind, pdos in (("rpdo", self.rpdo), ("tpdo", self.tpdo)):
            for n, p in pdos.items():
                if not 1 <= n <= 512:
                    problems.append(f"{kind}.{n}: PDO numbers are 1..512")
                if isinstance(p.cob_id, str) and p.cob_id != "auto":
                    problems.append(f"{kind}.{n}.cob_id (={p.cob_id!r}) must be 'auto' or "
                                    "an integer")
                elif p.cob_id == "auto" and not 1 <= n <= 4:
                    problems.append(f"{kind}.{n}.cob_id: 'auto' exists for PDOs 1..4 only "
                                    "(the predefined connection set); give the COB-ID")
                elif isinstance(p.cob_id, int) and not 0x001 <= p.cob_id <= 0x7FF:
                    problems.append(f"{kind}.{n}.cob_id (={p.cob_id:#x}) must be an 11-bit "
                                    "COB-ID (0x001 to 0x7ff)")
                if len(p.mapping) > 8:
                    problems.append(f"{kind}.{n}.mapping has {len(p.mapping)} objects; "
                                    "at most 8")
        return problems


@dataclass(frozen=True)
class Network:
    master: MasterParams = field(default_factory=MasterParams)
    nodes: dict[str, NodeParams] = field(default_factory=dict)
    source: str = field(default="", init=False)  # the file it was read from

    def check(self) -> list[str]:
        problems = []
        ids = [n.node_id for n in self.nodes.values()]
        if len(set(ids)) != len(ids) or self.master.node_id in ids:
            problems.append(f"node ids must be distinct (master {self.master.node_id}, "
                            f"nodes {ids})")
        for role in ROLES:
            count = sum(n.role == role for n in self.nodes.values())
            if count != 1:
                problems.append(f"the bench needs exactly one node with role {role}, "
                                f"found {count}")
        return problems

    def node(self, role: str) -> tuple[str, NodeParams]:
        """(name, parameters) of the node that plays ``role``."""
        return next((name, n) for name, n in self.nodes.items() if n.role == role)

    def eds_path(self, node: NodeParams) -> Path:
        path = Path(node.dcf)
        return path if path.is_absolute() else Path(self.source).parent / path


def pdo_cob_id(kind: str, number: int, node_id: int, cob_id: str | int) -> int:
    """The 11-bit COB-ID of a PDO (``auto``: the predefined connection set, PDOs 1..4)."""
    if cob_id != "auto":
        return int(cob_id) & 0x7FF
    if not 1 <= number <= 4:
        raise ConfigError("network", [f"{kind} {number}: cob_id 'auto' exists for PDOs 1..4 "
                                      "only; give the COB-ID"])
    base = 0x180 if kind == "tpdo" else 0x200
    return base + 0x100 * (number - 1) + node_id


def resolve_network_path(name: str) -> Path:
    """A network file as given (absolute, or relative to the working directory), else in
    the repository's ``configs/`` (the default ``canopen/crane.yaml``)."""
    path = Path(name)
    if path.is_absolute() or path.exists():
        return path.resolve()
    return CONFIGS / path


def load_network(name: str = DEFAULT_NETWORK) -> Network:
    """Reads and checks a network file and its EDS files completely (``hil.canopen.netcheck``):
    one ``ConfigError`` listing every problem, each EDS problem naming its file."""
    from hil.canopen.netcheck import network_problems  # it imports this module

    path = resolve_network_path(name)
    net, problems = read_yaml(Network, path)
    if net is None:
        raise ConfigError(str(path), problems)
    object.__setattr__(net, "source", str(path))
    missing = {name: f"nodes.{name}.dcf: {net.eds_path(n)} does not exist"
               for name, n in net.nodes.items() if not net.eds_path(n).is_file()}
    present = Network(net.master, {k: v for k, v in net.nodes.items() if k not in missing})
    object.__setattr__(present, "source", str(path))
    problems += list(missing.values()) + network_problems(present)
    if problems:
        raise ConfigError(str(path), problems)
    return net
