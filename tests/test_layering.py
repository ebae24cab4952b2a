"""Import layering, checked on the source (ast), not by importing anything.

* ``companion`` and ``plant_sitl`` both import ``mavlink_bridge`` and never each other;
  ``mavlink_bridge`` imports neither.
* No import cycles between first-party modules (every import counts, also those inside functions or under
  ``TYPE_CHECKING``: a cycle hidden in a function is still two modules that need each other).
* Inside ``companion`` the subpackages form layers (:data:`COMPANION_LAYERS`): a module imports only its own layer
  and the layers below. So controllers never import the flight runtime or the experiments, and estimators never
  import controllers.
* Each outside library is imported in exactly one module of the project (:data:`LIBRARY_OWNERS`, matplotlib
  included); the numerical base (:data:`SHARED_LIBRARIES`) may be imported anywhere, and any other outside
  import must be given an owner here before it lands.

Extend the tables below when a package, a layer or a library is added. Imports are found in
``import x``, ``from x import y`` (relative ones resolved), and constant-string
``importlib.import_module("x")`` / ``__import__("x")`` calls, anywhere in a module.
"""

from __future__ import annotations

import ast
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("companion", "plant_sitl", "mavlink_bridge")

# package -> packages it must never import
FORBIDDEN_PACKAGES: dict[str, tuple[str, ...]] = {
    "companion": ("plant_sitl",),
    "plant_sitl": ("companion",),
    "mavlink_bridge": ("companion", "plant_sitl"),
}

# library (a dotted prefix) -> the only modules (paths from the repo root) allowed to import it
LIBRARY_OWNERS: dict[str, frozenset[str]] = {
    "pymavlink": frozenset({"mavlink_bridge/mavlink.py"}),
    "osqp": frozenset({"companion/controllers/qp_solvers.py"}),
    "daqp": frozenset({"companion/controllers/qp_solvers.py"}),
    "piqp": frozenset({"companion/controllers/qp_solvers.py"}),
    "filterpy": frozenset({"companion/estimators/kalman.py"}),
    "zenoh": frozenset({"mavlink_bridge/zenoh_bridge.py"}),
    "mcap": frozenset({"mavlink_bridge/flight_log.py"}),
    "scipy.spatial.transform": frozenset({"mavlink_bridge/frames.py"}),
    "matplotlib": frozenset({"companion/reports/plots.py"}),
    "deap": frozenset({"companion/controllers/fractional/ga.py"}),
    "rotorpy": frozenset({"plant_sitl/bench_plant.py"}),  # the plant benchmark's yardstick only
    "distributed": frozenset({"companion/experiments/dask_campaign.py"}),  # campaigns on a Dask cluster
}

# outside libraries every module may import (the numerical base of the whole stack)
SHARED_LIBRARIES = ("numpy", "scipy")

# companion's layers, lowest first: a module may import its own layer and those below it, never one above.
# A key is a subpackage or a root module of companion (without ".py").
COMPANION_LAYERS: tuple[tuple[str, ...], ...] = (
    ("physics", "config_schema"),
    ("estimators",),
    ("references",),
    ("controllers",),
    # seed 004's fault-tolerant family (Qball-X4 model, alpha MHE, FT-MPC, flatness planner): it solves its QPs
    # through controllers.qp_solvers, so it sits above controllers.
    ("ftc",),
    ("controller_configs",),
    ("runtime",),
    ("reports",),
    ("identification", "experiments"),
    ("commands_fly",),
    ("benches",),
    ("demo",),
    ("cli", "__main__", "__init__"),
)

# the rules the layers imply, spelled out (issue 11): importer -> what it must never import
COMPANION_FORBIDDEN: dict[str, tuple[str, ...]] = {
    "controllers": ("runtime", "experiments", "benches", "identification", "reports", "cli"),
    "estimators": ("controllers", "runtime", "experiments"),
    "references": ("controllers", "runtime", "experiments"),
    "runtime": ("experiments", "benches", "identification", "cli"),
}


@dataclass(frozen=True)
class Import:
    module: str  # path from the repo root, e.g. "plant_sitl/onboard/commander.py"
    line: int
    name: str  # fully qualified imported name, e.g. "scipy.spatial.transform.Rotation"

    def __str__(self) -> str:
        return f"{self.module}:{self.line} imports {self.name}"


def _package_of(path: str) -> str:
    """Dotted package that contains the module at path (for relative imports; also right for __init__)."""
    return ".".join(path.removesuffix(".py").split("/")[:-1])


