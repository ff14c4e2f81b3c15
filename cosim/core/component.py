"""The component contract the master drives (PythonComponent, the base class of components written in
Python, is in python_component.py).

A component is an FMI co-simulation slave in shape: it declares variables, goes through the lifecycle
instantiate -> setup -> enter_initialization -> exit_initialization -> do_step* -> terminate -> free,
and moves values through batched readers and writers prepared once before the run. The master never
asks whether a component is an FMU or Python code: everything it calls is declared on Component.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from cosim.core.errors import ComponentError, ConfigError, CosimError, did_you_mean
from cosim.core.variables import Variable

if TYPE_CHECKING:                       # numpy stays out of the engine's import until a component needs it
    from cosim.core.native import NativeStep

Buffer = Any            # a mutable sequence of values: list for Python components, typed ctypes array for FMUs
Fetch = Callable[[], None]
Flush = Callable[[], None]

STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")   # FMI status names, by value


class _StepArg:
    """A placeholder in FastCall.args for a value known only at the step: its time t or the component's step H."""

    __slots__ = ("name",)

    def __init__(self, name: str) -> None:
        self.name = name

    def __repr__(self) -> str:
        return self.name


T = _StepArg("t")
H = _StepArg("H")


@dataclass(frozen=True, slots=True)
class FastCall:
    """A C function the compiled step may call directly. It returns an FMI status: 0 OK, 1 Warning,
    > 1 fails via Component.status_error(name, status). `args` are passed as given, except T and H.
    `flags` (ctypes values: bools, or one word covering several) are tested after the call; if any is set,
    `on_flag(t, H)` runs (FMI 3.0 terminateSimulation / earlyReturn). `keep` holds the C buffers whose addresses `args` pass as plain
    integers (the cheapest argument ctypes converts), so they live as long as the call."""

    func: Callable[..., int]
    args: tuple[Any, ...]
    name: str
    flags: tuple[Any, ...] = ()
    on_flag: Callable[[float, float], None] | None = None
    keep: tuple[Any, ...] = ()


class FastFunction:
    """A Python callable with the FastCall that does the same thing: the master's steps make the FastCall and judge
    the status it returns with the component's status_error."""

    __slots__ = ("call", "fast")

    def __init__(self, call: Callable[..., None], fast: FastCall) -> None:
        self.call = call
        self.fast = fast

    def __call__(self, *args: Any) -> Any:
        return self.call(*args)


@dataclass(frozen=True, slots=True)
class Capabilities:
    """What a component can do: the FMI capability flags, as one value that every wrapper (renaming,
    isolation, model exchange) passes through unchanged."""

    can_get_set_state: bool = False            # canGetAndSetFMUstate
    can_interpolate_inputs: bool = False       # canInterpolateInputs (FMI 2.0 co-simulation)
    max_output_derivative_order: int = 0       # maxOutputDerivativeOrder
    can_handle_variable_step: bool = True      # canHandleVariableCommunicationStepSize
    fixed_internal_step: float | None = None   # fixedInternalStepSize (FMI 3.0), s: information, not a constraint
    might_return_early: bool = False           # mightReturnEarlyFromDoStep (FMI 3.0)


class EarlyReturns:
    """Where an FMU of the system returned early in the current piece of a step (inf: none yet), shared by the
    master and the FMUs it steps in event mode: their intermediate-update callbacks ask the FMUs stepped after it
    to return there too (cosim.fmi.event_mode, cosim.master.events)."""

    time = math.inf


