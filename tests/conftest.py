"""Shared pytest options and fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--regen-golden",
        action="store_true",
        default=False,
        help="rewrite the golden reference files (e.g. fmu/golden/crane_ref.csv) instead of comparing",
    )


@pytest.fixture
def regen_golden(request: pytest.FixtureRequest) -> bool:
    """True when pytest runs with --regen-golden: golden tests write their file and skip."""
    return bool(request.config.getoption("--regen-golden"))


@pytest.fixture(scope="session")
def crane_fmu() -> Path:
    """The plant FMU for the current sources (built once if the sources changed)."""
    from hil.plant.build import fmu_path

    return fmu_path()


# --- socketcan tier (tests/vm.py, tests/test_socketcan_tier.py) ---


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "socketcan: runs on a real SocketCAN vcan0 (natively or in a QEMU guest)")
    # Started as a background job (``make test &``, ``nohup``), the suite inherits SIGINT
    # ignored, and Python then leaves it so: Ctrl-C's tests and every process they start
    # would see another signal than in a terminal (the viewer takes an ignored SIGINT back,
    # and ``signal_dispositions_kept`` failed its test). The suite runs as in a terminal.
    import signal

    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Skip ``socketcan`` tests where there is no SocketCAN, unless this is the guest.

    They are not lost: tests/test_socketcan_tier.py boots a QEMU guest and runs every
    ``-m socketcan`` test of tests/ there. In the guest (CRANE_HIL_IN_GUEST=1) they run as
    they are, so a missing vcan0 there fails instead of hiding behind a skip."""
    from vm import in_guest, socketcan_available

    marked = [item for item in items if item.get_closest_marker("socketcan")]
    if not marked or in_guest() or socketcan_available():
        return
    skip = pytest.mark.skip(reason="no SocketCAN on this kernel: runs in the QEMU guest via "
                                   "tests/test_socketcan_tier.py")
    for item in marked:
        item.add_marker(skip)


def network_variant(directory: Path, heartbeat_ms: int | None = None,
                    multiplier: float | None = None,
                    **sdo: list[tuple[int, int, int]]) -> Path:
    """A copy of the default network file with extra SDO writes per node name (e.g.
    ``drive=[(0x6076, 0, 10000)]``) and, if given, another heartbeat producer time or the
    master's heartbeat multiplier (the consumer time: producer x multiplier), written into
    ``directory``; returns its path."""
    import yaml

    root = Path(__file__).resolve().parents[1] / "configs" / "canopen"
    net = yaml.safe_load((root / "crane.yaml").read_text())
    if multiplier is not None:
        net["master"]["heartbeat_multiplier"] = multiplier
    for name, node in net["nodes"].items():
        node["dcf"] = str(root / node["dcf"])
        if heartbeat_ms is not None:
            node["heartbeat_producer"] = heartbeat_ms
        node.setdefault("sdo", []).extend({"index": i, "sub_index": s, "value": v}
                                          for i, s, v in sdo.get(name, ()))
    path = directory / "network.yaml"
    path.write_text(yaml.safe_dump(net))
    return path


@pytest.fixture(autouse=True)
def signal_dispositions_kept(request: pytest.FixtureRequest):
    """No test (nor the in-process commands it calls) leaves SIGINT or SIGTERM handled
    otherwise than before it: every process started later inherits an ignored signal (a
    web viewer that ignored Ctrl-C in the full suite, not alone)."""
    import signal

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    after = {s: signal.getsignal(s) for s in before}
    changed = {s.name: (before[s], after[s]) for s in before if after[s] != before[s]}
    for s in before:
        signal.signal(s, before[s])  # the next tests run as they would alone
    assert not changed, f"{request.node.nodeid} left signal handlers changed: {changed}"
