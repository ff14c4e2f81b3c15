"""The wrapper contract: a class that presents another component or an FMU (the renaming map, the isolation proxy,
model exchange) forwards every public method and attribute of Component explicitly. A default of Component's
would otherwise stand in silently for the wrapped one's (__getattr__ never fires for a name Component defines):
a mapped FMU that ended the run failed as "fmi2DoStep returned Discard" on the compiled and native steps, and its
warnings and log were lost."""
from __future__ import annotations

import numpy as np
import pytest

from cosim.core.component import Capabilities, Component
from cosim.core.errors import ComponentError, SimulationTerminated
from cosim.core.experiment import Experiment
from cosim.core.native import NativeStep
from cosim.core.python_component import PythonComponent
from cosim.core.system import System
from cosim.fmi.cosimulation import FMUComponent
from cosim.fmi.isolation.proxy import IsolatedFMUComponent
from cosim.fmi.mapping import RenamedComponent
from cosim.fmi.model_exchange import MEComponent
from cosim.master.execution import Execution

# computed by Component from `variables` and `capabilities`, which every wrapper forwards itself: a wrapper keeps
# these defaults on purpose (the renamed component's `outputs` are its own, scenario-side names)
DERIVED = {"variable", "inputs", "outputs", "can_get_set_state", "can_interpolate_inputs",
           "max_output_derivative_order", "fixed_internal_step",
           "compiled_variant", "plain_variant"}   # what a Python class declares of itself (cosim.formats.variants)
PUBLIC = sorted(n for n in dir(Component) if not n.startswith("_"))


def _wrappers(build_test_fmu) -> dict[str, Component]:
    gain = build_test_fmu("gain", "2.0")
    return {"renamed": RenamedComponent(FMUComponent("g", gain), {"out": "y"}),
            "isolated": IsolatedFMUComponent("g", gain),
            "model-exchange": MEComponent("g", gain)}


def _provider(obj: Component, name: str) -> str:
    """The class whose code or value `obj.name` is: the instance itself for a value set in __init__."""
    if name in vars(obj):
        return "instance"
    return next(k.__name__ for k in type(obj).__mro__ if name in vars(k))


def test_component_public_names_are_known():
    """A new method on Component must be forwarded by every wrapper (or listed in DERIVED with its reason)."""
    assert DERIVED <= set(PUBLIC)
    assert {"status_error", "warnings_note", "log_tail", "model_description", "native_step", "stepper",
            "inner_names", "capabilities"} <= set(PUBLIC)


@pytest.mark.parametrize("kind", ["renamed", "isolated", "model-exchange"])
def test_every_wrapper_forwards_every_method_of_component(build_test_fmu, kind):
    wrapper = _wrappers(build_test_fmu)[kind]
    try:
        defaulted = [n for n in PUBLIC if n not in DERIVED and _provider(wrapper, n) == "Component"]
    finally:
        wrapper.free()
    assert defaulted == [], f"{type(wrapper).__name__} falls back to Component's {defaulted}"


class _Inner(PythonComponent):
    """A component whose notes, log, errors and native step are its own, to see them through the wrapper."""

    model_description = object()
    capabilities = Capabilities(can_get_set_state=True, max_output_derivative_order=1)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("u", "input", 0.0)
        self.declare("y", "output", 0.0)

    def do_step(self, t: float, h: float) -> None:
        self.y = self.u

    def status_error(self, function: str, status: int) -> ComponentError:
        return ComponentError(f"inner: {function} {status}")

    def warnings_note(self) -> str | None:
        return "inner logged 3 warnings"

    def log_tail(self) -> str:
        return "inner's last line"

    def native_step(self) -> NativeStep | None:
        z = np.zeros(1)
        return NativeStep(address=1, state=z, inputs=z, outputs=z, input_names=("u",), output_names=("y",),
                          error=str)


def test_renamed_component_gives_the_inner_component_s_own():
    inner = _Inner("c")
    renamed = RenamedComponent(inner, {"force": "y", "current": "u"})
    assert str(renamed.status_error("doStep", 3)) == "inner: doStep 3"
    assert renamed.warnings_note() == "inner logged 3 warnings"
    assert renamed.log_tail() == "inner's last line"
    assert renamed.model_description is inner.model_description
    assert renamed.capabilities == inner.capabilities and renamed.can_get_set_state
    ns = renamed.native_step()
    assert (ns.input_names, ns.output_names) == (("current",), ("force",))      # the scenario's names
    assert ns.address == 1 and ns.error is str


# a mapped FMU on the three steps ----------------------------------------------------------------------------------
WAYS = {"native": dict(native=True), "compiled": dict(native=False), "interpreted": dict(native=True, debug=True)}


