"""YAML into frozen dataclasses, with every problem reported at once.

``load_dataclass(cls, data)`` walks the dataclass fields: unknown keys are rejected, types are
checked, the rules declared in field metadata (``controller.params.rule``) are applied, and a
dataclass may add cross-field rules with a ``check() -> list[str]`` method. Each problem names
its YAML path and the violated rule, e.g. ``controller.mu_per_s (=-3) must be > 0``; they are
all raised together in one ``ConfigError``.

A field whose metadata holds ``variants`` ({kind name: dataclass}) takes a mapping with a
``kind`` key that selects the dataclass (see ``variant``).

A file is read as YAML 1.2 (``hil.config.yaml12``: its core schema's scalars, a size bound);
a key given twice in one mapping is a problem like the others, and an empty file warns
(``ConfigWarning``) that the defaults run. A problem in one field does not hide the others:
the cross-field rules still run, with the wrong values at their defaults (``_build``).
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from hil.config.yaml12 import Yaml12Dumper, parse_yaml, read_config_text, yaml_problem
from hil.errors import ConfigError, ConfigWarning

# parse_yaml is imported from here by other modules (read from hil.config.yaml12)
__all__ = ["dump_yaml", "kind_of", "load_dataclass", "load_yaml", "parse_yaml", "read_yaml",
           "to_data", "variant", "variant_list"]

_MISSING = object()


def variant(choices: dict[str, type], default: str | None) -> Any:
    """A field holding one of several dataclasses, picked by the YAML ``kind`` key."""
    if default is None:
        return dataclasses.field(default=None, metadata={"variants": choices})
    return dataclasses.field(default_factory=choices[default], metadata={"variants": choices})


def variant_list(choices: dict[str, type]) -> Any:
    """A field holding a list of such dataclasses."""
    return dataclasses.field(default=(), metadata={"variants": choices, "list": True})


def kind_of(obj: Any, choices: dict[str, type]) -> str:
    """The ``kind`` name under which a variant object's class is registered."""
    return next(k for k, c in choices.items() if isinstance(obj, c))


def _fmt(value: Any) -> str:
    return repr(value) if isinstance(value, str) else str(value)


def _check_rule(path: str, value: Any, rule: tuple[str, Any], problems: list[str]) -> None:
    op, bound = rule
    ok = {
        ">": lambda: value > bound,
        ">=": lambda: value >= bound,
        "<": lambda: value < bound,
        "<=": lambda: value <= bound,
        "in": lambda: value in bound,
    }[op]()
    if not ok:
        what = f"be one of {', '.join(map(str, bound))}" if op == "in" else f"be {op} {bound}"
        problems.append(f"{path} (={_fmt(value)}) must {what}")


def _convert(path: str, value: Any, tp: Any, meta: Any, problems: list[str]) -> Any:
    """Converts one YAML value to type ``tp``; appends problems and returns _MISSING on error."""
    if meta and "variants" in meta:
        return _variant(path, value, meta, problems)
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return _union(path, value, typing.get_args(tp), problems)
    if dataclasses.is_dataclass(tp):
        return _load(tp, value, path, problems)
    if origin is dict:
        return _mapping(path, value, typing.get_args(tp), problems)
    if origin in (tuple, list):
        return _sequence(path, value, origin, typing.get_args(tp), problems)
    if tp in _SCALARS:
        return _scalar(path, value, tp, problems)
    raise TypeError(f"unsupported config type {tp!r} at {path}")


def _variant(path: str, value: Any, meta: dict, problems: list[str]) -> Any:
    """One of several dataclasses, picked by the value's ``kind`` (a list of them for a
    ``variant_list`` field)."""
    choices = meta["variants"]
    if meta.get("list"):
        if not isinstance(value, list):
            problems.append(f"{path} must be a list")
            return _MISSING
        items = [_variant(f"{path}[{i}]", v, {"variants": choices}, problems)
                 for i, v in enumerate(value)]
        return _MISSING if any(i is _MISSING for i in items) else tuple(items)
    if not isinstance(value, dict) or "kind" not in value:
        problems.append(f"{path} must be a mapping with a 'kind' key "
                        f"(one of: {', '.join(choices)})")
        return _MISSING
    kind = value["kind"]
    if kind not in choices:
        problems.append(f"{path}.kind (={_fmt(kind)}) must be one of {', '.join(choices)}")
        return _MISSING
    rest = {k: v for k, v in value.items() if k != "kind"}
    return _load(choices[kind], rest, path, problems)


