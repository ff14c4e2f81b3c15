"""Load an object named 'package.module:Name' or 'file.py:Name' (file relative to base_dir)."""
from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError, CosimError, did_you_mean


def load_object(spec: str, base_dir: Path, where: str) -> Any:
    """The object `spec` names; ConfigError (prefixed with `where`) if it cannot be imported or is missing."""
    module_name, colon, name = spec.partition(":")
    if not colon or not module_name or not name:
        raise ConfigError(f"{where}: class {spec!r} must read 'package.module:ClassName'")
    try:
        if module_name.endswith(".py"):
            file = Path(module_name)
            file = file if file.is_absolute() else Path(base_dir) / file
            module_spec = importlib.util.spec_from_file_location(file.stem, file)
            if module_spec is None or not file.exists():
                raise ConfigError(f"{where}: module file {str(file)!r} not found")
            module = importlib.util.module_from_spec(module_spec)
            sys.modules.setdefault(file.stem, module)
            module_spec.loader.exec_module(module)  # type: ignore[union-attr]
        else:
            module = importlib.import_module(module_name)
    except CosimError:
        raise
    except ModuleNotFoundError as exc:
        raise ConfigError(f"{where}: cannot import module {module_name!r} ({exc})") from None
    except Exception as exc:
        raise ConfigError(f"{where}: importing {module_name!r} failed: {type(exc).__name__}: {exc}") from None
    obj = getattr(module, name, None)
    if obj is None:
        names = [n for n in dir(module) if not n.startswith("_") and isinstance(getattr(module, n), type)]
        raise ConfigError(f"{where}: module {module_name!r} has no class {name!r}{did_you_mean(name, names)}")
    return obj
