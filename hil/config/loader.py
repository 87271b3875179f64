"""YAML into frozen dataclasses, with every problem reported at once.

``load_dataclass(cls, data)`` walks the dataclass fields: unknown keys are rejected, types are
checked, the rules declared in field metadata (``controller.params.rule``) are applied, and a
dataclass may add cross-field rules with a ``check() -> list[str]`` method. Each problem names
its YAML path and the violated rule, e.g. ``controller.mu_per_s (=-3) must be > 0``; they are
all raised together in one ``ConfigError``.

A field whose metadata holds ``variants`` ({kind name: dataclass}) takes a mapping with a
``kind`` key that selects the dataclass (see ``variant``).

YAML is read with the YAML 1.2 core schema's plain scalars, not PyYAML's YAML 1.1 ones:
``1e-3``, ``1E3``, ``+.5`` are numbers, ``0o17`` and ``0x1F`` integers, and only ``true`` and
``false`` are booleans (``yes``, ``no``, ``on``, ``off`` stay strings). ``dump_yaml`` quotes a
string that either schema would read as something else.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from pathlib import Path
from typing import Any

import yaml

from hil.errors import ConfigError

_MISSING = object()

# The YAML 1.2 core schema (yaml.org/spec/1.2.2, 10.3.2), by the first characters they take.
_CORE_BOOL = re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$")
_CORE_INT = re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$")
_CORE_FLOAT = re.compile(r"""^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?
                            |[-+]?\.(?:inf|Inf|INF)
                            |\.(?:nan|NaN|NAN))$""", re.X)
_CORE = (("tag:yaml.org,2002:bool", _CORE_BOOL, "tTfF"),
         ("tag:yaml.org,2002:int", _CORE_INT, "-+0123456789"),  # before float: 10 is an int
         ("tag:yaml.org,2002:float", _CORE_FLOAT, "-+0123456789."))
_CORE_TAGS = {tag for tag, _, _ in _CORE}


def _without_yaml11_scalars(resolvers: dict) -> dict:
    """PyYAML's implicit resolvers minus its YAML 1.1 booleans, integers and floats."""
    return {first: [(tag, rx) for tag, rx in entries if tag not in _CORE_TAGS]
            for first, entries in resolvers.items()}


class _Yaml12Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` with the YAML 1.2 core schema's booleans, integers and floats."""

    yaml_implicit_resolvers = _without_yaml11_scalars(yaml.SafeLoader.yaml_implicit_resolvers)

    def construct_core_int(self, node: yaml.Node) -> int:
        text = self.construct_scalar(node)
        try:
            if text.startswith("0o"):
                return int(text[2:], 8)
            if text.startswith("0x"):
                return int(text[2:], 16)
            return int(text, 10)
        except ValueError:  # an explicit !!int tag on something else
            raise yaml.constructor.ConstructorError(
                None, None, f"{text!r} is not a YAML 1.2 integer", node.start_mark) from None


class _Yaml12Dumper(yaml.SafeDumper):
    """Quotes a string that a YAML 1.1 or a YAML 1.2 reader would take for another type."""

    yaml_implicit_resolvers = {first: list(entries) for first, entries
                               in yaml.SafeDumper.yaml_implicit_resolvers.items()}


for _tag, _regexp, _first in _CORE:
    _Yaml12Loader.add_implicit_resolver(_tag, _regexp, list(_first))
    _Yaml12Dumper.add_implicit_resolver(_tag, _regexp, list(_first))
_Yaml12Loader.add_constructor("tag:yaml.org,2002:int", _Yaml12Loader.construct_core_int)


def parse_yaml(text: str) -> Any:
    """YAML text as Python data, read with the YAML 1.2 core schema (see above)."""
    return yaml.load(text, Loader=_Yaml12Loader)  # noqa: S506 - a SafeLoader subclass


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """A PyYAML error in one line: what, where (line and column, 1-based), in what context."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None)
    if problem is None or mark is None:  # a ReaderError, an error without a position
        return " ".join(str(exc).split())
    text = f"{problem} at line {mark.line + 1}, column {mark.column + 1}"
    context, where = getattr(exc, "context", None), getattr(exc, "context_mark", None)
    if context and where is not None:
        text += f" ({context} at line {where.line + 1}, column {where.column + 1})"
    elif context:
        text += f" ({context})"
    return text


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
    if not isinstance(value, dict):
        problems.append(f"{path} must be a mapping")
        return _MISSING
    key_type, value_type = args
    out = {}
    for k, v in value.items():
        key = _convert(f"{path} key {_fmt(k)}", k, key_type, None, problems)
        item = _convert(f"{path}.{k}", v, value_type, None, problems)
        if key is not _MISSING and item is not _MISSING:
            out[key] = item
    return out if len(out) == len(value) else _MISSING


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
    if data is None:
        data = {}
    if not isinstance(data, dict):
        problems.append(f"{path or '<top>'} must be a mapping")
        return _MISSING
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    prefix = f"{path}." if path else ""
    for key in data:
        if key not in fields:
            problems.append(f"{prefix}{key}: unknown key (expected one of: {', '.join(fields)})")
    values = {}
    n_before = len(problems)
    for name, f in fields.items():
        if name not in data:
            continue
        p = f"{prefix}{name}"
        v = _convert(p, data[name], hints[name], f.metadata, problems)
        if v is _MISSING:
            continue
        if "rule" in f.metadata and v is not None:
            _check_rule(p, v, f.metadata["rule"], problems)
        values[name] = v
    if len(problems) > n_before:
        return _MISSING
    try:
        obj = cls(**values)
    except (ValueError, TypeError) as exc:
        problems.append(f"{path or '<top>'}: {exc}")
        return _MISSING
    if hasattr(obj, "check"):
        problems.extend(f"{prefix}{msg}" for msg in obj.check())
    return obj


def load_dataclass(cls: type, data: Any, source: str = "<config>") -> Any:
    """Builds ``cls`` from parsed YAML ``data``; raises ConfigError listing every problem."""
    problems: list[str] = []
    obj = _load(cls, data, "", problems)
    if problems:
        raise ConfigError(source, problems)
    return obj


def load_yaml(cls: type, path: str | Path) -> Any:
    """Reads a YAML file (``parse_yaml``) and builds ``cls`` from it."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(str(path), [f"cannot read file: {exc.strerror}"]) from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(str(path), [f"not a text file: byte {exc.start} is not UTF-8 "
                                      "(a YAML file is text)"]) from exc
    try:
        data = parse_yaml(text)
    except yaml.YAMLError as exc:
        raise ConfigError(str(path), [f"not valid YAML: {_yaml_problem(exc)}"]) from exc
    return load_dataclass(cls, data, str(path))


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
    Path(path).write_text(yaml.dump(to_data(obj), Dumper=_Yaml12Dumper, sort_keys=False))
