"""FMU models and the builder that turns a model folder (model.toml + model.c) into an FMI 2.0/3.0 FMU.

The builder's names are loaded on first use (PEP 562), so that `fmus.plugin` (which every `cosim` call loads to
register `cosim build-fmus`) does not load the builder."""
from importlib import import_module

__all__ = ["build_all", "build_dir", "build_fmu", "builtin_fmu", "builtin_models"]


def __getattr__(name: str):
    if name not in __all__:
        raise AttributeError(f"module 'fmus' has no attribute {name!r}")
    value = getattr(import_module("fmus.build"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