def imports_in_source(source: str, path: str) -> list[Import]:
    """Every module name a source file imports (plus `module.name` for `from module import name`)."""
    found: list[Import] = []
    for node in ast.walk(ast.parse(source, filename=path)):
        if isinstance(node, ast.Import):
            found.extend(Import(path, node.lineno, alias.name) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                package = _package_of(path).split(".")
                anchor = package[: len(package) - (node.level - 1)] if node.level > 1 else package
                base = ".".join([*anchor, base] if base else anchor)
            found.append(Import(path, node.lineno, base))
            found.extend(Import(path, node.lineno, f"{base}.{alias.name}") for alias in node.names if alias.name != "*")
        elif isinstance(node, ast.Call):
            func = node.func
            called = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else ""
            if called in ("import_module", "__import__") and node.args:
                arg = node.args[0]
                if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                    found.append(Import(path, node.lineno, arg.value))
    return found


def _matches(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def project_modules() -> list[str]:
    return sorted(
        str(p.relative_to(ROOT)).replace("\\", "/")
        for package in PACKAGES
        if (ROOT / package).is_dir()
        for p in (ROOT / package).rglob("*.py")
        if ".venv" not in p.parts and "build" not in p.parts
    )


def all_imports() -> list[Import]:
    out: list[Import] = []
    for module in project_modules():
        out.extend(imports_in_source((ROOT / module).read_text(encoding="utf-8"), module))
    return out


@pytest.fixture(scope="module")
def imports() -> list[Import]:
    return all_imports()


def module_of(path: str) -> str:
    """Dotted module name of a first-party file ("companion/runtime/__init__.py" -> "companion.runtime")."""
    return path.removesuffix(".py").removesuffix("/__init__").replace("/", ".")


def import_graph(found: list[Import], modules: list[str]) -> dict[str, set[str]]:
    """First-party module -> the first-party modules it imports (``from a import b`` is a.b if b is a module)."""
    known = {module_of(m) for m in modules}
    graph: dict[str, set[str]] = {m: set() for m in known}
    for imp in found:
        source = module_of(imp.module)
        name = imp.name
        while name and name not in known:
            name = name.rpartition(".")[0]  # a.b.Name -> a.b
        if name and name != source:
            graph[source].add(name)
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected component with more than one module (Tarjan), each as a sorted list."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    counter = 0

    def visit(v: str) -> None:
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(cycles)


def companion_part(module: str) -> str | None:
    """The companion subpackage or root module a dotted name belongs to (None outside companion)."""
    parts = module.split(".")
    if parts[0] != "companion":
        return None
    return parts[1] if len(parts) > 1 else "__init__"


def _layer_index() -> dict[str, int]:
    return {part: i for i, layer in enumerate(COMPANION_LAYERS) for part in layer}


@pytest.mark.parametrize(
    "package",
    ["companion", "mavlink_bridge", "plant_sitl"],
)
def test_there_are_no_import_cycles(package: str, imports: list[Import]) -> None:
    cycles = [c for c in find_cycles(import_graph(imports, project_modules())) if c[0].split(".")[0] == package]
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_no_cycle_spans_two_packages(imports: list[Import]) -> None:
    cycles = find_cycles(import_graph(imports, project_modules()))
    assert not [c for c in cycles if len({m.split(".")[0] for m in c}) > 1]


def test_every_companion_part_has_a_layer() -> None:
    parts = {companion_part(module_of(m)) for m in project_modules() if m.startswith("companion/")}
    missing = sorted(p for p in parts if p not in _layer_index())
    assert not missing, f"add these companion parts to COMPANION_LAYERS: {missing}"


def test_companion_imports_only_its_own_layer_and_below(imports: list[Import]) -> None:
    layer = _layer_index()
    graph = import_graph(imports, project_modules())
    bad = []
    for source, targets in graph.items():
        src = companion_part(source)
        if src is None:
            continue
        for target in targets:
            dst = companion_part(target)
            if dst is not None and dst != src and layer.get(dst, -1) > layer.get(src, -1):
                bad.append(f"{source} ({src}) imports {target} ({dst}), a higher layer")
    assert not bad, "\n".join(sorted(bad))


@pytest.mark.parametrize("part", sorted(COMPANION_FORBIDDEN))
def test_companion_forbidden_imports(part: str, imports: list[Import]) -> None:
    graph = import_graph(imports, project_modules())
    bad = sorted(
        f"{source} imports {target}"
        for source, targets in graph.items()
        if companion_part(source) == part
        for target in targets
        if companion_part(target) in COMPANION_FORBIDDEN[part]
    )
    assert not bad, "\n".join(bad)


def test_every_outside_library_has_an_owner(imports: list[Import]) -> None:
    first_party = set(PACKAGES)
    owned = {prefix.split(".")[0] for prefix in LIBRARY_OWNERS}
    bad = sorted(
        str(i)
        for i in imports
        if (top := i.name.split(".")[0])
        and top not in first_party
        and top not in sys.stdlib_module_names
        and top not in SHARED_LIBRARIES
        and top not in owned
        and top != "__future__"
    )
    assert not bad, "outside libraries without an owner in LIBRARY_OWNERS:\n" + "\n".join(bad)


def test_the_scan_sees_the_project(imports: list[Import]) -> None:
    modules = project_modules()
    assert "mavlink_bridge/mavlink.py" in modules and "plant_sitl/onboard/commander.py" in modules
    assert any(i.module == "mavlink_bridge/mavlink.py" and _matches(i.name, "pymavlink") for i in imports)
    assert any(i.module == "mavlink_bridge/frames.py" and _matches(i.name, "scipy.spatial.transform") for i in imports)


@pytest.mark.parametrize("package", sorted(FORBIDDEN_PACKAGES))
def test_packages_do_not_import_each_other(package: str, imports: list[Import]) -> None:
    forbidden = FORBIDDEN_PACKAGES[package]
    bad = [i for i in imports if i.module.startswith(package + "/") and any(_matches(i.name, f) for f in forbidden)]
    assert not bad, "\n".join(map(str, bad))


@pytest.mark.parametrize("library", sorted(LIBRARY_OWNERS))
def test_each_library_is_imported_by_its_one_module(library: str, imports: list[Import]) -> None:
    owners = LIBRARY_OWNERS[library]
    bad = sorted({str(i) for i in imports if _matches(i.name, library) and i.module not in owners})
    assert not bad, f"{library} may only be imported by {sorted(owners)}:\n" + "\n".join(bad)


# The scanner itself ------------------------------------------------------------------------------


def test_scanner_finds_every_import_form() -> None:
    source = """
import pymavlink.mavutil
from pymavlink import mavutil
from scipy.spatial.transform import Rotation
from scipy import linalg
from . import sibling
from ..other import thing
from .sub.mod import name
import importlib
mod = importlib.import_module("zenoh")
def late():
    import osqp
    return __import__("filterpy.kalman")
"""
    names = {i.name for i in imports_in_source(source, "plant_sitl/pkg/mod.py")}
    for expected in (
        "pymavlink.mavutil",
        "pymavlink.mavutil",
        "scipy.spatial.transform.Rotation",
        "scipy.linalg",
        "plant_sitl.pkg.sibling",
        "plant_sitl.other.thing",
        "plant_sitl.pkg.sub.mod.name",
        "zenoh",
        "osqp",
        "filterpy.kalman",
    ):
        assert expected in names, expected
    assert not _matches("scipy.linalg", "scipy.spatial.transform")
    assert not _matches("mavlink_bridge.zenoh_bridge", "zenoh")
    assert _matches("zenoh.session", "zenoh")


def test_scanner_resolves_relative_imports_in_packages() -> None:
    names = {i.name for i in imports_in_source("from .commander import Commander\n", "plant_sitl/__init__.py")}
    assert "plant_sitl.commander.Commander" in names
    names = {i.name for i in imports_in_source("from ..plant_sitl import x\n", "companion/controllers/mpc.py")}
    assert "companion.plant_sitl.x" in names  # not plant_sitl itself: relative stays inside companion


def test_violations_are_reported(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "companion").mkdir()
    (tmp_path / "companion" / "bad.py").write_text("from plant_sitl.commander import Commander\nimport pymavlink\n")
    (tmp_path / "mavlink_bridge").mkdir()
    (tmp_path / "mavlink_bridge" / "mavlink.py").write_text("from pymavlink.dialects.v20 import common\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    found = all_imports()
    with pytest.raises(AssertionError, match=r"companion/bad\.py:1 imports plant_sitl"):
        test_packages_do_not_import_each_other("companion", found)
    with pytest.raises(AssertionError, match=r"companion/bad\.py:2 imports pymavlink"):
        test_each_library_is_imported_by_its_one_module("pymavlink", found)
    test_packages_do_not_import_each_other("mavlink_bridge", found)


def test_cycles_are_found() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert find_cycles(graph) == [["a", "b", "c"]]
    assert find_cycles({"a": {"b"}, "b": set()}) == []


def test_the_graph_resolves_names_to_modules(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    files = {
        "companion/__init__.py": "",
        "companion/a.py": "from companion.b import thing\n",
        "companion/b.py": "def f():\n    from companion import a\n",
        "companion/pkg/__init__.py": "from companion.pkg.leaf import x\n",
        "companion/pkg/leaf.py": "import numpy\n",
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    graph = import_graph(all_imports(), project_modules())
    assert graph["companion.a"] == {"companion.b"}
    assert "companion.a" in graph["companion.b"]  # an import inside a function counts
    assert graph["companion.pkg"] == {"companion.pkg.leaf"}
    assert find_cycles(graph) == [["companion.a", "companion.b"]]


def test_a_layer_violation_is_reported(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "companion" / "controllers").mkdir(parents=True)
    (tmp_path / "companion" / "runtime").mkdir()
    (tmp_path / "companion" / "runtime" / "flight.py").write_text("")
    (tmp_path / "companion" / "controllers" / "mpc.py").write_text("from companion.runtime.flight import Flight\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    found = all_imports()
    with pytest.raises(AssertionError, match=r"companion\.controllers\.mpc \(controllers\) imports companion\.runtime"):
        test_companion_imports_only_its_own_layer_and_below(found)
    with pytest.raises(AssertionError, match=r"companion\.controllers\.mpc imports companion\.runtime\.flight"):
        test_companion_forbidden_imports("controllers", found)
