"""The README and docs/ name only what exists: files, modules, config keys, commands, links.

A reader copies what the docs say; a name that went stale when the code moved (``hil/nodes/``
split into ``hil/drive/`` and ``hil/control/``) sends them nowhere. What is checked, in the
code spans and code blocks of ``README.md`` and ``docs/*.md``:

- a word that starts with a top-level directory of the repository (``hil/``, ``configs/``,
  ...) is a path, and must exist (a glob must match something);
- ``hil.x.y`` is a module, and a name after the module must be defined in it;
- ``plant.``, ``payload.``, ``disturbance.``, ``reference.``, ``controller.``, ``drive.``,
  ``master.`` followed by names is a scenario key, and must be a field of ``Scenario``
  (``controller.`` may also be a module of the ``controller`` package); every key of the
  config reference's table too (``run.`` among them);
- ``crane-hil CMD ...`` must be a subcommand of the CLI, and its ``--options`` its own;
- a relative link must reach a file, and its ``#anchor`` a heading of that file.
"""

from __future__ import annotations

import ast
import dataclasses
import glob
import re
import subprocess
import sys
import typing
from functools import cache
from pathlib import Path

import pytest

from hil.config.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
PATH_ROOTS = ("controller/", "fmu/", "hil/", "configs/", "docs/", "tests/", "tools/", ".ci/")
# Paths a checkout makes on first use, so a fresh clone does not hold them yet.
GENERATED = ("fmu/build",)
KEY_SECTIONS = ("plant", "payload", "disturbance", "reference", "controller", "drive", "master")
# A file of a run directory is named NODE.EXT: drive.arrow is no key of the drive section.
FILE_EXTENSIONS = {"arrow", "json", "jsonl", "rrd", "npz", "stderr", "lock", "py", "yaml",
                   "csv", "blf", "md", "png", "svg", "eds", "dbc"}

SPAN = re.compile(r"(?<!`)`([^`\n]+)`(?!`)")
FENCE = re.compile(r"^```[^\n]*\n(.*?)^```", re.S | re.M)
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
KEY = re.compile(r"^([A-Za-z_]\w*(?:\.(?:[A-Za-z_]\w*|\*))+)(?=$|[\s:=(,])")
MODULE = re.compile(r"^(hil(?:\.\w+)+)")


def _code(text: str) -> tuple[list[str], list[str]]:
    """The inline code spans, and the lines of the fenced code blocks (comments cut off)."""
    blocks = FENCE.findall(text)
    rest = FENCE.sub("", text)
    lines = [line.split(" #")[0] for block in blocks for line in block.splitlines()]
    return SPAN.findall(rest), [line for line in lines if not line.lstrip().startswith("#")]


def _words(snippet: str) -> list[str]:
    return [w.strip("\"',;()[]") for w in re.split(r"[\s=]+", snippet) if w]


def _docs() -> list[tuple[Path, str]]:
    return [(path, path.read_text()) for path in DOCS]


def _where(path: Path) -> str:
    return str(path.relative_to(ROOT))


# ---- paths ---------------------------------------------------------------------------------

def _path_exists(word: str) -> bool:
    word = word.rstrip(".:")
    if any(word.rstrip("/") == g or word.startswith(g + "/") for g in GENERATED):
        return True  # what the build makes there exists only after a build: not judged
    if any(c in word for c in "*?"):
        return bool(glob.glob(str(ROOT / word)))
    return (ROOT / word).exists()


def _is_path(word: str) -> bool:
    """A directory (a trailing /), a file (an extension) or a glob under a top-level directory;
    `controller/sigma` without either is a Rerun entity, not a path."""
    return word.startswith(PATH_ROOTS) and bool(re.search(r"/$|\.\w+$|[*?]", word.rstrip(".:")))


def test_every_path_the_docs_name_exists():
    missing = []
    for path, text in _docs():
        spans, lines = _code(text)
        for snippet in spans + lines:
            for word in _words(snippet):
                if _is_path(word) and not _path_exists(word):
                    missing.append(f"{_where(path)}: {word}")
    assert not missing, "paths that do not exist:\n" + "\n".join(missing)


# ---- modules -------------------------------------------------------------------------------

@cache
def _top_level_names(file: Path) -> frozenset[str]:
    names = set()
    for node in ast.parse(file.read_text()).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names.update(t.id for t in targets if isinstance(t, ast.Name))
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
    return frozenset(names)


def _module_exists(dotted: str) -> bool:
    """hil.a.b[.name]: the longest prefix that is a module, then one name defined in it."""
    parts = dotted.split(".")
    for n in range(len(parts), 0, -1):
        base = ROOT.joinpath(*parts[:n])
        # as Python finds it: a package, else a module (a directory without __init__.py, a
        # namespace package, comes after a module of the same name)
        file = base / "__init__.py"
        if not file.is_file():
            file = base.with_suffix(".py")
        if file.is_file():
            rest = parts[n:]
            return not rest or rest[0] in _top_level_names(file)
    return False


# ---- config keys ---------------------------------------------------------------------------