class Component(ABC):
    """What the master needs from any component (FMU or Python).

    Call order: instantiate -> setup(start, stop) -> [set parameters and start values] ->
    enter_initialization -> exit_initialization -> (reader, writer, stepper prepared once) -> do_step* ->
    terminate -> free. get/set may come at any point after instantiate; free also after a failure.
    Abstract: name, variables, do_step, get, set, reader, writer. Everything else has a default here.

    Fast paths: reader, writer and stepper may return a FastFunction (a Python callable with the C call
    that does the same, see FastCall), which the compiled step calls directly.

    Parameters
    ----------
    A subclass sets, before the master uses it:
    name: the component's name in the system (`name.variable` in connections and CSV columns).
    capabilities: what it can do (Capabilities: state save/restore, input interpolation, ...); default none.
    model_description: fmpy's ModelDescription for an FMU, else None.
    """

    name: str
    capabilities: Capabilities = Capabilities()
    model_description: Any = None      # the FMU wrappers hold fmpy's ModelDescription here
    interface = ""                     # an FMU's: "co-simulation", "model-exchange" or "scheduled-execution"
    has_event_mode = False             # FMI 3.0 co-simulation with hasEventMode (cosim.fmi.event_mode)
    event_mode = False                 # runs in event mode: its step ends at its events (cosim.master.events)
    early_return = False               # ... and may return early there
    early_returns: EarlyReturns | None = None   # the master's, shared by the FMUs it steps in pieces
    # output-clock ticks a scheduled-execution FMU hands to FMUs in event mode, (t, destination, input clock),
    # until the master takes them (cosim.master.events); None: it hands on none
    fired: list[tuple[float, Any, str]] | None = None
    # Variants of a Python component ("package.module:Class"): a plain class names its compiled twin, the twin its
    # plain class; two classes that name each other are twins (a subclass inherits a name that is not its own).
    # Scenarios choose one by `compiled` (cosim.formats.variants).
    compiled_variant: ClassVar[str | None] = None
    plain_variant: ClassVar[str | None] = None

    def use_event_mode(self, early_return: bool) -> None:
        """Run in FMI 3.0 event mode (before instantiate); only an FMU with hasEventMode can."""
        raise ConfigError(f"component {self.name!r}: event_mode = true needs an FMI 3.0 co-simulation FMU with "
                          "hasEventMode, loaded in process (not through map or isolate = true)")

    @property
    def can_get_set_state(self) -> bool:
        return self.capabilities.can_get_set_state

    @property
    def can_interpolate_inputs(self) -> bool:
        return self.capabilities.can_interpolate_inputs

    @property
    def max_output_derivative_order(self) -> int:
        return self.capabilities.max_output_derivative_order

    @property
    def fixed_internal_step(self) -> float | None:
        return self.capabilities.fixed_internal_step

    @property
    @abstractmethod
    def variables(self) -> dict[str, Variable]:
        """All variables by name, in declaration order."""

    # lifecycle -----------------------------------------------------------------------------------
    def instantiate(self) -> None:
        """Acquire resources (load the binary, allocate the instance)."""

    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        """Tell the component the experiment's time span."""

    def enter_initialization(self) -> None:
        """Start the initialisation mode; start values are set before this call."""

    def exit_initialization(self) -> None:
        """Finish initialisation: derived quantities and initial outputs are valid after this call."""

    @abstractmethod
    def do_step(self, t: float, h: float) -> None:
        """Advance from `t` to `t + h`; raise ComponentError on failure."""

    def stepper(self) -> Callable[[float, float], None]:
        """The fastest callable equivalent to do_step, fetched once before the run."""
        return self.do_step

    def terminate(self) -> None:
        """End the simulation; outputs stay readable."""

    def free(self) -> None:
        """Release every resource; safe to call more than once and after a failure."""

    # values: slow path for setup and events ---------------------------------------------------------
    @abstractmethod
    def get(self, names: Sequence[str]) -> list:
        """Current values of the named variables."""

    @abstractmethod
    def set(self, values: Mapping[str, Any]) -> None:
        """Set the named variables (start values, parameters, inputs)."""

    # values: fast path for the stepping loop --------------------------------------------------------
    @abstractmethod
    def reader(self, names: Sequence[str]) -> tuple[Buffer, Fetch]:
        """A buffer and a function that refreshes it with the current values of `names` (all of one type)."""

    @abstractmethod
    def writer(self, names: Sequence[str]) -> tuple[Buffer, Flush]:
        """A buffer and a function that pushes its contents into the inputs `names` (all of one type)."""

    def set_input_derivatives(self, names: Sequence[str], derivatives: Sequence[float]) -> None:
        """First time derivatives of real inputs, valid for the next step (FMI `canInterpolateInputs`)."""
        raise ComponentError(f"component {self.name!r} cannot interpolate inputs")

    def derivative_writer(self, names: Sequence[str]) -> tuple[Buffer, Flush]:
        """Fast-path counterpart of set_input_derivatives."""
        buf = [0.0] * len(names)
        return buf, lambda: self.set_input_derivatives(names, buf)

    # reuse --------------------------------------------------------------------------------------
    @property
    def can_reset(self) -> bool:
        """Whether reset() can bring the instance back to its state right after instantiate (fmi2Reset,
        fmi3Reset), so that a sweep reuses it for the next run instead of instantiating it again."""
        return False

    def reset(self) -> None:
        """Return to the state right after instantiate; afterwards the lifecycle goes on from setup."""
        raise ComponentError(f"component {self.name!r} cannot reset")

    # state --------------------------------------------------------------------------------------
    def get_state(self) -> Any:
        raise ComponentError(f"component {self.name!r} cannot save its state (canGetAndSetFMUstate is false)")

    def set_state(self, state: Any) -> None:
        raise ComponentError(f"component {self.name!r} cannot restore a state (canGetAndSetFMUstate is false)")

    def free_state(self, state: Any) -> None:
        """Release a state taken by get_state that is no longer needed (FMI free state); default: nothing."""

    # native stepping ------------------------------------------------------------------------------
    def native_step(self) -> NativeStep | None:
        """The component's step as a C function over its own arrays (cosim.core.native.NativeStep), which a
        native stepping kernel calls directly instead of do_step; None (the default) when it has none.

        Called by the engine after exit_initialization, once per run. A component that returns one keeps its
        Python contract working on the same arrays (its do_step calls the same C function), so the Python step
        and the kernel give identical numbers and get_state/set_state roll both back."""
        return None

    # errors and notes -----------------------------------------------------------------------------
    def status_error(self, function: str, status: int) -> CosimError:
        """The error for a fast call that returned `status` > 1 (Discard, Error, Fatal)."""
        label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
        return ComponentError(f"component {self.name!r}: {function} returned {label}", component=self.name)

    def warnings_note(self) -> str | None:
        """A note for the user after the run (such as how many warnings the component logged), or None."""
        return None

    @property
    def integration_note(self) -> str | None:
        """How the component integrates its own equations, for the run's notes (model exchange), or None."""
        return None

    def limit_tolerance(self, tolerance: float) -> bool:
        """Step control at `tolerance`: tighten the component's own integrator below it, so the controller's
        estimate sees the coupling error; whether the component has one (model exchange). Default: none."""
        return False

    def record_events(self, names: Sequence[str] | None) -> None:
        """[output] events: keep the values of `names` just before and just after each event the component handles
        inside its step (model exchange), for take_event_rows; None: no more. Default: it handles none."""

    def take_event_rows(self) -> list[list]:
        """The [t, before, after] of the events since the last call, oldest first (after None: the component ended
        the run at that event). Default: none."""
        return []

    def log_tail(self) -> str:
        """The last lines the component logged, for an error message ("" if none)."""
        return ""

    def inner_names(self) -> Mapping[str, str]:
        """Each variable's name inside the component (an FMU renamed by a map differs from its scenario name)."""
        return {n: n for n in self.variables}

    def input_files(self) -> list:
        """The files the component reads besides its class's module (paths, relative ones to the scenario file):
        part of a sweep's cache fingerprint, so a changed table reruns the cases. An FMU: its .fmu file."""
        return []

    # helpers ------------------------------------------------------------------------------------
    def variable(self, name: str) -> Variable:
        """The variable `name`, or a ConfigError with a did-you-mean."""
        try:
            return self.variables[name]
        except KeyError:
            raise ConfigError(f"component {self.name!r} has no variable {name!r}"
                              f"{did_you_mean(name, self.variables)}") from None

    def outputs(self) -> list[str]:
        return [v.name for v in self.variables.values() if v.causality == "output"]

    def inputs(self) -> list[str]:
        return [v.name for v in self.variables.values() if v.causality == "input"]

