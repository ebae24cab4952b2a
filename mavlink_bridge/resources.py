"""Where the shipped configuration files live: ``configs/`` (airframes, controllers, estimators, models, ...).

The companion and the SITL plant both read ``configs/`` (the plant its airframes, the companion everything else), so
the one locator sits here, in the layer both may import. ``configs/`` stays at the top of the repository; the wheel
carries a copy as data files (``pyproject.toml`` ``[tool.setuptools.data-files]``), installed under
``<prefix>/share/mpc-companion/configs``. Lookup order, first hit wins:

1. a folder set with :func:`set_config_dir` (``companion --config-dir DIR``);
2. the environment variable ``MPC_COMPANION_CONFIG_DIR``;
3. the source checkout's ``configs/`` beside the packages (a clone, or an editable install);
4. the installed data files (``pip install .`` or a wheel, also ``--user`` installs).

An override replaces the whole folder: it must have the same layout (copy ``configs/`` and edit it). A folder that
does not exist, or a lookup that finds nothing, raises :class:`ConfigDirError` naming every place it looked.
"""

from __future__ import annotations

import os
import site
import sys
import sysconfig
import tomllib
from pathlib import Path
from typing import Any

from mavlink_bridge.errors import BridgeError

ENV_VAR = "MPC_COMPANION_CONFIG_DIR"
DATA_SUBDIR = Path("share") / "mpc-companion" / "configs"
KINDS = ("airframes", "controllers", "estimators", "missions", "models", "scenarios", "tuning")

_override: Path | None = None


class ConfigDirError(BridgeError, FileNotFoundError):
    """No configs folder was found, or an override names a folder that is not there."""


def set_config_dir(path: Path | str | None) -> None:
    """Use ``path`` as the configs folder from now on (``None`` goes back to the normal lookup)."""
    global _override
    if path is None:
        _override = None
        return
    folder = Path(path).expanduser().resolve()
    if not folder.is_dir():
        raise ConfigDirError(f"--config-dir {path}: no such folder")
    _override = folder


def _installed_candidates() -> list[Path]:
    """The data-file folders a wheel install may have used (the environment's prefix, then the user base)."""
    out = [Path(sysconfig.get_path("data")) / DATA_SUBDIR, Path(sys.prefix) / DATA_SUBDIR]
    user_base = site.getuserbase()
    if user_base:
        out.append(Path(user_base) / DATA_SUBDIR)
    return out


def candidates() -> list[tuple[str, Path]]:
    """Every place the lookup tries, in order, with the reason it is tried."""
    found: list[tuple[str, Path]] = []
    if _override is not None:
        found.append(("--config-dir", _override))
    env = os.environ.get(ENV_VAR)
    if env:
        found.append((f"${ENV_VAR}", Path(env).expanduser()))
    found.append(("source checkout", Path(__file__).resolve().parents[1] / "configs"))
    found.extend(("installed data files", p) for p in _installed_candidates())
    return found


def configs_dir() -> Path:
    """The configs folder (see the module docstring for the lookup order)."""
    for reason, path in candidates():
        if reason.startswith(("--", "$")):
            if not path.is_dir():
                raise ConfigDirError(f"{reason} = {path}: no such folder")
            return path
        if any((path / kind).is_dir() for kind in KINDS):
            return path
    tried = "; ".join(f"{reason}: {path}" for reason, path in candidates())
    raise ConfigDirError(f"no configs folder found (tried {tried}); set {ENV_VAR} or pass --config-dir")


def read_toml(path: Path | str, error: type[Exception], what: str = "config") -> dict[str, Any]:
    """One configuration file as a dict; every failure is ``error`` naming the file.

    A missing file says ``<path>: <what> file not found``; an unreadable or malformed one
    ``<path>: not valid TOML: <why>``. The companion and the plant read their files through this, each with its
    own error type (``AirframeError``, ``ScenarioError``, ...).
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError as exc:
        raise error(f"{p}: {what} file not found") from exc
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise error(f"{p}: not valid TOML: {exc}") from exc


def config_folder(kind: str) -> Path:
    """``configs_dir() / kind`` for one of :data:`KINDS` (a typo in ``kind`` is a ValueError, not a missing file)."""
    if kind not in KINDS:
        raise ValueError(f"unknown config kind {kind!r}; known: {', '.join(KINDS)}")
    return configs_dir() / kind


__all__ = [
    "ENV_VAR",
    "KINDS",
    "ConfigDirError",
    "candidates",
    "config_folder",
    "configs_dir",
    "read_toml",
    "set_config_dir",
]
