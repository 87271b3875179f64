"""Object dictionaries of the shipped EDS files, and the units they define.

The bench converts between SI units and what the frames carry only through the object
dictionary, as a master must for a real drive:

- force: the CiA 402 "torque" objects of a linear axis carry force in per mille of the rated
  force 0x6076 (in mN): 1 per mille = 0x6076 / 1e6 N;
- trolley position: 0x6064 counts encoder increments; one increment is
  (0x6092:1 / 0x6092:2) um / (0x608F:1 / 0x608F:2), the feed per revolution over the
  increments per revolution (the gear is 1:1);
- rope angle: the CiA 406 position value 0x6004 counts measuring units, 2 pi / 0x6001 rad
  each, unsigned modulo the range 0x6002 (a negative angle reads as range - n).

``Scaling`` holds the result; ``scaling_of(network)`` computes it from the EDS defaults and the
network file's SDO writes (what the MIL run and the simulated devices use), the master from
what it reads back from the devices (``master.py``). Both go through ``Scaling.from_objects``,
so they give identical numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hil.canopen.network import Network, NodeParams
from hil.errors import ConfigError

# (index, sub) of the objects the units come from, per role
DRIVE_UNITS = {"rated_force_mn": (0x6076, 0), "increments": (0x608F, 1),
               "motor_revolutions": (0x608F, 2), "feed_um": (0x6092, 1),
               "shaft_revolutions": (0x6092, 2)}
ENCODER_UNITS = {"units_per_revolution": (0x6001, 0), "range_units": (0x6002, 0)}


def import_od(network: Network, node: NodeParams):
    """The node's object dictionary from its EDS (``canopen.import_od``)."""
    import canopen

    path = network.eds_path(node)
    try:
        return canopen.import_od(str(path), node.node_id)
    except Exception as exc:  # noqa: BLE001 - canopen raises several kinds for a bad EDS
        raise ConfigError(str(path), [f"not a loadable EDS: {exc.__class__.__name__}: "
                                      f"{exc}"]) from exc


def od_default(od, index: int, sub: int = 0):
    """The default value of an object (its EDS DefaultValue)."""
    obj = od[index]
    return (obj[sub] if hasattr(obj, "subindices") else obj).default


def value_after_writes(network: Network, node: NodeParams, od, index: int, sub: int = 0):
    """What an object holds once the master applied the network file's SDO writes."""
    value = od_default(od, index, sub)
    for w in node.sdo:
        if (w.index, w.sub_index) == (index, sub):
            value = w.value
    return value


def consumer_heartbeat_sub(od, master_node_id: int) -> int | None:
    """The sub-index of 0x1016 (consumer heartbeat time: node id << 16 | ms) the master's
    heartbeat goes into, chosen as Lely's ``dcfgen`` does from the EDS: the entry that
    already names the master, else the first unused one (time 0, or no valid node id); None
    when the EDS has no 0x1016 or no such writable entry."""
    obj = od.get(0x1016)
    if obj is None or not hasattr(obj, "subindices"):
        return None
    entries = [(sub, var.default if isinstance(var.default, int) else 0)
               for sub, var in sorted(obj.subindices.items())
               if sub and "w" in var.access_type]
    named = [sub for sub, v in entries if (v >> 16) & 0xFF == master_node_id]
    free = [sub for sub, v in entries if not v & 0xFFFF or not 1 <= (v >> 16) & 0xFF <= 127]
    return (named or free or [None])[0]


@dataclass(frozen=True)
class Scaling:
    """SI units of the frames' integers (see the module docstring)."""

    force_n_per_permille: float
    position_m_per_increment: float
    angle_rad_per_unit: float
    angle_range_units: int

    @classmethod
    def from_objects(cls, drive: dict[str, int], encoder: dict[str, int]) -> Scaling:
        """From the objects named in ``DRIVE_UNITS`` and ``ENCODER_UNITS``."""
        problems = [f"0x{i:04X}:{s} ({name}) must be > 0, not {drive[name]}"
                    for name, (i, s) in DRIVE_UNITS.items() if not drive[name] > 0]
        problems += [f"encoder 0x{i:04X} ({name}) must be > 0, not {encoder[name]}"
                     for name, (i, s) in ENCODER_UNITS.items() if not encoder[name] > 0]
        if problems:
            raise ConfigError("object dictionary", problems)
        feed_m_per_rev = drive["feed_um"] / drive["shaft_revolutions"] * 1e-6
        increments_per_rev = drive["increments"] / drive["motor_revolutions"]
        return cls(force_n_per_permille=drive["rated_force_mn"] / 1e6,
                   position_m_per_increment=feed_m_per_rev / increments_per_rev,
                   angle_rad_per_unit=2.0 * math.pi / encoder["units_per_revolution"],
                   angle_range_units=int(encoder["range_units"]))

    def permille(self, force_n: float) -> float:
        """Force in per mille of the rated force (not rounded: the codec rounds)."""
        return force_n / self.force_n_per_permille

    def force_limit_permille(self, force_limit_n: float) -> int:
        """The max torque 0x6072 for a force limit, in whole per mille (at least 1)."""
        return max(1, min(0xFFFF, round(force_limit_n / self.force_n_per_permille)))

    def angle_units(self, phi_rad: float) -> int:
        """The encoder's position value for an angle: unsigned, modulo the range."""
        return round(phi_rad / self.angle_rad_per_unit) % self.angle_range_units

    def angle_rad(self, units: int) -> float:
        """A position value back to radians: the half range above zero reads as negative."""
        if units >= (self.angle_range_units + 1) // 2:
            units -= self.angle_range_units
        return units * self.angle_rad_per_unit


def scaling_of(network: Network) -> Scaling:
    """The units of a network as its EDS files and SDO writes define them."""
    values = {}
    for role, names in (("drive", DRIVE_UNITS), ("encoder", ENCODER_UNITS)):
        _, node = network.node(role)
        od = import_od(network, node)
        values[role] = {name: value_after_writes(network, node, od, i, s)
                        for name, (i, s) in names.items()}
    return Scaling.from_objects(values["drive"], values["encoder"])