def _key_exists(dotted: str, cls: type = Scenario) -> bool:
    """a.b.c walks the Scenario's dataclass fields; * is any field; a variant is any of its
    kinds (a reference's keys are those of quintic, trapezoid, ...)."""
    head, _, rest = dotted.partition(".")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    chosen = list(fields.values()) if head == "*" else [fields[head]] if head in fields else []
    if not rest:
        return bool(chosen)
    hints = typing.get_type_hints(cls)
    for f in chosen:
        variants = f.metadata.get("variants")
        classes = list(variants.values()) if variants else [hints[f.name]]
        if rest == "kind" and variants:
            return True
        for sub in classes:
            sub = typing.get_args(sub)[0] if typing.get_origin(sub) is tuple else sub
            if dataclasses.is_dataclass(sub) and _key_exists(rest, sub):
                return True
    return False


def _is_key_like(snippet: str) -> str | None:
    m = KEY.match(snippet)
    if not m or m.group(1).split(".")[0] not in KEY_SECTIONS:
        return None
    key = m.group(1)
    return None if key.rsplit(".", 1)[-1] in FILE_EXTENSIONS else key


def _table_rows(text: str, header: str) -> list[list[str]]:
    """The cells of every row of the table whose header line starts with ``header``."""
    rows, in_table = [], False
    for line in text.splitlines():
        if line.startswith(header):
            in_table = True
        elif in_table and not line.startswith("|"):
            in_table = False
        elif in_table and not line.startswith("| ---"):
            rows.append(line.split("|")[1:-1])
    return rows


def _table_keys(text: str, header: str) -> list[str]:
    """Every key in the first cell of the table under ``header``: a bare name after a dotted
    one is its sibling (`controller.surface.alpha_a`, `alpha_u`)."""
    keys = []
    for cells in _table_rows(text, header):
        prefix = ""
        for name in SPAN.findall(cells[0]):
            if "." in name:
                prefix = name.rsplit(".", 1)[0] + "."
                keys.append(name)
            else:
                keys.append(prefix + name)
    return keys


def test_every_module_and_config_key_the_docs_name_exists():
    missing, table_keys = [], 0
    for path, text in _docs():
        spans, _ = _code(text)
        for snippet in spans:
            module = MODULE.match(snippet)
            if module and not _module_exists(module.group(1)):
                missing.append(f"{_where(path)}: module {module.group(1)}")
            key = _is_key_like(snippet)
            if key and not (_key_exists(key) or _module_exists(key)):
                missing.append(f"{_where(path)}: key {key}")
    assert not missing, "names that do not exist:\n" + "\n".join(missing)


def test_the_config_reference_names_every_key_and_only_keys():
    keys = _table_keys((ROOT / "docs" / "config.md").read_text(), "| key | default |")
    assert len(keys) > 40, "the config reference's table was not found"
    assert [k for k in keys if not _key_exists(k)] == []
    assert [leaf for leaf in _leaf_keys(Scenario) if not any(_covers(k, leaf) for k in keys)] == []


def _covers(doc_key: str, leaf: str) -> bool:
    """`disturbance.*.components` covers `disturbance.eta_x.components`; `payload.changes`
    covers what is inside it; `reference.kind` covers the variant `reference`."""
    doc, key = doc_key.split("."), leaf.split(".")
    return all(d in ("*", k) for d, k in zip(doc, key))


def _leaf_keys(cls: type, prefix: str = "") -> list[str]:
    """Every scenario key down to a plain value, a list or a variant (documented as a whole)."""
    hints, keys = typing.get_type_hints(cls), []
    for f in dataclasses.fields(cls):
        sub = hints[f.name]
        if dataclasses.is_dataclass(sub) and not f.metadata.get("variants"):
            keys += _leaf_keys(sub, prefix + f.name + ".")
        else:
            keys.append(prefix + f.name)
    return keys


def test_the_fault_tables_name_real_kinds_and_keys():
    from hil.config.faults import FAULT_KINDS
    text = (ROOT / "docs" / "faults.md").read_text()
    fields = {k: {f.name for f in dataclasses.fields(c)} for k, c in FAULT_KINDS.items()}
    common = _table_keys(text, "| key | default |")
    assert common and [k for k in common if not all(k in f for f in fields.values()
                                                    if "ids" in f)] == []
    kinds = [cells[:2] for cells in _table_rows(text, "| kind | keys |")]
    named = {k for cell, _ in kinds for k in SPAN.findall(cell)}
    assert named == set(FAULT_KINDS)
    for cell, keys in kinds:
        for kind in SPAN.findall(cell):
            assert set(SPAN.findall(keys)) - {"none"} <= fields[kind] | {"process"}, kind


# ---- commands ------------------------------------------------------------------------------

