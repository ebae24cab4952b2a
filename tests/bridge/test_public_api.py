"""Every name in ``__all__`` exists: mavlink_bridge and each of its modules that defines one."""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import pytest

import mavlink_bridge

PACKAGE_DIR = Path(mavlink_bridge.__file__).parent


def modules_with_all() -> list[str]:
    """mavlink_bridge.* modules whose source assigns ``__all__`` (found without importing them)."""
    names = ["mavlink_bridge"]
    for info in pkgutil.iter_modules([str(PACKAGE_DIR)]):
        path = PACKAGE_DIR / f"{info.name}.py"
        if not path.exists():
            path = PACKAGE_DIR / info.name / "__init__.py"
        tree = ast.parse(path.read_text(encoding="utf-8"))
        if any(
            isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets)
            for node in tree.body
        ):
            names.append(f"mavlink_bridge.{info.name}")
    return names


MODULES = modules_with_all()


def test_the_core_modules_are_covered() -> None:
    for name in ("types", "frames", "url", "link", "codec", "px4_mode", "lockstep", "flight_log", "geo", "mavlink"):
        assert f"mavlink_bridge.{name}" in MODULES


@pytest.mark.parametrize("module_name", MODULES)
def test_every_name_in_all_exists(module_name: str) -> None:
    module = importlib.import_module(module_name)
    exported = module.__all__
    assert len(exported) == len(set(exported)), f"duplicates in {module_name}.__all__"
    missing = [name for name in exported if not hasattr(module, name)]
    assert not missing, f"{module_name}.__all__ names missing attributes: {missing}"


def test_package_exports_are_the_module_objects() -> None:
    # The package re-exports; it must hand out the same objects, not copies.
    from mavlink_bridge import link, types, url

    assert mavlink_bridge.MemoryLink is link.MemoryLink
    assert mavlink_bridge.AttitudeSetpoint is types.AttitudeSetpoint
    assert mavlink_bridge.parse_url is url.parse_url
