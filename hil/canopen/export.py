"""A network file in the flat form Lely's ``dcfgen`` reads (``crane-hil network export``).

``dcfgen`` takes every top-level key but ``master``, ``options`` and names starting with a dot
as a slave, and opens each slave's ``dcf`` as given: the ``nodes:`` nesting and ``defaults:``
of ros2_canopen's bus files fail there (``KeyError: 'dcf'`` on ``nodes``). ros2_canopen's
``cogen.py`` flattens a bus file before it calls ``dcfgen``; this does the same from a loaded
``Network``: ``defaults`` already merged into each node, every node a top-level key with its
EDS as an absolute path (dcfgen opens it as given), the master's ``sync_period`` from the scenario when one is given
(its ``controller.period_s``). The bench's own keys (``role``, ``driver``, ``package``) stay:
``dcfgen`` ignores keys it does not know.
"""

from __future__ import annotations

from hil.canopen.network import Network
from hil.config.loader import to_data
from hil.errors import ConfigError

DCFGEN_RESERVED = ("master", "options")  # top-level keys dcfgen does not read as a slave


def _pdos(pdos: dict) -> dict:
    return {n: {k: v for k, v in to_data(p).items()} for n, p in sorted(pdos.items())}


def flattened(net: Network, sync_period_us: int | None = None) -> dict:
    """The dcfgen form of ``net`` (see the module docstring)."""
    bad = [n for n in net.nodes if n in DCFGEN_RESERVED or n.startswith(".")]
    if bad:
        raise ConfigError(net.source, [f"nodes.{n}: dcfgen reads a top-level {n!r} as "
                                       "something else than a slave: rename the node"
                                       for n in bad])
    master = {k: v for k, v in to_data(net.master).items() if v not in (None, "")}
    if sync_period_us is not None:
        master["sync_period"] = sync_period_us
    # Lely's options.heartbeat_multiplier is the default of each slave's: the master's
    # consumer time of that slave's heartbeat over its producer time, what the bench's
    # master.heartbeat_multiplier means
    out: dict = {"options": {"heartbeat_multiplier": net.master.heartbeat_multiplier},
                 "master": master}
    for name, node in net.nodes.items():
        data = {k: v for k, v in to_data(node).items() if v not in (None, "")}
        data["dcf"] = str(net.eds_path(node).resolve())
        data["heartbeat_multiplier"] = node.heartbeat_multiplier or \
            net.master.heartbeat_multiplier
        data["sdo"] = [to_data(w) for w in node.sdo]
        data["rpdo"], data["tpdo"] = _pdos(node.rpdo), _pdos(node.tpdo)
        out[name] = {k: v for k, v in data.items() if v not in ([], {})}
    return out
