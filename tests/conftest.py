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
    from hil.fmu_build import fmu_path

    return fmu_path()
