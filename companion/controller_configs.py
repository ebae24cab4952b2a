"""Controller configuration files: ``configs/controllers/<name>.toml`` merged with overrides.

The configs folder is found by :func:`mavlink_bridge.resources.configs_dir` (package data files of the wheel,
the checkout, or the ``--config-dir`` / ``MPC_COMPANION_CONFIG_DIR`` override).

A file holds one table whose ``controller`` key names the registry entry
(:data:`companion.controllers.CONTROLLERS`); missions and the CLI override single keys. An
unknown name or a malformed file raises ControllerConfigError naming the file.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from companion.config_schema import merge_tables
from companion.controllers.base import ControllerConfigError
from mavlink_bridge.resources import configs_dir  # the one locator, shared with plant_sitl (re-exported)


def controller_config(name_or_path: str, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Load a controller config by registry name (or TOML path) and apply overrides."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = configs_dir() / "controllers" / f"{name_or_path}.toml"
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError as exc:
        known = sorted(p.stem for p in (configs_dir() / "controllers").glob("*.toml"))
        raise ControllerConfigError(f"no controller config {path} (known: {', '.join(known)})") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ControllerConfigError(f"{path}: not valid TOML: {exc}") from exc
    data.setdefault("controller", path.stem)
    return merge_tables(data, dict(overrides or {}))


__all__ = ["configs_dir", "controller_config"]
