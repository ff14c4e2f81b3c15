"""`--set component.variable=value` overrides: parsed once, applied to a scenario's components in one place.

Both scenario readers (TOML and SSP) call `apply_overrides`; the CLI calls `parse_set`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from cosim.core.errors import ConfigError, did_you_mean
from cosim.core.system import parse_signal
from cosim.core.tomlfile import parse_value


@dataclass(frozen=True)
class SetOption:
    """One --set COMP.VAR=TEXT: the value parsed from TEXT, kept with the option for messages."""

    option: str     # "controller.c=4000", as given
    text: str       # "4000"
    value: Any      # 4000


def apply_overrides(components: dict[str, Any], overrides: dict[str, Any] | None) -> None:
    """Put 'component.variable' -> value (a SetOption from the command line, or a plain value) into the
    components' parameters; the values are checked against their variables when the components are built."""
    for key, value in (overrides or {}).items():
        option = value if isinstance(value, SetOption) else None
        try:
            comp, var = parse_signal(key, components=components)    # 'sub.gain.k' for a flattened SSP system
        except ConfigError:
            raise ConfigError(_malformed_set(option.option if option else key)) from None
        if comp not in components:
            raise ConfigError(f"--set {option.option if option else key}: unknown component {comp!r}"
                              f"{did_you_mean(comp, components)}")
        components[comp].parameters[var] = option.value if option else value
        if option:
            components[comp].set_options[var] = option


def _malformed_set(pair: str, form: str = "component.variable=value") -> str:
    return f"--set {pair}: malformed; it must read {form} (e.g. --set controller.c=4000)"


def parse_set(pairs: list[str] | None, form: str = "component.variable=value") -> dict[str, SetOption]:
    """--set options (repeatable) by key; TEXT is TOML (1e-3, true, "text"), a bare word is a string."""
    result = {}
    for pair in pairs or []:
        key, eq, text = pair.partition("=")
        key, text = key.strip(), text.strip()
        if not eq or not key or ("." in form and not all(key.partition(".")[::2])):
            raise ConfigError(_malformed_set(pair, form))
        result[key] = SetOption(f"{key}={text}", text, parse_value(text))
    return result