def _run(make, tmp_path, way: str, stop: float = 0.5):
    csv = tmp_path / f"{way}.csv"
    flags = WAYS[way]
    execution = Execution(make(), Experiment(start=0.0, stop=stop, step=0.01, native=flags["native"]), csv=csv,
                          keep=False, debug=flags.get("debug", False))
    error = None
    try:
        execution.execute()
    except ComponentError as exc:
        error = str(exc)
    notes = [c.warnings_note() for c in execution.system.components]
    return csv.read_bytes(), error, execution.result.terminated, notes, execution.result.notes


def _three(make, tmp_path, **options):
    runs = {way: _run(make, tmp_path, way, **options) for way in WAYS}
    assert "native stepping: c in C" in runs["native"][4] or "native stepping: m in C" in runs["native"][4]
    for way in ("compiled", "interpreted"):
        assert runs[way][:4] == runs["native"][:4], way
    return runs["native"]


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_a_mapped_fmu_ends_the_run_on_every_step(build_test_fmu, tmp_path, version):
    """The stopper asks to end the run at 0.3 s (FMI 2.0: Discard and fmi2Terminated; 3.0: terminateSimulation)."""
    def make() -> System:
        system = System()
        system.add(RenamedComponent(FMUComponent("m", build_test_fmu("stopper", version),
                                                 parameters={"t_stop": 0.3}), {"t": "y"}))
        return system
    data, error, terminated, _, _ = _three(make, tmp_path)
    assert error is None
    assert terminated == ("m", pytest.approx(0.3))      # (component, time)
    rows = data.decode().splitlines()
    assert rows[0] == "time,m.t,m.steps" and float(rows[-1].split(",")[0]) == pytest.approx(0.3)


def _crasher(build_test_fmu, mode: int):
    def make() -> System:
        system = System()
        system.add(RenamedComponent(FMUComponent("c", build_test_fmu("crasher", "2.0"),
                                                 parameters={"mode": mode, "fail_time": 0.2}), {"out": "y"}))
        return system
    return make


def test_a_mapped_fmu_s_warnings_are_noted_on_every_step(build_test_fmu, tmp_path):
    _, error, _, notes, _ = _three(_crasher(build_test_fmu, 7), tmp_path)
    assert error is None
    assert notes == ["component 'c' logged 31 warnings; the last: [Warning] crasher: warning at t = 0.5"]


@pytest.mark.parametrize("mode, message", [(5, "fmi2DoStep returned Error; FMU log: [Error] crasher: error at t = 0.2"),
                                           (6, "fmi2DoStep returned Discard without asking to terminate")])
def test_a_mapped_fmu_s_failure_carries_its_log_on_every_step(build_test_fmu, tmp_path, mode, message):
    _, error, _, _, _ = _three(_crasher(build_test_fmu, mode), tmp_path)
    assert error is not None and message in error and "component 'c'" in error


def test_the_isolation_proxy_s_status_error_is_the_hosted_fmu_s(build_test_fmu):
    """After the stopper's fmi2DoStep returned Discard in the worker, the proxy's status_error is the FMU's own
    reading of it (a request to end the run at 0.03 s), not Component's generic "returned Discard"."""
    comp = IsolatedFMUComponent("m", build_test_fmu("stopper", "2.0"), parameters={"t_stop": 0.03})
    try:
        comp.instantiate()
        comp.setup(0.0, 1.0)
        comp.enter_initialization()
        comp.exit_initialization()
        comp.do_step(0.0, 0.01)
        comp.do_step(0.01, 0.01)
        with pytest.raises(SimulationTerminated):     # the worker's own step reads the request
            comp.do_step(0.02, 0.01)
        error = comp.status_error("fmi2DoStep", 2)
    finally:
        comp.free()
    assert isinstance(error, SimulationTerminated) and error.time == pytest.approx(0.03)
    assert str(error) == "component 'm' asked to end the simulation at t = 0.03 s"


def test_a_mapped_compiled_component_runs_in_the_kernel_under_the_scenario_s_names(build_test_fmu, tmp_path):
    """The renamed component's native step carries the scenario's names: the kernel runs it (not called back) and
    writes the bytes of the unmapped run."""
    from components.compiled.reference import SineReferenceCompiled

    def make(mapped: bool):
        def system() -> System:
            ref = SineReferenceCompiled("ref")
            s = System()
            s.add(RenamedComponent(ref, {"force": "F_d"}) if mapped else ref)
            s.add(FMUComponent("g", build_test_fmu("gain", "2.0"), parameters={"k": 2.0}))
            s.connect("ref.force" if mapped else "ref.F_d", "g.u")
            return s
        return system
    (tmp_path / "mapped").mkdir()
    mapped = _run(make(True), tmp_path / "mapped", "native", stop=0.1)
    plain = _run(make(False), tmp_path, "native", stop=0.1)
    assert "native stepping: ref, g in C" in mapped[4]
    assert mapped[0] == plain[0].replace(b"ref.F_d,", b"ref.force,", 1)
