"""The network file: the CANopen network the controller drives, a bus file as ros2_canopen and
Lely's ``dcfgen`` write it (``docs/canopen.md``, Network file):

    options: {dcf_path: ""}       # ros2_canopen: where the dcf files are ("@BUS_CONFIG_PATH@"
                                  # and "" mean this file's directory)
    master:
      node_id: 127
      driver: ros2_canopen::MasterDriver   # ros2_canopen's; recorded, not used here
      package: canopen_master_driver
      sync_period: 1000           # us; absent: the scenario's controller.period_s
      sync_overflow: 240          # SYNC counter 1..240 (0: SYNC without counter)
      heartbeat_consumer: true    # the master watches the nodes' heartbeats
      heartbeat_multiplier: 3     # Lely: a node's consumer time of the master's heartbeat =
                                  # heartbeat_producer x this (0x1016); the bench's: also the
                                  # default of each node's (below)
      heartbeat_producer: 100     # ms, the master's own heartbeat (0x77F here); 0: none
      boot_time: 5000             # ms to wait for every boot-up (alias: boot_timeout_ms)
      sdo_timeout_ms: 1000        # ms for an SDO answer (ros2_canopen's; a node may set its own)
      enable_time: 5000           # ms for the CiA 402 enable (bench extension)
    defaults: {...}               # keys every node has unless it gives its own
    nodes:
      drive:                      # the node's name
        node_id: 1
        dcf: crane_drive.eds      # relative to options.dcf_path
        role: drive               # bench extension; absent: from 0x1000 in the EDS
        heartbeat_producer: 100   # ms, written to 0x1017
        heartbeat_multiplier: 3   # Lely: the master's consumer time = producer x this
        heartbeat_consumer: true  # Lely: the node watches the master's heartbeat: the
                                  # master writes its 0x1016 (node id, producer x multiplier)
        vendor_id: 0              # identity checked against 0x1018 where given
        sdo: [{index: 0x6060, sub_index: 0, value: 10}]
        rpdo: {1: {enabled: true, cob_id: auto, transmission: 1, event_timer: 0,
                   mapping: [{index: 0x6040, sub_index: 0}, {index: 0x6071, sub_index: 0}]}}
        tpdo: {1: {...}}

``tpdo`` and ``rpdo`` are seen from the node (its transmit and receive PDOs), as in those
tools. ``cob_id: auto`` is the predefined connection set (TPDO n: 0x180 + 0x100 (n - 1) + id,
RPDO n: 0x200 + 0x100 (n - 1) + id). Keys of ros2_canopen's drivers (``period``,
``polling``, ``position_mode``, ``scale_*`` ...) are kept in ``driver_params``, unused by the
bench. The master applies the file at start-up (``master.py``); the simulated devices only
ever learn it through the bus, as a real drive would.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from controller.params import rule
from hil.config.loader import read_yaml
from hil.errors import ConfigError
from hil.paths import CONFIGS

DEFAULT_NETWORK = "canopen/crane.yaml"
ROLES = ("drive", "encoder")
PROFILE_ROLES = {402: "drive", 406: "encoder"}  # CiA profile in 0x1000's low 16 bits
BUS_CONFIG_PATH = "@BUS_CONFIG_PATH@"  # ros2_canopen's CMake placeholder: this directory
# ros2_canopen's driver keys (canopen_402_driver, canopen_proxy_driver): for its drivers,
# not for the CANopen configuration; kept, unused
DRIVER_KEYS = ("period", "polling", "position_mode", "velocity_mode", "torque_mode",
               "scale_pos_to_dev", "scale_pos_from_dev", "scale_vel_to_dev",
               "scale_vel_from_dev", "scale_eff_to_dev", "scale_eff_from_dev",
               "switching_state", "homing_timeout_seconds", "enable_lazy_load",
               "diagnostics", "boot", "mandatory", "reset_communication")
# the bench's former key names, still read (deprecated)
ALIASES = {"boot_timeout_ms": "boot_time", "event_timer_ms": "event_timer"}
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
    heartbeat_producer: int = rule(">=", 0, default=0)  # ms; 0: the master sends none
    boot_time: int = rule(">", 0, default=5000)  # ms
    # ms a node has to answer an SDO request (ros2_canopen's per-node key, here also the
    # default of every node's); the bench's 1 s: canopen's 0.3 s is short for an emulated guest
    sdo_timeout_ms: int = rule(">", 0, default=1000)
    # bench extension: ms from the first SYNC of the CiA 402 enable to OPERATION ENABLED
    enable_time: int = rule(">", 0, default=5000)
    driver: str = ""
    package: str = ""

    @property
    def consumer_time_ms(self) -> int:
        """A node's consumer time of the master's heartbeat (Lely: the master's producer
        time x its multiplier), the low 16 bits of the node's 0x1016 entry; 0: none."""
        return int(self.heartbeat_producer * self.heartbeat_multiplier)

    def check(self) -> list[str]:
        bounds = {"boot_time": (self.boot_time, MAX_BOOT_TIMEOUT_MS),
                  "sdo_timeout_ms": (self.sdo_timeout_ms, MAX_BOOT_TIMEOUT_MS),
                  "enable_time": (self.enable_time, MAX_BOOT_TIMEOUT_MS),
                  "heartbeat_producer": (self.heartbeat_producer, UNSIGNED16),
                  "heartbeat_producer x heartbeat_multiplier": (self.consumer_time_ms,
                                                                UNSIGNED16)}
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
    event_timer: int = rule(">=", 0, default=0)  # ms (0x1800:5); alias event_timer_ms
    mapping: tuple[MappedObject, ...] = ()

    def check(self) -> list[str]:
        return _at_most({"event_timer": (self.event_timer, UNSIGNED16)})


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
    role: str = rule("in", ("", *ROLES), default="")  # "": from the EDS's 0x1000
    heartbeat_producer: int = rule(">=", 0, default=100)
    heartbeat_consumer: bool = False  # the node consumes the master's heartbeat (0x1016)
    # Lely: the master's consumer time of this node = heartbeat_producer x this; None: the
    # master's heartbeat_multiplier (the bench's default for every node)
    heartbeat_multiplier: float | None = rule(">=", 1.0, default=None)
    vendor_id: int | None = None  # 0x1018:1..4 as the network file expects them
    product_code: int | None = None
    revision_number: int | None = None
    serial_number: int | None = None
    sdo_timeout_ms: int | None = rule(">", 0, default=None)  # None: the master's
    driver: str = ""
    package: str = ""
    sdo: tuple[SdoWrite, ...] = ()
    rpdo: dict[int, PdoParams] = field(default_factory=dict)
    tpdo: dict[int, PdoParams] = field(default_factory=dict)

    def check(self) -> list[str]:
        problems = [f"dcf (={self.dcf!r}) must name an EDS file"] if not self.dcf else []
        problems += _at_most({"heartbeat_producer": (self.heartbeat_producer, UNSIGNED16),
                              "sdo_timeout_ms": (self.sdo_timeout_ms or 0, MAX_BOOT_TIMEOUT_MS)})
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
    options: dict[str, str] = field(default_factory=dict)  # ros2_canopen: dcf_path
    source: str = field(default="", init=False)  # the file it was read from
    # per node: the ros2_canopen driver keys of the file (``DRIVER_KEYS``), unused here
    driver_params: dict[str, dict] = field(default_factory=dict, init=False)

    def check(self) -> list[str]:
        problems = []
        ids = [n.node_id for n in self.nodes.values()]
        if len(set(ids)) != len(ids) or self.master.node_id in ids:
            problems.append(f"node ids must be distinct (master {self.master.node_id}, "
                            f"nodes {ids})")
        if not self.master.heartbeat_producer:
            problems += [f"nodes.{name}.heartbeat_consumer: true, but master.heartbeat_producer "
                         "is 0: the master sends no heartbeat to consume; give it in ms"
                         for name, n in self.nodes.items() if n.heartbeat_consumer]
        return problems

    def role_problems(self) -> list[str]:
        """Once every node has its role (given, or from its EDS)."""
        problems = []
        for role in ROLES:
            count = sum(n.role == role for n in self.nodes.values())
            if count != 1:
                problems.append(f"the bench needs exactly one node with role {role}, "
                                f"found {count}")
        return problems

    def node(self, role: str) -> tuple[str, NodeParams]:
        """(name, parameters) of the node that plays ``role``."""
        return next((name, n) for name, n in self.nodes.items() if n.role == role)

    def sdo_timeout_ms(self, node: NodeParams) -> int:
        """How long the master waits for the node's SDO answers: its own, else the master's."""
        return node.sdo_timeout_ms or self.master.sdo_timeout_ms

    def eds_path(self, node: NodeParams) -> Path:
        path = Path(node.dcf)
        if path.is_absolute():
            return path
        here = Path(self.source).parent
        dcf_path = self.options.get("dcf_path", "")
        base = here if dcf_path in ("", BUS_CONFIG_PATH) else here / dcf_path
        return base / path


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


