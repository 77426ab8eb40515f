"""Options for a whole repository, set once: `.gltf-framecull.toml` or `pyproject.toml`.

The keys are the flags' names without the dashes in front: `max-error-rel = 0.001`,
`keys = "per-channel"`. `.gltf-framecull.toml` holds them at its top level, `pyproject.toml`
in a `[tool.gltf-framecull]` table. The file is looked for in the common folder of the given
paths (the current folder when there are none) and then in each folder above it, up to the
root of the git repository (the folder holding `.git`) or of the file system. In each
folder `.gltf-framecull.toml` comes before `pyproject.toml`; a `pyproject.toml` without the
table is passed over. Flags on the command line override the file; a mode given there
(`--keep`, `--ta`/`--td`, `--max-error`, `--max-error-rel`) replaces the file's mode
(options.layered).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..options import SPECS, OptionsError, Role, check, parse_text

FILE_NAME = ".gltf-framecull.toml"
PYPROJECT = "pyproject.toml"
TABLE = "gltf-framecull"
CONFIG_OPTIONS = tuple(name for name, spec in SPECS.items() if spec.role is not Role.RUN)


class ConfigError(Exception):
    """A bad configuration file: the message names the file and the problem in one line."""


@dataclass(frozen=True)
class Config:
    """The configuration found: its file (None: none) and its table, keys as written."""

    path: Path | None = None
    table: dict[str, Any] = field(default_factory=dict)


def _read(path: Path) -> dict[str, Any]:
    import tomllib  # 3.6 ms to import: only where a configuration file is found

    try:
        with path.open("rb") as handle:
            return tomllib.load(handle)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML ({exc})") from exc
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read file ({exc.strerror or exc})") from exc


def _table(path: Path) -> dict[str, Any] | None:
    """The options of one candidate file, or None when a pyproject.toml has no table."""
    document = _read(path)
    if path.name == FILE_NAME:
        return document
    table = document.get("tool", {}).get(TABLE) if isinstance(document.get("tool"), dict) else None
    if table is not None and not isinstance(table, dict):
        raise ConfigError(f"{path}: [tool.{TABLE}] is not a table")
    return table


def find_config(start: Path) -> Config:
    """The configuration that applies in folder `start` (see the module docstring)."""
    start = start.resolve()
    for folder in (start, *start.parents):
        for name in (FILE_NAME, PYPROJECT):
            candidate = folder / name
            if candidate.is_file():
                table = _table(candidate)
                if table is not None:
                    return Config(candidate, table)
        if (folder / ".git").exists():
            break
    return Config()


def config_for(paths: Sequence[Path]) -> Config:
    """The configuration for a run over `paths` (files or folders): that of their common
    folder, or of the current folder when there are no paths."""
    if not paths:
        return find_config(Path.cwd())
    folders = [str(_folder_of(p)) for p in paths]
    return find_config(Path(os.path.commonpath(folders)))


def _folder_of(path: Path) -> Path:
    """The folder a path given on the command line is in (itself for a folder), resolved;
    as given when it cannot be resolved (a symlink loop: reading it then says so)."""
    try:
        resolved = path.resolve()
        return resolved if resolved.is_dir() else resolved.parent
    except (OSError, RuntimeError):
        return path.absolute().parent


def _value(name: str, key: str, value: Any, path: Path | None) -> Any:
    """The config value of one option, converted and checked as the flag's text would be."""
    if isinstance(value, dict | list):
        raise ConfigError(f"{path}: {key} must be a single value")
    text = str(value).lower() if isinstance(value, bool) else str(value)
    try:
        return check(name, parse_text(name, text), spell=lambda _: key)
    except OptionsError as exc:
        raise ConfigError(f"{path}: {key} = {value!r}: {exc.problem}") from exc
    except ValueError as exc:
        raise ConfigError(f"{path}: {key} = {value!r}: not a number") from exc


def option_values(config: Config) -> dict[str, Any]:
    """The config's values by option name (`max_error_rel`). Every option that shapes the
    output, and `preset`, is a key; run options (force, report) are not. Raises ConfigError
    for an unknown key or a bad value."""
    values = {}
    for key, value in config.table.items():
        name = key.replace("-", "_")
        if name not in CONFIG_OPTIONS or "_" in key:
            known = ", ".join(sorted(n.replace("_", "-") for n in CONFIG_OPTIONS))
            raise ConfigError(f"{config.path}: unknown key {key!r} (known: {known})")
        values[name] = _value(name, key, value, config.path)
    return values
