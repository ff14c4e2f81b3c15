"""TOML files: read with errors that name the file, --set values, dotted-key flattening."""
from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError


def read_toml(path: Path, what: str = "file") -> dict:
    """Parse a TOML file; syntax errors name the file, line and column."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"{what} not found: {str(path)!r}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: TOML syntax error: {exc}") from None
    except IsADirectoryError:
        raise ConfigError(f"{str(path)!r} is a folder, not a TOML file") from None


def flatten_dotted(values: dict, leaf: Any = None, prefix: str = "") -> dict[str, Any]:
    """{'a': {'b': 1}} -> {'a.b': 1}: unquoted dotted keys in TOML become nested tables.
    `leaf(table) -> bool`, if given, keeps a table for which it is true as one value."""
    out: dict[str, Any] = {}
    for k, v in values.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not (leaf is not None and leaf(v)):
            out.update(flatten_dotted(v, leaf, key + "."))
        else:
            out[key] = v
    return out


def parse_value(text: str) -> Any:
    """A --set value: TOML syntax (1e-3, true, "text"), bare words as strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
