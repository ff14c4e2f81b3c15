"""TOML files: read with errors that name the file, --set values, dotted-key flattening."""
from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError, nearby_files
from cosim.core.files import special_file


def read_toml(path: Path, what: str = "file") -> dict:
    """Parse a TOML file; syntax errors name the file, line and column."""
    kind = special_file(path)
    if kind:
        raise ConfigError(f"{str(path)!r} is {kind}, not a regular file; give a TOML {what}")
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"{what} not found: {str(path)!r}{nearby_files(path, ('.toml',))}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: TOML syntax error: {exc}") from None
    except IsADirectoryError:
        raise ConfigError(f"{str(path)!r} is a folder, not a TOML file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(_not_text(path, exc)) from None


def _not_text(path: Path, exc: UnicodeDecodeError) -> str:
    """What a file that is not UTF-8 text is: a zip archive (an FMU, an SSP package), binary data, or text in
    another encoding (the line and byte that are not UTF-8)."""
    data = exc.object
    if data[:4] == b"PK\x03\x04":
        return (f"{path}: is a zip archive (an FMU or an SSP package?), not a TOML file; an FMU runs alone as "
                "`cosim run model.fmu`, a package as `cosim run system.ssp`: give it its .fmu or .ssp name")
    if b"\x00" in data[:8192]:
        return f"{path}: is a binary file, not a TOML text file"
    line = data.count(b"\n", 0, exc.start) + 1
    return (f"{path}: line {line}: byte 0x{data[exc.start]:02x} is not UTF-8; TOML files must be UTF-8 text "
            "(this one is probably Latin-1 or Windows-1252): save it as UTF-8")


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