def _renamed(data: dict) -> dict:
    return {ALIASES.get(k, k): v for k, v in data.items()}


def _normalised(data) -> tuple[object, dict[str, dict]]:
    """The bus file with ``defaults`` merged into each node (the node's keys win), the
    deprecated key names renamed, and each node's ros2_canopen driver keys taken out."""
    if not isinstance(data, dict):
        return data, {}
    data = dict(data)
    defaults = data.pop("defaults", None) or {}
    if isinstance(data.get("master"), dict):
        data["master"] = _renamed(data["master"])
    nodes, driver_params = {}, {}
    for name, node in (data.get("nodes") or {}).items():
        node = {**defaults, **node} if isinstance(node, dict) else node
        if isinstance(node, dict):
            driver_params[name] = {k: node.pop(k) for k in DRIVER_KEYS if k in node}
            for kind in ("rpdo", "tpdo"):
                if isinstance(node.get(kind), dict):
                    node[kind] = {n: _renamed(p) if isinstance(p, dict) else p
                                  for n, p in node[kind].items()}
        nodes[name] = node
    if nodes:
        data["nodes"] = nodes
    return data, driver_params


def device_profile(path: Path) -> int | None:
    """The CiA profile number of an EDS (0x1000's default, low 16 bits), None if unknown."""
    import configparser

    eds = configparser.ConfigParser(strict=False)
    try:
        eds.read(path, encoding="utf-8")
        return int(eds.get("1000", "DefaultValue"), 0) & 0xFFFF
    except (configparser.Error, ValueError, OSError):
        return None


