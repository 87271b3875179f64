"""A sweep file and the points it expands to.

    name: payload_x_rope
    base: ../paper_fig4.yaml          # a scenario, relative to this file
    set: {run.duration_s: 2.0}        # on every point (optional)
    mode: mil                         # or lockstep: HIL on the virtual bus
    variants:                         # controller variants: a kind, or a name and its keys
      - afsmc
      - {name: afsmc_fixed, set: {controller.adaptation.enabled: false}}
    axes:                             # grid: every combination of the values
      - {key: payload.mass_kg, values: [0.5, 2.24, 5.0]}
      - {scale: [disturbance.eta_x.bound, disturbance.eta_phi.bound], values: [0.5, 1, 2]}
    random:                           # seeded samples, each drawing every axis once
      samples: 20
      seed: 1
      axes:
        - {key: plant.l_m, uniform: [0.5, 1.5]}
        - {key: plant.B_x_n_s_per_m, normal: [0.17, 0.02]}
        - {key: payload.mass_kg, log_uniform: [0.5, 10.0]}
    thresholds: {rms_error_m: {max: 0.05}, diverged: {max: 0}}
    report: [rms_error_m, max_abs_sway_after_settle_rad]   # the metrics the report maps

A key is a dotted path into the scenario (``disturbance.eta_x.components.1.seed``: a list
index is a number; a list of keys sets each to the value); ``scale`` multiplies the base
values of its keys; ``label`` names the axis in the results (``param.<label>``). A point is the base
with its values set, loaded and checked as any scenario; its key is a hash of the resolved
scenario and the mode, so a rerun of the sweep knows the points already done whatever the
order of the file.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hil.config.loader import load_dataclass, parse_yaml, to_data
from hil.config.scenario import Scenario, load_scenario
from hil.config.yaml12 import read_config_text, yaml_problem
from hil.errors import ConfigError

MODES = ("mil", "lockstep")
DISTRIBUTIONS = ("uniform", "normal", "log_uniform")
_TOP_KEYS = {"name", "description", "base", "set", "mode", "variants", "axes", "random",
             "thresholds", "report"}


@dataclass(frozen=True)
class Point:
    """One run of a sweep: its parameters (axis label -> value), its variant, the resolved
    scenario as data (what a worker loads) and the key that names it."""

    index: int
    variant: str
    params: dict[str, float]
    scenario: dict
    mode: str
    key: str


@dataclass(frozen=True)
class Sweep:
    name: str
    source: str
    mode: str
    points: tuple[Point, ...]
    axes: tuple[str, ...]              # the parameter labels, grid then random
    variants: tuple[str, ...]
    grid_axes: int = 0                 # how many of ``axes`` are grid axes (the first ones)
    thresholds: dict = field(default_factory=dict)
    description: str = ""
    report_metrics: tuple[str, ...] = ()

    def manifest(self) -> dict:
        """What the report needs of the sweep file, written next to the results."""
        return {"name": self.name, "description": self.description, "mode": self.mode,
                "axes": list(self.axes), "grid_axes": list(self.axes[:self.grid_axes]),
                "random_axes": list(self.axes[self.grid_axes:]),
                "variants": list(self.variants), "source": Path(self.source).name,
                "thresholds": self.thresholds, "report_metrics": list(self.report_metrics),
                "points": len(self.points)}


def point_key(scenario_data: dict, mode: str) -> str:
    """16 hex digits of the sha256 of the resolved scenario (canonical JSON) and the mode."""
    text = json.dumps({"mode": mode, "scenario": scenario_data}, sort_keys=True,
                      separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _walk(data: Any, parts: list[str], source: str, key: str) -> tuple[Any, str | int]:
    """The container holding the last part of a dotted key, and that part."""
    node = data
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ConfigError(source, [f"{key}: {part} is not an index of a list of "
                                           f"{len(node)}"])
            part = int(part)
        elif not isinstance(node, dict) or (not last and part not in node):
            raise ConfigError(source, [f"{key}: no {part!r} in the scenario"])
        if last:
            return node, part
        node = node[part]
    raise ConfigError(source, [f"{key}: an empty key"])


def set_key(data: dict, key: str, value: Any, source: str) -> None:
    node, part = _walk(data, key.split("."), source, key)
    node[part] = value


def get_key(data: dict, key: str, source: str) -> Any:
    node, part = _walk(data, key.split("."), source, key)
    if isinstance(node, dict) and part not in node:
        raise ConfigError(source, [f"{key}: no {part!r} in the scenario"])
    return node[part]


@dataclass(frozen=True)
class _Axis:
    label: str
    keys: tuple[str, ...]
    scale: bool
    values: tuple = ()
    distribution: str = ""
    bounds: tuple[float, float] = (0.0, 0.0)

    def apply(self, data: dict, base: dict, value: float, source: str) -> None:
        for key in self.keys:
            v = get_key(base, key, source) * value if self.scale else value
            set_key(data, key, v, source)


def _axis(spec: Any, where: str, source: str, random: bool) -> _Axis:
    if not isinstance(spec, dict) or ("key" in spec) == ("scale" in spec):
        raise ConfigError(source, [f"{where} must be a mapping with a key or a scale list"])
    scale = "scale" in spec
    keys = spec["scale"] if scale else spec["key"]
    keys = tuple(keys) if isinstance(keys, list) else (keys,)
    if not keys or not all(isinstance(k, str) for k in keys):
        raise ConfigError(source, [f"{where}: keys must be strings"])
    label = spec.get("label", f"scale({','.join(keys)})" if scale else ",".join(keys))
    if not random:
        values = spec.get("values")
        if not isinstance(values, list) or not values:
            raise ConfigError(source, [f"{where}.values must be a non-empty list"])
        return _Axis(label, keys, scale, values=tuple(values))
    dists = [d for d in DISTRIBUTIONS if d in spec]
    if len(dists) != 1:
        raise ConfigError(source, [f"{where} must give one of {', '.join(DISTRIBUTIONS)}"])
    bounds = spec[dists[0]]
    if (not isinstance(bounds, list) or len(bounds) != 2
            or not all(isinstance(b, int | float) for b in bounds)):
        raise ConfigError(source, [f"{where}.{dists[0]} must be a list of two numbers"])
    if dists[0] == "log_uniform" and not 0 < bounds[0] <= bounds[1]:
        raise ConfigError(source, [f"{where}.log_uniform bounds must be 0 < low <= high"])
    return _Axis(label, keys, scale, distribution=dists[0], bounds=tuple(map(float, bounds)))


def _draw(axis: _Axis, rng: np.random.Generator) -> float:
    a, b = axis.bounds
    if axis.distribution == "uniform":
        return float(rng.uniform(a, b))
    if axis.distribution == "normal":
        return float(rng.normal(a, b))
    return float(math.exp(rng.uniform(math.log(a), math.log(b))))


def _variants(spec: Any, source: str) -> list[tuple[str, dict]]:
    if spec is None:
        return [("", {})]
    out = []
    for i, v in enumerate(spec if isinstance(spec, list) else [None]):
        if isinstance(v, str):
            out.append((v, {"controller.kind": v}))
        elif isinstance(v, dict) and isinstance(v.get("name"), str):
            out.append((v["name"], dict(v.get("set") or {})))
        else:
            raise ConfigError(source, [f"variants[{i}] must be a controller kind or a mapping "
                                       "with a name and a set"])
    return out


def _samples(spec: dict, source: str) -> tuple[list[_Axis], list[list[float]]]:
    if not spec:
        return [], [[]]
    axes = [_axis(a, f"random.axes[{i}]", source, True) for i, a in enumerate(spec.get("axes", []))]
    n, seed = spec.get("samples"), spec.get("seed", 0)
    if not isinstance(n, int) or n < 1 or not isinstance(seed, int):
        raise ConfigError(source, ["random.samples must be an integer >= 1, random.seed an "
                                   "integer"])
    rng = np.random.default_rng(seed)
    return axes, [[_draw(a, rng) for a in axes] for _ in range(n)]


def _resolve(base: dict, overrides: dict, source: str, where: str) -> dict:
    """The scenario of the overrides, loaded and checked, back as data."""
    data = copy.deepcopy(base)
    for key, value in overrides.items():
        set_key(data, key, value, source)
    scenario = load_dataclass(Scenario, data, f"{source} ({where})")
    return to_data(scenario)


def load_sweep(path: str | Path) -> Sweep:
    """Reads a sweep file and expands its points (``ConfigError`` for a bad file or point)."""
    path = Path(path)
    source = str(path)
    duplicates: list[str] = []
    try:  # read as a scenario is: a regular file of a bounded size, every key once
        spec = parse_yaml(read_config_text(path), duplicates)
    except yaml.YAMLError as exc:
        raise ConfigError(source, [f"not valid YAML: {yaml_problem(exc)}"]) from exc
    if duplicates:
        raise ConfigError(source, duplicates)
    if not isinstance(spec, dict) or "base" not in spec:
        raise ConfigError(source, ["a sweep file is a mapping with a base scenario"])
    if unknown := set(spec) - _TOP_KEYS:
        raise ConfigError(source, [f"unknown keys: {', '.join(sorted(unknown))}"])
    mode = spec.get("mode", "mil")
    if mode not in MODES:
        raise ConfigError(source, [f"mode (={mode}) must be one of {', '.join(MODES)}"])
    base = to_data(load_scenario(path.parent / spec["base"]))
    common = dict(spec.get("set") or {})
    grid = [_axis(a, f"axes[{i}]", source, False) for i, a in enumerate(spec.get("axes", []))]
    random_axes, samples = _samples(spec.get("random") or {}, source)
    variants = _variants(spec.get("variants"), source)
    # the base the scale axes multiply: the base scenario with the common keys set
    scaled_base = copy.deepcopy(base)
    for key, value in common.items():
        set_key(scaled_base, key, value, source)
    points = []
    for values in itertools.product(*(a.values for a in grid)):
        for drawn in samples:
            for name, variant_set in variants:
                data = copy.deepcopy(scaled_base)
                for axis, v in zip(grid + random_axes, list(values) + drawn):
                    axis.apply(data, scaled_base, v, source)
                resolved = _resolve(data, variant_set, source, f"point {len(points)}")
                params = {a.label: float(v) for a, v in zip(grid + random_axes,
                                                             list(values) + drawn)}
                points.append(Point(len(points), name or resolved["controller"]["kind"],
                                    params, resolved, mode, point_key(resolved, mode)))
    labels = tuple(a.label for a in grid + random_axes)
    return Sweep(spec.get("name", path.stem), source, mode, tuple(points), labels,
                 tuple(p.variant for p in points[:len(variants)]), len(grid),
                 dict(spec.get("thresholds") or {}), spec.get("description", ""),
                 tuple(spec.get("report") or ()))
