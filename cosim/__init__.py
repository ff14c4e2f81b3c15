"""cosim: a fixed-step FMI co-simulation engine for FMUs and Python components.

    from cosim import load_scenario, run_scenario
    df = run_scenario(load_scenario("scenarios/paper_smc_2hz.toml"))

or build a system in code with System, FMUComponent and PythonComponent subclasses.
"""
from .algorithm import Experiment
from .component import Component, PythonComponent
from .data_source import DataSource
from .errors import ComponentError, ConfigError, CosimError
from .execution import Execution, run_scenario
from .fmu_component import FMUComponent
from .manipulators import Event
from .scenario import load_scenario
from .system import System

__all__ = ["Component", "ComponentError", "ConfigError", "CosimError", "DataSource", "Event", "Execution", "Experiment",
           "FMUComponent", "PythonComponent", "System", "load_scenario", "run_scenario"]