def _union(path: str, value: Any, args: tuple, problems: list[str]) -> Any:
    """``A | B | None``: None if allowed, else the first type after A that takes the value as
    it is, else A (whose problems are the ones reported)."""
    if value is None and type(None) in args:
        return None
    inner = [a for a in args if a is not type(None)]
    for alternative in inner[1:]:
        scratch: list[str] = []
        converted = _convert(path, value, alternative, None, scratch)
        if not scratch and type(value) is alternative:
            return converted
    return _convert(path, value, inner[0], None, problems)


def _mapping(path: str, value: Any, args: tuple, problems: list[str]) -> Any:
    """A dict; with problems, a partial one (a wrong dataclass item as its partial object, see
    ``_build``, other wrong items left out), so that the rules of the dataclass holding it
    still see its other items (a network's nodes)."""
    if not isinstance(value, dict):
        problems.append(f"{path} must be a mapping")
        return _MISSING
    key_type, value_type = args
    out = {}
    for k, v in value.items():
        key = _convert(f"{path} key {_fmt(k)}", k, key_type, None, problems)
        if dataclasses.is_dataclass(value_type):
            item = _build(value_type, v, f"{path}.{k}", problems)[0]
            item = _MISSING if item is None else item
        else:
            item = _convert(f"{path}.{k}", v, value_type, None, problems)
        if key is not _MISSING and item is not _MISSING:
            out[key] = item
    return out


def _sequence(path: str, value: Any, origin: type, args: tuple, problems: list[str]) -> Any:
    """A list or tuple (``tuple[T, ...]``, or a fixed ``tuple[A, B]``), always as a tuple."""
    if not isinstance(value, list | tuple):
        problems.append(f"{path} must be a list")
        return _MISSING
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        elem = [args[0]] * len(value)
    elif origin is tuple:
        if len(value) != len(args):
            problems.append(f"{path} must have {len(args)} elements, not {len(value)}")
            return _MISSING
        elem = list(args)
    else:
        elem = [args[0]] * len(value)
    items = [_convert(f"{path}[{i}]", v, t, None, problems)
             for i, (v, t) in enumerate(zip(value, elem))]
    return _MISSING if any(i is _MISSING for i in items) else tuple(items)


# A scalar type -> whether a YAML value is one, and what it must be otherwise.
_SCALARS = {
    float: (lambda v: not isinstance(v, bool) and isinstance(v, int | float), "a number"),
    int: (lambda v: not isinstance(v, bool) and isinstance(v, int), "an integer"),
    bool: (lambda v: isinstance(v, bool), "true or false"),
    str: (lambda v: isinstance(v, str), "a string"),
}


def _scalar(path: str, value: Any, tp: type, problems: list[str]) -> Any:
    """A number (finite, as a float), an integer, a boolean or a string."""
    takes, what = _SCALARS[tp]
    if not takes(value):
        problems.append(f"{path} (={_fmt(value)}) must be {what}")
        return _MISSING
    if tp is float:
        if not math.isfinite(value):
            problems.append(f"{path} (={_fmt(value)}) must be finite")
            return _MISSING
        return float(value)
    return value


def _load(cls: type, data: Any, path: str, problems: list[str]) -> Any:
    """The dataclass ``cls`` from a mapping, or _MISSING with every problem appended."""
    obj, ok = _build(cls, data, path, problems)
    return obj if ok else _MISSING


