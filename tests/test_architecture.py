"""The layout of hil/: imports only go downwards, each package imports what its docstring says,
the master's side never reaches the simulated slave's, the law imports nothing of the bench,
reading results loads no bus or FMU library, modules, functions and classes stay small.

Every import is checked, also the ones inside functions (the CLI and the nodes import lazily),
relative imports resolved against their package, and ``importlib``/``__import__`` with a string
target. Each rule is a function of a tree's root, so a test can plant a violation in a copy of
the tree and see that rule catch it (the ``test_planted_*`` tests below): a rule that cannot fail
is no rule.
"""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Unit (a subpackage of hil, or a top-level module) -> the units it may import, bottom up.
BOTTOM = {"errors": set(), "paths": set(), "cycle": set()}
ALLOWED = {
    **BOTTOM,
    "plant": {"errors", "paths"},
    "config": {"errors", "plant"},
    "bus": {"errors", "paths", "cycle", "config"},
    "rundir": {"errors", "config"},
    "canopen": {"errors", "paths", "config", "bus"},
    "drive": {"errors", "cycle", "plant", "config", "bus", "canopen", "rundir"},
    "control": {"errors", "cycle", "config", "bus", "canopen", "rundir"},
    "recording": {"errors", "paths", "rundir"},
    "report": {"errors", "rundir"},
    "runs": {"errors", "paths", "cycle", "plant", "config", "bus", "canopen", "rundir", "drive",
             "control", "recording"},
}
ALLOWED["sweep"] = ALLOWED["runs"] | {"runs"}
ALLOWED["bench"] = set(ALLOWED) - {"bench"}
ALLOWED["cli"] = set(ALLOWED) - {"cli"}
# Where a unit may use only some modules of a unit below it.
ONLY = {("config", "plant"): {"hil.plant.disturbance"},
        ("drive", "rundir"): {"hil.rundir.schema"},
        ("control", "rundir"): {"hil.rundir.schema"}}
# Two sides of the wire: a master's module never imports the simulated slave's.
SIDES = {"hil.control": ("hil.drive", "hil.plant", "hil.canopen.slave"),
         "hil.canopen.master": ("hil.canopen.slave", "hil.drive", "hil.plant")}
# Where a module may import a module by a computed name: the CLI's lazy command modules.
DYNAMIC_IMPORTS = ("hil.cli",)
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60
MAX_CLASS_ATTRIBUTES = 20


@dataclass(frozen=True)
class Import:
    line: int
    target: str        # the module imported (absolute)
    names: tuple       # the names taken from it (``from target import names``)
    dynamic: bool = False   # importlib.import_module / __import__


def modules(root: Path, top: str = "hil") -> list[Path]:
    return sorted((root / top).rglob("*.py"))


