"""FMI 3.0 co-simulation wherever FMI 2.0 works (Float64, Int32, Boolean), and capability checks of the master."""
from __future__ import annotations

import textwrap

import numpy as np
import pytest

from cosim.core.errors import ConfigError
from cosim.fmi.cosimulation import FMUComponent
from cosim.fmi.model_exchange import MEComponent
from cosim.formats.load import load_scenario
from cosim.core.system import System
from cosim.master.simulation import simulate


def _counter_scenario(tmp_path, fmu):
    path = tmp_path / "counter.toml"
    path.write_text(textwrap.dedent(f"""
        [experiment]
        stop = 1.0
        step = 0.1
        [components.c]
        fmu = "{fmu}"
        parameters = {{ start_count = 2, increment = 1 }}
        [[events]]
        time = 0.5
        set = {{ "c.enabled" = false }}
        [[events]]
        time = 0.8
        set = {{ "c.enabled" = true, "c.increment" = 3 }}
        """))
    return path


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_counter_int32_and_boolean_with_events(build_test_fmu, tmp_path, version):
    """Int32 parameters and outputs, a Boolean input switched by events, a Boolean output: the count follows
    the hand-computed sequence in FMI 2.0 and 3.0 alike."""
    df = load_scenario(_counter_scenario(tmp_path, build_test_fmu("counter", version))).execution(csv=False).run()
    counts = [2, 3, 4, 5, 6, 7, 7, 7, 7, 10, 13]   # disabled over [0.5, 0.8), then +3
    assert df["c.count"].tolist() == counts
    assert df["c.even"].astype(bool).tolist() == [c % 2 == 0 for c in counts]


def test_fmi3_variable_types_and_slow_path(build_test_fmu):
    comp = FMUComponent("c", build_test_fmu("counter", "3.0"), parameters={"start_count": 4})
    assert {n: v.extra["fmi_type"] for n, v in comp.variables.items() if n in ("count", "even", "max_substep")} == \
        {"count": "Int32", "even": "Boolean", "max_substep": "Float64"}
    comp.instantiate()
    try:
        comp.setup(0.0, 1.0)
        comp.enter_initialization()
        comp.exit_initialization()
        comp.set({"increment": 5, "enabled": True})
        comp.do_step(0.0, 0.1)
        count, even, step = comp.get(["count", "even", "max_substep"])
        assert (count, even, step) == (9, False, 0.0) and isinstance(count, int) and isinstance(even, bool)
    finally:
        comp.free()


def test_linear_inputs_refused_with_a_clear_message(build_test_fmu):
    """FMI 3.0 co-simulation has no input-derivative call: asking for linear input approximation on such a
    component is refused before the run, naming the capability. (The ME wrapper interpolates inputs itself:
    tests/fmi/test_me_integrator.py.)"""
    system = System()
    system.add(FMUComponent("src", build_test_fmu("first_order_lag", "2.0"), parameters={"y0": 1.0}))
    system.add(FMUComponent("dst", build_test_fmu("first_order_lag", "3.0")), input_approximation="linear")
    system.connect("src.y", "dst.u")
    with pytest.raises(ConfigError, match="cannot interpolate inputs|interpolate inputs"):
        simulate(system, 0.0, 0.1, 0.01)


def test_experiment_wide_linear_falls_back_to_hold_with_a_note(build_test_fmu):
    """With input_approximation = 'linear' for the whole experiment, a component that cannot interpolate gets
    zero-order hold and a note, and then reproduces a pure zero-order-hold run exactly."""
    from cosim.master.algorithm import Experiment
    from cosim.master.execution import Execution

    def run(approx):
        system = System()
        system.add(FMUComponent("src", build_test_fmu("first_order_lag", "3.0"), parameters={"y0": 1.0}))
        system.add(FMUComponent("dst", build_test_fmu("first_order_lag", "3.0")))
        system.connect("src.y", "dst.u")
        ex = Execution(system, Experiment(stop=0.5, step=0.01, input_approximation=approx))
        return ex, ex.run()
    ex, linear = run("linear")
    assert any("dst" in note and "zero-order hold" in note for note in ex.result.notes)
    np.testing.assert_array_equal(linear.to_numpy(), run("zoh")[1].to_numpy())


def test_state_save_refused_with_a_clear_message(build_test_fmu, tmp_path):
    """A component without canGetAndSetFMUstate says so when asked for its state."""
    from cosim.core.errors import ComponentError
    from patched_fmus import strip_co_simulation
    import zipfile

    src = build_test_fmu("first_order_lag", "2.0")
    dst = tmp_path / "nostate.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'canGetAndSetFMUstate="true"', b'canGetAndSetFMUstate="false"')
            zout.writestr(item, data)
    for comp in (FMUComponent("x", dst), MEComponent("x", strip_co_simulation(dst, tmp_path / "me.fmu"))):
        assert not comp.can_get_set_state
        with pytest.raises(ComponentError, match="cannot save its state"):
            comp.get_state()