def _with_roles(net: Network) -> list[str]:
    """Gives each node without ``role`` the one its device type says (402 drive, 406
    encoder); the problems of those it cannot."""
    problems, nodes = [], dict(net.nodes)
    for name, node in net.nodes.items():
        if node.role:
            continue
        profile = device_profile(net.eds_path(node))
        if profile not in PROFILE_ROLES:
            problems.append(f"nodes.{name}: no role, and its EDS's device type (profile "
                            f"{profile}) is neither CiA 402 (drive) nor 406 (encoder)")
            continue
        nodes[name] = replace(node, role=PROFILE_ROLES[profile])
    object.__setattr__(net, "nodes", nodes)
    return problems


def load_network(name: str = DEFAULT_NETWORK) -> Network:
    """Reads and checks a network file and its EDS files completely (``hil.canopen.netcheck``):
    one ``ConfigError`` listing every problem, each EDS problem naming its file."""
    from hil.canopen.netcheck import network_problems  # it imports this module

    path = resolve_network_path(name)
    driver_params: dict[str, dict] = {}

    def prepare(data):
        data, params = _normalised(data)
        driver_params.update(params)
        return data
    net, problems = read_yaml(Network, path, prepare=prepare)
    if net is None:
        raise ConfigError(str(path), problems)
    object.__setattr__(net, "source", str(path))
    missing = {name: f"nodes.{name}.dcf: {net.eds_path(n)} does not exist"
               for name, n in net.nodes.items() if not net.eds_path(n).is_file()}
    present = Network(net.master, {k: v for k, v in net.nodes.items() if k not in missing},
                      net.options)
    object.__setattr__(present, "source", str(path))
    problems += (list(missing.values()) + _with_roles(present) + present.role_problems()
                 + network_problems(present))
    object.__setattr__(net, "nodes", present.nodes)
    object.__setattr__(net, "driver_params", driver_params)
    if problems:
        raise ConfigError(str(path), problems)
    return net