@cache
def _help(*command: str) -> str:
    done = subprocess.run([sys.executable, "-m", "hil.cli", *command, "--help"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, f"crane-hil {' '.join(command)} --help: {done.stderr}"
    return done.stdout


def _choices(help_text: str) -> set[str]:
    """The choices of the command's positional argument: its subcommands (or bench's which)."""
    section = help_text.partition("positional arguments:")[2].split("\n\n")[0]
    found = re.search(r"\{([\w,-]+)\}", section)
    return set(found.group(1).split(",")) if found else set()


def _command_problem(words: list[str]) -> str | None:
    """words after `crane-hil`: [--debug] SUB [SUBSUB] args and --options."""
    while words and words[0] == "--debug":
        words = words[1:]
    if not words or words[0].startswith("-") or words[0].isupper():  # none, or CMD
        return None
    command = [words[0]]
    if command[0] not in _choices(_help()):
        return f"no subcommand {command[0]}"
    sub = _choices(_help(*command))
    if sub and len(words) > 1 and re.fullmatch(r"[a-z]+", words[1]):
        if words[1] not in sub:
            return f"no subcommand {command[0]} {words[1]}"
        command.append(words[1])
    known = set(re.findall(r"--[\w-]+", _help(*command)))
    unknown = [w for w in words if w.startswith("--") and w not in known]
    return f"crane-hil {' '.join(command)} has no option {unknown[0]}" if unknown else None


def test_every_crane_hil_command_the_docs_name_is_real():
    problems, seen = [], 0
    for path, text in _docs():
        spans, lines = _code(text)
        for snippet in spans + lines:
            for found in re.finditer(r"(?:^|\s)crane-hil\s+([^`|\n]*?)(?=$|\s[|&;]|`)",
                                     snippet.replace("\\|", "|")):
                words = re.findall(r"--?[\w-]+|[\w./:*-]+", found.group(1))
                seen += 1
                problem = _command_problem(words)
                if problem:
                    problems.append(f"{_where(path)}: `crane-hil {found.group(1)}`: {problem}")
    assert not problems, "\n".join(problems)
    assert seen > 20


# ---- links ---------------------------------------------------------------------------------

def _anchors(md: Path) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to hyphens."""
    heads = re.findall(r"^#+\s+(.*)$", FENCE.sub("", md.read_text()), re.M)
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in heads}


def test_every_relative_link_reaches_its_file_and_heading():
    broken = []
    for path, text in _docs():
        for target in LINK.findall(FENCE.sub("", text)):
            if re.match(r"^[a-z]+:", target):
                continue
            file, _, anchor = target.partition("#")
            dest = (path.parent / file).resolve() if file else path
            if not dest.exists():
                broken.append(f"{_where(path)}: {target}")
            elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
                broken.append(f"{_where(path)}: {target} (no such heading)")
    assert not broken, "broken links:\n" + "\n".join(broken)


# ---- the checks catch what they are for ----------------------------------------------------

@pytest.mark.parametrize("word, ok", [("hil/drive/node.py", True), ("hil/nodes/drive.py", False),
                                      ("configs/*.yaml", True), ("configs/*.toml", False),
                                      ("fmu/build/", True)])
def test_the_path_check_tells_stale_from_real(word, ok):
    assert _path_exists(word) is ok


@pytest.mark.parametrize("name, ok", [("hil.bus.echo.EchoFreeBus", True), ("hil.runs.machine", True),
                                      ("hil.nodes.sync", False), ("hil.bus.echo.NoSuchBus", False)])
def test_the_module_check_tells_stale_from_real(name, ok):
    assert _module_exists(name) is ok


@pytest.mark.parametrize("key, ok", [("drive.watchdog_cycles", True), ("reference.v_max_m_per_s", True),
                                     ("disturbance.*.components", True), ("reference.kind", True),
                                     ("drive.watchdog_cycle", False), ("plant.M_kg.x", False),
                                     ("faults", True), ("master.on_fault", True)])
def test_the_key_check_tells_stale_from_real(key, ok):
    assert _key_exists(key) is ok


@pytest.mark.parametrize("line, ok", [("run configs/paper_fig4.yaml --out runs/x", True),
                                      ("bench hil --against REV --rounds 3", True),
                                      ("fmu build --force", True), ("--debug mil c --out d", True),
                                      ("simulate configs/paper_fig4.yaml", False),
                                      ("run configs/paper_fig4.yaml --output d", False),
                                      ("fmu rebuild", False)])
def test_the_command_check_tells_stale_from_real(line, ok):
    words = re.findall(r"--?[\w-]+|[\w./:*-]+", line)
    assert (_command_problem(words) is None) is ok


def test_the_anchor_check_follows_github():
    assert "the-first-command-is-about-26-kn" in _anchors(ROOT / "docs" / "paper.md")


def test_the_readme_package_map_names_every_package_of_the_layout():
    rows = _table_rows((ROOT / "README.md").read_text(), "| where | what |")
    named = {name.rstrip("/") for cells in rows for name in SPAN.findall(cells[0])}
    units = [p.parent for p in sorted((ROOT / "hil").glob("*/__init__.py"))]
    units += [p for p in sorted((ROOT / "hil").glob("*.py")) if p.name != "__init__.py"]
    missing = []
    for unit in units:
        rel = unit.relative_to(ROOT)
        dotted = ".".join(rel.with_suffix("").parts)
        if not {str(rel), dotted} & named:
            missing.append(str(rel))
    assert not missing, "packages the README's map leaves out: " + ", ".join(missing)
    assert {"controller", "fmu"} <= named
