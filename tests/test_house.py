"""The house rules of the code (docs/architecture.md), read from the source with `ast`:
module sizes, private names, who imports pybullet and fcl, who opens run-folder files.
Each rule is a function returning its violations; a planted package shows each one bites."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 500
RUN_FILES = ("cell.yaml", "trajectory.npz", "metrics.json", "export.json", "verify.json", "report.html")
LIBRARY_ROOMS = {"pybullet": "seamgen.sim", "fcl": "seamgen.collision"}
BASE = {"errors", "units", "files"}  # every room may use these
# who may import whom (docs/architecture.md): a directed acyclic graph, lower rooms first
ROOMS = {
    "errors": set(), "units": set(), "files": set(), "gates": set(), "geometry": set(), "bead": set(),
    "cell": {"geometry"},
    "robots": {"cell", "geometry"},
    "collision": {"cell", "robots"},
    "sim": {"collision", "robots"},
    "motion": {"geometry"},
    "place": {"collision", "geometry", "robots"},
    "workcell": {"cell", "collision", "geometry", "place", "robots"},
    "runfolder": {"motion", "workcell"},
    "plan": {"cell", "collision", "gates", "geometry", "motion"},
    "rl": {"collision", "geometry", "motion", "plan", "sim"},
    "check": {"bead", "collision", "gates", "geometry", "motion"},
    "program": {"bead", "geometry", "motion"},
    "verify": {"bead", "check", "collision", "gates", "geometry", "motion", "program", "robots"},
    "report": {"bead", "check", "collision", "motion", "runfolder"},
    "cluster": set(),
    "regress": {"check", "cluster", "program", "rl", "runfolder", "verify", "workcell"},
    "tune": {"cell", "cluster", "plan", "rl"},
    "tasks": {"cell", "collision", "geometry", "place", "plan", "runfolder", "workcell"},
    "pretrain": {"plan", "rl", "tasks", "workcell"},
    "cli": {"cell", "check", "place", "plan", "pretrain", "program", "regress", "report", "rl", "robots", "runfolder",
            "tasks", "tune", "verify", "workcell"},
}


def modules(root: Path) -> list[Path]:
    return sorted((root / "seamgen").rglob("*.py"))


def module_name(path: Path, root: Path) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def parse(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), str(path))


def oversized(root: Path) -> list[str]:
    """Modules over MAX_LINES lines whose docstring gives no reason (a line 'Size: ...')."""
    out = []
    for p in modules(root):
        n = len(p.read_text(encoding="utf-8").splitlines())
        if n > MAX_LINES and "Size:" not in (ast.get_docstring(parse(p)) or ""):
            out.append(f"{p.relative_to(root)} ({n} lines)")
    return out


def private_imports(root: Path) -> list[str]:
    """`from seamgen.x import _name` in any module other than seamgen.x itself."""
    out = []
    for p in modules(root):
        me = module_name(p, root)
        for n in ast.walk(parse(p)):
            if isinstance(n, ast.ImportFrom) and (n.module or "").startswith("seamgen") and n.module != me:
                out += [f"{p.relative_to(root)}:{n.lineno}: {n.module}.{a.name}" for a in n.names
                        if a.name.startswith("_") and not a.name.startswith("__")]
    return out


def library_outside_its_room(root: Path, library: str) -> list[str]:
    room = LIBRARY_ROOMS[library]
    out = []
    for p in modules(root):
        if module_name(p, root).startswith(room):
            continue
        for n in ast.walk(parse(p)):
            names = [a.name for a in n.names] if isinstance(n, ast.Import) else \
                [n.module or ""] if isinstance(n, ast.ImportFrom) else []
            if any(m.split(".")[0] == library for m in names):
                out.append(f"{p.relative_to(root)}:{n.lineno}")
    return out


def run_files_named(root: Path) -> list[str]:
    """Strings that are a run-folder file's name (or end in /name) outside seamgen/runfolder.py;
    messages that merely mention a file are longer strings and pass."""
    out = []
    for p in modules(root):
        if module_name(p, root) == "seamgen.runfolder":
            continue
        for n in ast.walk(parse(p)):
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and \
                    any(n.value == f or n.value.endswith("/" + f) for f in RUN_FILES):
                out.append(f"{p.relative_to(root)}:{n.lineno}: {n.value!r}")
    return out


def room_of(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def room_imports(root: Path) -> list[str]:
    """Imports of one room by another that ROOMS does not allow (imports under
    `if TYPE_CHECKING:` are types only and do not count)."""
    out = []
    for p in modules(root):
        me = room_of(module_name(p, root))
        tree = parse(p)
        typing_only = {id(m) for n in ast.walk(tree) if isinstance(n, ast.If)
                       and getattr(n.test, "id", "") == "TYPE_CHECKING" for m in ast.walk(n)}
        for n in ast.walk(tree):
            if id(n) in typing_only or not isinstance(n, ast.ImportFrom) or not (n.module or "").startswith("seamgen."):
                continue
            other = room_of(n.module)
            if other != me and other not in BASE and other not in ROOMS.get(me, set()):
                out.append(f"{p.relative_to(root)}:{n.lineno}: {me} -> {other}")
    return out


def test_the_room_graph_has_no_cycle():
    seen, done = set(), set()

    def visit(r, path):
        assert r not in seen or r in done, f"cycle: {' -> '.join(path + [r])}"
        if r in done:
            return
        seen.add(r)
        for o in ROOMS[r]:
            visit(o, path + [r])
        done.add(r)

    for r in ROOMS:
        visit(r, [])


def test_each_room_imports_only_the_rooms_below_it():
    assert room_imports(ROOT) == []
    rooms = {room_of(module_name(p, ROOT)) for p in modules(ROOT)} - {"seamgen"}
    assert rooms <= set(ROOMS), f"rooms missing from ROOMS: {sorted(rooms - set(ROOMS))}"


def test_the_walk_sees_the_package():
    names = {module_name(p, ROOT) for p in modules(ROOT)}
    assert {"seamgen.runfolder", "seamgen.check", "seamgen.verify", "seamgen.sim.bullet"} <= names


def test_no_module_is_over_the_size_limit_without_a_reason():
    assert oversized(ROOT) == []


def test_no_private_name_is_imported_from_another_module():
    assert private_imports(ROOT) == []


@pytest.mark.parametrize("library", sorted(LIBRARY_ROOMS))
def test_a_library_is_imported_by_its_one_room_only(library):
    """pybullet only in seamgen/sim/, python-fcl only in seamgen/collision/."""
    assert library_outside_its_room(ROOT, library) == []


def test_run_folder_files_are_named_only_in_the_run_folder_module():
    assert run_files_named(ROOT) == []


def test_each_rule_catches_a_planted_breach(tmp_path):
    pkg = tmp_path / "seamgen" / "check"
    pkg.mkdir(parents=True)
    (pkg / "planted.py").write_text(
        '"""A module that breaks every rule."""\n'
        "import fcl\n"
        "from pybullet import connect\n"
        "from seamgen.sim.bullet import _quat\n"
        "from seamgen.report import data\n"
        'P = run / "metrics.json"\n'
        'Q = "a message about metrics.json is fine"\n'
        + "x = 1\n" * MAX_LINES)
    (pkg / "fine.py").write_text('"""Long for a reason.\n\nSize: one table."""\n' + "x = 1\n" * MAX_LINES)
    assert oversized(tmp_path) == [f"seamgen/check/planted.py ({MAX_LINES + 7} lines)"]
    assert private_imports(tmp_path) == ["seamgen/check/planted.py:4: seamgen.sim.bullet._quat"]
    assert library_outside_its_room(tmp_path, "fcl") == ["seamgen/check/planted.py:2"]
    assert library_outside_its_room(tmp_path, "pybullet") == ["seamgen/check/planted.py:3"]
    assert run_files_named(tmp_path) == ["seamgen/check/planted.py:6: 'metrics.json'"]
    assert room_imports(tmp_path) == ["seamgen/check/planted.py:4: check -> sim",
                                      "seamgen/check/planted.py:5: check -> report"]