def _build(cls: type, data: Any, path: str, problems: list[str]) -> tuple[Any, bool]:
    """(object, whether it is valid). An invalid one has its wrong fields at their defaults
    (None if it cannot be built): so the cross-field rules (``check``) of this dataclass and
    of the ones holding it still run, and every problem of a file comes in one round."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        problems.append(f"{path or '<top>'} must be a mapping")
        return None, False
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    prefix = f"{path}." if path else ""
    n_before = len(problems)
    for key in data:
        if key not in fields:
            problems.append(f"{prefix}{key}: unknown key (expected one of: {', '.join(fields)})")
    values = {name: v for name, f in fields.items() if name in data
              and (v := _field(f"{prefix}{name}", data[name], hints[name], f, problems))
              is not _MISSING}
    wrong = [_problem_path(p) for p in problems[n_before:]]
    try:
        obj = cls(**values)
    except (ValueError, TypeError) as exc:
        problems.append(f"{path or '<top>'}: {exc}")
        return None, False
    if hasattr(obj, "check"):
        problems.extend(f"{prefix}{msg}" for msg in obj.check()
                        if not _names_any(prefix, msg, wrong))
    return obj, not wrong


def _field(path: str, value: Any, tp: Any, f: dataclasses.Field, problems: list[str]) -> Any:
    """One field's value; a nested dataclass or a dict that is wrong comes back partial (see
    ``_build``, ``_mapping``), anything else wrong as _MISSING, its default then taking its
    place."""
    if dataclasses.is_dataclass(tp) and not f.metadata.get("variants"):
        obj, _ = _build(tp, value, path, problems)
        return _MISSING if obj is None else obj
    n_before = len(problems)
    v = _convert(path, value, tp, f.metadata, problems)
    if v is not _MISSING and "rule" in f.metadata and v is not None:
        _check_rule(path, v, f.metadata["rule"], problems)
    return _MISSING if len(problems) > n_before and not isinstance(v, dict) else v


def _problem_path(problem: str) -> str:
    """The YAML path a problem starts with (``drive.delay_cycles (=0) must ...``)."""
    return problem.split(" ", 1)[0].split(":", 1)[0]


_NAME = re.compile(r"[A-Za-z_][\w]*(?:\.[A-Za-z_][\w]*)*")


def _names_any(prefix: str, message: str, wrong: list[str]) -> bool:
    """Whether a cross-field problem names a value that is wrong itself (then its default
    stood in, and the problem would be about a value the file does not hold)."""
    names = {prefix + n for n in _NAME.findall(message)}
    return any(n == w or n.startswith(w + ".") or w.startswith(n + ".")
               for n in names for w in wrong)


def load_dataclass(cls: type, data: Any, source: str = "<config>") -> Any:
    """Builds ``cls`` from parsed YAML ``data``; raises ConfigError listing every problem."""
    problems: list[str] = []
    obj = _load(cls, data, "", problems)
    if problems:
        raise ConfigError(source, problems)
    return obj


def read_yaml(cls: type, path: str | Path,
              prepare: Callable[[Any], Any] | None = None) -> tuple[Any, list[str]]:
    """A YAML file (``read_config_text``, ``parse_yaml``) as ``cls`` and its problems: with
    problems, the object has the wrong values at their defaults (None if it has none), for a
    caller that checks more (another file it names) before it reports them all at once.
    Duplicate keys are problems too; an empty file warns (``ConfigWarning``). ``prepare``:
    the parsed data rewritten before it is built (a dialect's defaults and aliases)."""
    path = Path(path)
    text = read_config_text(path)
    duplicates: list[str] = []
    try:
        data = parse_yaml(text, duplicates)
    except yaml.YAMLError as exc:
        raise ConfigError(str(path), [f"not valid YAML: {yaml_problem(exc)}"]) from exc
    if data is None:
        warnings.warn(ConfigWarning(f"{path} is empty: every key takes its default"),
                      stacklevel=3)
    problems: list[str] = []
    obj, _ = _build(cls, data if prepare is None else prepare(data), "", problems)
    return obj, duplicates + problems


def load_yaml(cls: type, path: str | Path) -> Any:
    """Reads a YAML file as ``cls`` (``read_yaml``); ConfigError listing every problem."""
    obj, problems = read_yaml(cls, path)
    if problems:
        raise ConfigError(str(path), problems)
    return obj


def to_data(obj: Any) -> Any:
    """The inverse of ``load_dataclass``: plain YAML-able data, with ``kind`` for variants."""
    if dataclasses.is_dataclass(obj):
        out = {}
        for f in dataclasses.fields(obj):
            if not f.init:
                continue
            value = getattr(obj, f.name)
            choices = f.metadata.get("variants")
            if choices and f.metadata.get("list"):
                out[f.name] = [{"kind": kind_of(v, choices), **to_data(v)} for v in value]
            elif choices and value is not None:
                out[f.name] = {"kind": kind_of(value, choices), **to_data(value)}
            else:
                out[f.name] = to_data(value)
        return out
    if isinstance(obj, list | tuple):
        return [to_data(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_data(v) for k, v in obj.items()}
    return obj


def dump_yaml(obj: Any, path: str | Path) -> None:
    """Writes a config dataclass as YAML that ``load_yaml`` reads back to an equal object."""
    Path(path).write_text(yaml.dump(to_data(obj), Dumper=Yaml12Dumper, sort_keys=False))
