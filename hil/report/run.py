"""A run directory loaded for plotting: its summary, signals and the nodes' tables."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hil.errors import RunDirError
from hil.rundir.files import read_node, read_signals, read_summary
from hil.rundir.schema import RunDir, Table


@dataclass
class Run:
    """One run directory, loaded."""

    path: Path
    name: str
    summary: dict
    signals: Table
    controller: Table | None = None
    drive: Table | None = None

    @property
    def scenario(self) -> str:
        return str(self.summary.get("scenario") or "unnamed")

    @property
    def controller_kind(self) -> str:
        return str(self.summary.get("controller") or "?")

    @property
    def mode(self) -> str:
        return str(self.summary.get("run", {}).get("mode") or "?")

    @property
    def bus(self) -> str:
        return str(self.summary.get("run", {}).get("bus") or "?")

    @property
    def period_s(self) -> float | None:
        p = self.summary.get("run", {}).get("period_s")
        return float(p) if isinstance(p, int | float) and p > 0 else None


def load_run(path: str | Path) -> Run:
    """Reads a run directory (signals.csv and summary.json; the nodes' tables when present)."""
    rd = RunDir(path)
    if not rd.path.is_dir():
        raise RunDirError(f"{rd.path}: not a run directory")
    if not rd.signals.is_file():
        raise RunDirError(f"{rd.path}: no {rd.signals.name} (not a run directory?)")
    summary = read_summary(rd.summary)
    signals = read_signals(rd.signals)
    if "t" not in signals:
        raise RunDirError(f"{rd.signals}: no column t")
    signals = signals.where(np.isfinite(signals["t"]))  # a row without a time cannot be drawn
    return Run(path=rd.path, name=rd.path.resolve().name, summary=summary, signals=signals,
               controller=read_node(rd.path, "controller").table,
               drive=read_node(rd.path, "drive").table)