def module_name(root: Path, path: Path) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def unit_of(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if parts[0] == "hil" and len(parts) > 1 else None


def _absolute(me: str, is_package: bool, level: int, module: str | None) -> str:
    """The module a relative import names, as Python resolves it."""
    package = me.split(".") if is_package else me.split(".")[:-1]
    base = package[:len(package) - (level - 1)] if level > 1 else package
    return ".".join(base + ([module] if module else []))


def imports(root: Path, path: Path) -> Iterator[Import]:
    """Every import in the file, at any depth, with relative ones made absolute and
    ``importlib.import_module``/``__import__`` calls given as dynamic imports (their target
    when it is a string constant, else ``?``)."""
    me = module_name(root, path)
    is_package = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield Import(node.lineno, alias.name, ())
                if alias.name == "importlib" or alias.name.startswith("importlib."):
                    yield Import(node.lineno, "importlib", (), dynamic=True)
        elif isinstance(node, ast.ImportFrom):
            target = (_absolute(me, is_package, node.level, node.module) if node.level
                      else node.module or "")
            yield Import(node.lineno, target, tuple(a.name for a in node.names))
            if target == "importlib":
                yield Import(node.lineno, "importlib", (), dynamic=True)
        elif isinstance(node, ast.Call):
            func = node.func
            name = (func.id if isinstance(func, ast.Name) else
                    func.attr if isinstance(func, ast.Attribute) else "")
            if name in ("__import__", "import_module"):
                arg = node.args[0] if node.args else None
                target = (arg.value if isinstance(arg, ast.Constant) and isinstance(arg.value, str)
                          else "?")
                yield Import(node.lineno, target, (), dynamic=True)


def _expanded(imp: Import) -> list[str]:
    """The modules an import reaches: ``from hil import x`` reaches ``hil.x``."""
    if imp.target in ("hil", "hil.canopen", "hil.drive", "hil.control") and imp.names:
        return [f"{imp.target}.{n}" for n in imp.names]
    return [imp.target]


# --- the rules: each gives the violations it finds in the tree at root ---------------------

def upward_imports(root: Path) -> list[str]:
    """hil's units import only the units below them (``ALLOWED``, ``ONLY``)."""
    wrong = []
    for path in modules(root):
        me = unit_of(module_name(root, path))
        where = path.relative_to(root)
        for imp in imports(root, path):
            for full in _expanded(imp):
                if not full.startswith("hil"):
                    continue
                if me is None:  # hil/__init__.py: the docstring only
                    wrong.append(f"{where}:{imp.line}: hil/__init__.py imports {full}")
                    continue
                unit = unit_of(full)
                if unit is None or unit == me:
                    continue
                ok = unit in ALLOWED[me] and full.startswith(
                    tuple(ONLY.get((me, unit), {f"hil.{unit}"})))
                if not ok:
                    wrong.append(f"{where}:{imp.line}: {me} imports {full}")
    return wrong


def side_crossings(root: Path) -> list[str]:
    """The master's side (``SIDES``) never imports the slave's."""
    wrong = []
    for path in modules(root):
        me = module_name(root, path)
        for side, forbidden in SIDES.items():
            if me != side and not me.startswith(side + "."):
                continue
            for imp in imports(root, path):
                for full in _expanded(imp):
                    if full.startswith(forbidden):
                        wrong.append(f"{path.relative_to(root)}:{imp.line}: {me} (a master's "
                                     f"side) imports {full}")
    return wrong


def dynamic_imports(root: Path) -> list[str]:
    """``importlib`` and ``__import__`` only in the CLI, where their targets are checked."""
    wrong = []
    for path in [*modules(root), *modules(root, "controller")]:
        me = module_name(root, path)
        if me.startswith(DYNAMIC_IMPORTS):
            continue
        wrong += [f"{path.relative_to(root)}:{imp.line}: {me} imports {imp.target} by name"
                  for imp in imports(root, path) if imp.dynamic]
    return wrong


def law_imports_of_hil(root: Path) -> list[str]:
    """``controller/`` (the law) imports nothing of ``hil``, absolute, relative or by name."""
    wrong = []
    for path in modules(root, "controller"):
        for imp in imports(root, path):
            if imp.target == "hil" or imp.target.startswith("hil.") or imp.target == "?":
                wrong.append(f"{path.relative_to(root)}:{imp.line}: the law imports "
                             f"{imp.target}")
    return wrong


def missing_or_private(root: Path) -> list[str]:
    """Every hil module imported exists, and no private name crosses a module."""
    names = {module_name(root, p) for p in modules(root)}
    bad = []
    for path in modules(root):
        me = module_name(root, path)
        for imp in imports(root, path):
            if not imp.target.startswith("hil") or imp.dynamic and imp.target == "?":
                continue
            where = f"{path.relative_to(root)}:{imp.line}"
            package_names = [f for f in _expanded(imp) if f != imp.target]
            if imp.target not in names:
                bad.append(f"{where}: no module {imp.target}")
            for full in package_names:
                if full not in names and not _defined_in(root, imp.target, full.rsplit(".")[-1]):
                    bad.append(f"{where}: no module {full}")
            for n in imp.names:
                if n.startswith("_") and imp.target != me:
                    bad.append(f"{where}: imports the private {imp.target}.{n}")
    return bad


def _defined_in(root: Path, package: str, name: str) -> bool:
    init = root.joinpath(*package.split("."), "__init__.py")
    return init.is_file() and re.search(rf"\b{name}\b", init.read_text()) is not None


def long_modules(root: Path) -> list[str]:
    return [f"{p.relative_to(root)} ({n} lines)"
            for p in [*modules(root), *modules(root, "controller")]
            if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES]


def _says_why(doc: str | None, what: str) -> bool:
    return bool(doc) and re.search(rf"\b{what}\b", doc, re.IGNORECASE) is not None


def long_functions(root: Path) -> list[str]:
    """No function over 60 lines unless its docstring says why (``Long because ...``)."""
    out = []
    for path in [*modules(root), *modules(root, "controller")]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES and not _says_why(ast.get_docstring(node),
                                                            "long because"):
                    out.append(f"{path.relative_to(root)}:{node.lineno}: {node.name} ({n} lines)")
    return out


def _attributes(cls: ast.ClassDef) -> set[str]:
    """The instance attributes a class sets (``self.x = ...`` in its methods) and the fields
    it declares in its body (dataclasses)."""
    names = {t.target.id for t in cls.body
             if isinstance(t, ast.AnnAssign) and isinstance(t.target, ast.Name)}
    for node in ast.walk(cls):
        targets = (node.targets if isinstance(node, ast.Assign) else
                   [node.target] if isinstance(node, (ast.AnnAssign, ast.AugAssign)) else [])
        for t in targets:
            for e in ast.walk(t):
                if (isinstance(e, ast.Attribute) and isinstance(e.value, ast.Name)
                        and e.value.id == "self"):
                    names.add(e.attr)
    return names


def big_classes(root: Path) -> list[str]:
    """No class with over 20 attributes unless its docstring says why (``Many attributes
    because ...``): a report of counters may; a node holding its state in flags may not."""
    out = []
    for path in [*modules(root), *modules(root, "controller")]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                n = len(_attributes(node))
                if n > MAX_CLASS_ATTRIBUTES and not _says_why(ast.get_docstring(node),
                                                              "many attributes because"):
                    out.append(f"{path.relative_to(root)}:{node.lineno}: {node.name} "
                               f"({n} attributes)")
    return out


# --- the rules on this tree -----------------------------------------------------------------

def test_every_unit_is_in_the_rule():
    units = {unit_of(module_name(ROOT, p)) for p in modules(ROOT)} - {None}
    assert units == set(ALLOWED), "a new package needs its place in ALLOWED"


def test_imports_only_go_downwards():
    wrong = upward_imports(ROOT)
    assert not wrong, "imports that go up or sideways:\n" + "\n".join(wrong)


def test_the_master_side_never_imports_the_slave_side():
    wrong = side_crossings(ROOT)
    assert not wrong, "\n".join(wrong)


def test_no_import_by_name_outside_the_cli():
    wrong = dynamic_imports(ROOT)
    assert not wrong, "\n".join(wrong)


def test_the_law_imports_nothing_of_the_bench():
    wrong = law_imports_of_hil(ROOT)
    assert not wrong, "\n".join(wrong)


def test_every_imported_module_exists_and_no_private_name_crosses_a_module():
    bad = missing_or_private(ROOT)
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("package", sorted(set(ALLOWED) - set(BOTTOM) - {"cli"}))
def test_each_package_says_what_it_may_import(package):
    doc = ast.get_docstring(ast.parse((ROOT / "hil" / package / "__init__.py").read_text()))
    assert doc and "May import" in doc, f"hil/{package}/__init__.py: no 'May import' line"
    said = doc[doc.index("May import"):]
    said = said.split("Never")[0]  # what follows "Never" is what it must not import
    if "everything but" in said:  # bench
        return
    units = {u for u in re.findall(r"hil\.(\w+)", said)}
    assert units == ALLOWED[package], (package, sorted(units), sorted(ALLOWED[package]))


def test_reading_results_loads_neither_fmpy_nor_python_can():
    readers = [module_name(ROOT, p) for p in modules(ROOT)
               if unit_of(module_name(ROOT, p)) in ("rundir", "recording", "report")]
    code = ("import sys\n" + "".join(f"import {m}\n" for m in readers) +
            "print(','.join(m for m in ('fmpy', 'can', 'cantools') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True)
    assert out.stdout.strip() == "", f"loaded by {readers}: {out.stdout}"


def test_no_module_over_400_lines():
    big = long_modules(ROOT)
    assert not big, big


def test_no_function_over_60_lines():
    out = long_functions(ROOT)
    assert not out, "\n".join(out)


def test_no_class_over_20_attributes():
    out = big_classes(ROOT)
    assert not out, "\n".join(out)


def test_nothing_asks_a_law_what_it_is():
    # the law's adaptive parameters are its interface (adaptive_names, adaptive_values)
    hits = [f"{p.relative_to(ROOT)}:{i}" for p in modules(ROOT)
            for i, line in enumerate(p.read_text().splitlines(), 1)
            if re.search(r"hasattr\([^)]*law", line)]
    assert not hits, hits


def test_no_reference_outside_the_repository():
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    bad = []
    pattern = re.compile(r"\.\./shared|NOTES\.md|/work/|/home/\w|/Users/")
    for name in files:
        path = ROOT / name
        if path.suffix in (".png", ".fmu", ".rrd", ".blf", ".npz") or not path.is_file():
            continue
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        bad += [f"{name}:{i}: {m.group(0)}" for i, line in enumerate(text.splitlines(), 1)
                for m in [pattern.search(line)] if m and name != "tests/test_architecture.py"]
    assert not bad, "\n".join(bad)


# --- each rule catches a violation planted in a copy of the tree ----------------------------

@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    """A clean copy of hil/ and controller/ (the rules read nothing else)."""
    root = tmp_path_factory.mktemp("tree")
    for top in ("hil", "controller"):
        shutil.copytree(ROOT / top, root / top, ignore=shutil.ignore_patterns("__pycache__"))
    return root


@pytest.fixture
def planted(tree, tmp_path) -> Iterator:
    """plant(relative path, code): a copy of the clean tree with code appended to one file."""
    root = tmp_path / "planted"
    shutil.copytree(tree, root)

    def plant(rel: str, code: str) -> Path:
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text((path.read_text() if path.exists() else "") + "\n" + code + "\n")
        return root

    yield plant


def test_the_clean_copy_passes_every_rule(tree):
    for rule in (upward_imports, side_crossings, dynamic_imports, law_imports_of_hil,
                 missing_or_private):
        assert rule(tree) == [], rule.__name__


@pytest.mark.parametrize("rel, code", [
    ("hil/plant/fmu.py", "from ..drive import node"),                  # relative, upward
    ("hil/plant/fmu.py", "from .. import drive"),
    ("hil/canopen/od.py", "def f():\n    from ..runs import mil"),     # inside a function
    ("hil/bus/codec.py", "import hil.canopen.master"),                 # absolute, upward
])
def test_planted_upward_imports_are_caught(planted, rel, code):
    root = planted(rel, code)
    found = upward_imports(root)
    assert len(found) == 1 and found[0].startswith(rel), found


@pytest.mark.parametrize("rel, code", [
    ("hil/bus/codec.py", "import importlib\nimportlib.import_module('hil.runs.mil')"),
    ("hil/plant/fmu.py", "__import__('hil.drive.node')"),
    ("hil/config/loader.py", "from importlib import import_module"),
])
def test_planted_imports_by_name_are_caught(planted, rel, code):
    root = planted(rel, code)
    found = dynamic_imports(root)
    assert found and all(f.startswith(rel) for f in found), found


@pytest.mark.parametrize("code", ["import hil.errors", "from hil.bus import codec",
                                  "def f():\n    from hil import cycle",
                                  "import importlib\nimportlib.import_module('hil.cycle')"])
def test_planted_law_imports_of_hil_are_caught(planted, code):
    root = planted("controller/afsmc.py", code)
    assert law_imports_of_hil(root), code


@pytest.mark.parametrize("rel, code", [
    ("hil/control/node.py", "from hil.drive.servo import ServoDrive"),
    ("hil/control/link.py", "from ..drive import sync"),
    ("hil/control/supervisor.py", "from hil.plant.fmu import CranePlant"),
    ("hil/canopen/master.py", "from hil.canopen.slave import Slave"),
    ("hil/canopen/master.py", "from . import slave"),
])
def test_planted_side_crossings_are_caught(planted, rel, code):
    root = planted(rel, code)
    found = side_crossings(root)
    assert len(found) == 1 and found[0].startswith(rel), found


def test_planted_missing_module_and_private_name_are_caught(planted):
    planted("hil/bus/codec.py", "from hil.errors import _nothing")
    root = planted("hil/bus/load.py", "from hil.cycle import nowhere\nimport hil.nowhere")
    found = missing_or_private(root)
    assert any("private hil.errors._nothing" in f for f in found), found
    assert any("no module hil.nowhere" in f for f in found), found


def test_planted_size_violations_are_caught(planted):
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    planted("hil/bus/codec.py", f"def too_long():\n{body}\n    return x0")
    fields = "\n".join(f"        self.a{i} = {i}" for i in range(MAX_CLASS_ATTRIBUTES + 1))
    root = planted("hil/bus/load.py", f"class TooBig:\n    def __init__(self):\n{fields}")
    assert any("too_long" in f for f in long_functions(root))
    assert any("TooBig" in f for f in big_classes(root))
    root = planted("hil/bus/load.py", "\n" * MAX_MODULE_LINES)
    assert any("hil/bus/load.py" in f for f in long_modules(root))
