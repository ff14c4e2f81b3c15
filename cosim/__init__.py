"""cosim: a fixed-step FMI co-simulation engine for FMUs and Python components.

    from cosim import load_scenario, run_scenario
    df = run_scenario(load_scenario("scenarios/paper_smc_2hz.toml"))   # csv=True also writes [output] csv

or build a system in code with System, FMUComponent and PythonComponent subclasses.

The names below are loaded on first use (PEP 562), so `import cosim.core.errors` loads no numpy.
"""
from importlib import import_module

_NAMES = {
    "Capabilities": "cosim.core.component",
    "Component": "cosim.core.component",
    "PythonComponent": "cosim.core.python_component",
    "ComponentError": "cosim.core.errors",
    "ConfigError": "cosim.core.errors",
    "CosimError": "cosim.core.errors",
    "DataSource": "cosim.core.data_source",
    "System": "cosim.core.system",
    "Experiment": "cosim.core.experiment",
    "Event": "cosim.master.manipulators",
    "Execution": "cosim.master.execution",
    "ExecutionOptions": "cosim.master.execution_options",
    "run_scenario": "cosim.master.simulation",
    "simulate": "cosim.master.simulation",
    "Simulation": "cosim.master.simulation",
    "Observer": "cosim.master.observers",
    "RunView": "cosim.master.observers",
    "Manipulator": "cosim.master.manipulators",
    "FMUComponent": "cosim.fmi.cosimulation",
    "load": "cosim.formats.load",
    "load_scenario": "cosim.formats.load",
}

__all__ = sorted(_NAMES)


def __getattr__(name: str):
    module = _NAMES.get(name)
    if module is None:
        raise AttributeError(f"module 'cosim' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
