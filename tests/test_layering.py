"""Import layering, checked on the source (ast), not by importing anything.

* ``companion`` and ``plant_sitl`` both import ``mavlink_bridge`` and never each other;
  ``mavlink_bridge`` imports neither.
* Each outside library is imported in exactly one module of the project.

Extend the two tables below when a package or a library is added. Imports are found in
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
    "matplotlib": frozenset({"companion/plots.py", "companion/controllers/fractional/stability_plots.py"}),
    "deap": frozenset({"companion/controllers/fractional/ga.py"}),
}


@dataclass(frozen=True)
class Import:
    module: str  # path from the repo root, e.g. "plant_sitl/commander.py"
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


def test_the_scan_sees_the_project(imports: list[Import]) -> None:
    modules = project_modules()
    assert "mavlink_bridge/mavlink.py" in modules and "plant_sitl/commander.py" in modules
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
