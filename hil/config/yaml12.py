"""YAML text in and out: the YAML 1.2 core schema's plain scalars, keys given twice found, a
file read with a size bound.

YAML is read with the YAML 1.2 core schema's plain scalars, not PyYAML's YAML 1.1 ones:
``1e-3``, ``1E3``, ``+.5`` are numbers, ``0o17`` and ``0x1F`` integers, and only ``true`` and
``false`` are booleans (``yes``, ``no``, ``on``, ``off`` stay strings). The dumper quotes a
string that either schema would read as something else.

A file is read only if it is a regular file of at most ``MAX_CONFIG_BYTES`` (a device such as
``/dev/zero`` or a huge file would otherwise fill the memory); a key given twice in one mapping
is noted (PyYAML keeps the last silently) for the loader to report with the other problems.
"""

from __future__ import annotations

import os
import re
import stat
from collections.abc import Hashable
from pathlib import Path
from typing import Any

import yaml

from hil.errors import ConfigError

# A scenario, network or bus file is a few kB; this bounds what reading one can take.
MAX_CONFIG_BYTES = 1 << 20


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

    def __init__(self, stream):
        super().__init__(stream)
        self.duplicates: list[str] = []  # every key given twice, found while constructing

    def construct_mapping(self, node: yaml.Node, deep: bool = False) -> dict:
        """A mapping, noting each key given twice in it (``duplicates``) with both lines."""
        if isinstance(node, yaml.MappingNode):
            seen: dict = {}
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                line = key_node.start_mark.line + 1
                if isinstance(key, Hashable) and key in seen:
                    self.duplicates.append(f"duplicate key {key!r} at line {line}, column "
                                           f"{key_node.start_mark.column + 1} (first at line "
                                           f"{seen[key]})")
                elif isinstance(key, Hashable):
                    seen[key] = line
        return super().construct_mapping(node, deep=deep)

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


class Yaml12Dumper(yaml.SafeDumper):
    """Quotes a string that a YAML 1.1 or a YAML 1.2 reader would take for another type."""

    yaml_implicit_resolvers = {first: list(entries) for first, entries
                               in yaml.SafeDumper.yaml_implicit_resolvers.items()}


for _tag, _regexp, _first in _CORE:
    _Yaml12Loader.add_implicit_resolver(_tag, _regexp, list(_first))
    Yaml12Dumper.add_implicit_resolver(_tag, _regexp, list(_first))
_Yaml12Loader.add_constructor("tag:yaml.org,2002:int", _Yaml12Loader.construct_core_int)


def parse_yaml(text: str, duplicates: list[str] | None = None) -> Any:
    """YAML text as Python data, read with the YAML 1.2 core schema (see above); each key
    given twice in a mapping is appended to ``duplicates`` (when given)."""
    loader = _Yaml12Loader(text)
    try:
        data = loader.get_single_data()
    finally:
        loader.dispose()
    if duplicates is not None:
        duplicates.extend(loader.duplicates)
    return data


def yaml_problem(exc: yaml.YAMLError) -> str:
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


def read_config_text(path: Path) -> str:
    """A config file's text: a regular file, at most ``MAX_CONFIG_BYTES``, UTF-8 (ConfigError
    otherwise, before more than that is read)."""
    try:  # O_NONBLOCK: opening a pipe with no writer would wait for one
        with os.fdopen(os.open(path, os.O_RDONLY | os.O_NONBLOCK), "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise ConfigError(str(path), ["not a regular file (a device, a directory or a "
                                              "pipe): a config is a YAML file"])
            raw = f.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ConfigError(str(path), [f"cannot read file: {exc.strerror}"]) from exc
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(str(path), [f"larger than {MAX_CONFIG_BYTES >> 20} MiB: a config "
                                      "file is a few kB"])
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(str(path), [f"not a text file: byte {exc.start} is not UTF-8 "
                                      "(a YAML file is text)"]) from exc
