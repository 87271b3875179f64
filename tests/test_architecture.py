"""The layout of hil/: imports only go downwards, each package imports what its docstring says,
reading results loads no bus or FMU library, modules stay small.

Every import is checked, also the ones inside functions (the CLI and the nodes import lazily).
"""

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HIL = ROOT / "hil"

# Unit (a subpackage of hil, or a top-level module) -> the units it may import, bottom up.
BOTTOM = {"errors": set(), "paths": set(), "cycle": set()}
ALLOWED = {
    **BOTTOM,
    "plant": {"errors", "paths"},
    "config": {"errors", "plant"},
    "bus": {"errors", "paths", "cycle", "config"},
    "rundir": {"errors", "config"},
    "canopen": {"errors", "paths", "config", "bus"},
    "nodes": {"errors", "cycle", "plant", "config", "bus", "canopen", "rundir"},
    "recording": {"errors", "paths", "rundir"},
    "report": {"errors", "rundir"},
    "runs": {"errors", "paths", "cycle", "plant", "config", "bus", "canopen", "rundir", "nodes",
             "recording"},
}
ALLOWED["bench"] = set(ALLOWED) - {"bench"}
ALLOWED["cli"] = set(ALLOWED) - {"cli"}
# Where a unit may use only some modules of a unit below it.
ONLY = {("config", "plant"): {"hil.plant.disturbance"},
        ("nodes", "rundir"): {"hil.rundir.schema"}}


def modules() -> list[Path]:
    return sorted(HIL.rglob("*.py"))


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def unit_of(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if parts[0] == "hil" and len(parts) > 1 else None


def hil_imports(path: Path) -> list[tuple[int, str, list[str]]]:
    """(line, module, names) of every import of a hil module in the file, at any depth."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, []) for a in node.names if a.name.startswith("hil")]
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("hil"):
            assert node.level == 0, f"{path}:{node.lineno}: relative import"
            out.append((node.lineno, node.module, [a.name for a in node.names]))
    return out


def test_every_unit_is_in_the_rule():
    units = {unit_of(module_name(p)) for p in modules()} - {None}
    assert units == set(ALLOWED), "a new package needs its place in ALLOWED"


def test_imports_only_go_downwards():
    wrong = []
    for path in modules():
        me = unit_of(module_name(path))
        if me is None:  # hil/__init__.py: the docstring only
            assert not hil_imports(path)
            continue
        for line, target, names in hil_imports(path):
            if target == "hil":  # `from hil import x`: the unit is the name imported
                units = [(n, f"hil.{n}") for n in names]
            else:
                units = [(unit_of(target), target)]
            for unit, full in units:
                if unit == me:
                    continue
                ok = unit in ALLOWED[me] and full.startswith(
                    tuple(ONLY.get((me, unit), {f"hil.{unit}"})))
                if not ok:
                    wrong.append(f"{path.relative_to(ROOT)}:{line}: {me} imports {full}")
    assert not wrong, "imports that go up or sideways:\n" + "\n".join(wrong)


def test_every_imported_module_exists_and_no_private_name_crosses_a_module():
    names = {module_name(p) for p in modules()}
    bad = []
    for path in modules():
        me = module_name(path)
        for line, target, imported in hil_imports(path):
            where = f"{path.relative_to(ROOT)}:{line}"
            if target not in names:
                bad.append(f"{where}: no module {target}")
            for n in imported:
                if target == "hil" and f"hil.{n}" not in names:
                    bad.append(f"{where}: no module hil.{n}")
                if n.startswith("_") and target != me:
                    bad.append(f"{where}: imports the private {target}.{n}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("package", sorted(set(ALLOWED) - set(BOTTOM) - {"cli"}))
def test_each_package_says_what_it_may_import(package):
    doc = ast.get_docstring(ast.parse((HIL / package / "__init__.py").read_text()))
    assert doc and "May import" in doc, f"hil/{package}/__init__.py: no 'May import' line"
    said = doc[doc.index("May import"):]
    if "everything but" in said:  # bench
        return
    units = {u for u in re.findall(r"hil\.(\w+)", said)}
    assert units == ALLOWED[package], (package, sorted(units), sorted(ALLOWED[package]))


def test_reading_results_loads_neither_fmpy_nor_python_can():
    readers = [module_name(p) for p in modules()
               if unit_of(module_name(p)) in ("rundir", "recording", "report")]
    code = ("import sys\n" + "".join(f"import {m}\n" for m in readers) +
            "print(','.join(m for m in ('fmpy', 'can', 'cantools') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True)
    assert out.stdout.strip() == "", f"loaded by {readers}: {out.stdout}"


def test_no_module_over_400_lines():
    big = [f"{p.relative_to(ROOT)} ({n} lines)"
           for p in [*modules(), *sorted((ROOT / "controller").glob("*.py"))]
           if (n := len(p.read_text().splitlines())) > 400]
    assert not big, big


def test_nothing_asks_a_law_what_it_is():
    # the law's adaptive parameters are its interface (adaptive_names, adaptive_values)
    hits = [f"{p.relative_to(ROOT)}:{i}" for p in modules()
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
