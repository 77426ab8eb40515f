"""Options for a whole repository, set once: `.gltf-framecull.toml` or `pyproject.toml`.

The keys are the flags' names without the dashes in front: `max-error-rel = 0.001`,
`keys = "per-channel"`. `.gltf-framecull.toml` holds them at its top level, `pyproject.toml`
in a `[tool.gltf-framecull]` table. The file is looked for in the common folder of the given
paths (the current folder when there are none) and then in each folder above it, up to the
root of the git repository (the folder holding `.git`) or of the file system. In each
folder `.gltf-framecull.toml` comes before `pyproject.toml`; a `pyproject.toml` without the
table is passed over. Flags on the command line override the file; a mode given there
(`--keep`, `--ta`/`--td`, `--max-error`, `--max-error-rel`) replaces the file's mode.
"""

from __future__ import annotations

import argparse
import os
import tomllib
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..gltf.record import BOUNDED_OPTIONS, MODE_OPTIONS

FILE_NAME = ".gltf-framecull.toml"
PYPROJECT = "pyproject.toml"
TABLE = "gltf-framecull"


class ConfigError(Exception):
    """A bad configuration file: the message names the file and the problem in one line."""


@dataclass(frozen=True)
class Config:
    """The configuration found: its file (None: none) and its table, keys as written."""

    path: Path | None = None
    table: dict[str, Any] = field(default_factory=dict)


def _read(path: Path) -> dict[str, Any]:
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
    folders = [str(p.resolve() if p.is_dir() else p.resolve().parent) for p in paths]
    return find_config(Path(os.path.commonpath(folders)))


def _value(action: argparse.Action, key: str, value: Any, path: Path) -> Any:
    """The config value of one flag, converted and checked as the flag's own text would be."""
    if action.nargs == 0:  # a switch such as --force
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: {key} must be true or false")
        return value if action.const is True else not value
    if isinstance(value, dict | list):
        raise ConfigError(f"{path}: {key} must be a single value")
    text = str(value).lower() if isinstance(value, bool) else str(value)
    try:
        converted = action.type(text) if callable(action.type) else text
    except (argparse.ArgumentTypeError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: {key} = {value!r}: {exc or 'bad value'}") from exc
    if action.choices is not None and converted not in action.choices:
        choices = ", ".join(map(str, action.choices))
        raise ConfigError(f"{path}: {key} = {value!r}: give one of {choices}")
    return converted


def option_values(
    config: Config, parser: argparse.ArgumentParser, names: Collection[str]
) -> dict[str, Any]:
    """The config's values by option name (`max_error_rel`), checked against the parser's
    flags for the options `names`. Raises ConfigError for an unknown key or a bad value."""
    actions = {
        a.dest: a
        for a in parser._actions
        if a.dest in names and f"--{a.dest.replace('_', '-')}" in a.option_strings
    }
    values = {}
    for key, value in config.table.items():
        name = key.replace("-", "_")
        if name not in actions or "_" in key:
            known = ", ".join(sorted(n.replace("_", "-") for n in actions))
            raise ConfigError(f"{config.path}: unknown key {key!r} (known: {known})")
        values[name] = _value(actions[name], key, value, config.path)
    return values


def with_config(
    values: dict[str, Any], parser: argparse.ArgumentParser, argv: Sequence[str] | None
) -> argparse.Namespace:
    """Parse `argv` again with the config's `values` as defaults: flags override them, and
    a mode on the command line replaces the config's mode (and its `keys`, when the mode
    given has no bound)."""
    given = parser.parse_intermixed_args(argv)
    cli_modes = [n for n in MODE_OPTIONS if getattr(given, n, None) is not None]
    if cli_modes:
        values = {n: v for n, v in values.items() if n not in MODE_OPTIONS}
        if not set(cli_modes) & set(BOUNDED_OPTIONS):
            values.pop("keys", None)
    return parser.parse_intermixed_args(argv, namespace=argparse.Namespace(**values))
