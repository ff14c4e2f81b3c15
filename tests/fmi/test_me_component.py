"""Model-exchange FMUs run through cosim.fmi.model_exchange: analytic solutions, FMI 2.0 and 3.0, events, selection."""
from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest
from scipy.linalg import expm

from cosim.core.errors import ConfigError, FMUError
from cosim.fmi.cosimulation import FMUComponent
from cosim.fmi.model_exchange import MEComponent
from cosim.fmi.opening import open_fmu
from cosim.formats.load import load_scenario
from cosim.core.system import System
from cosim.master.simulation import simulate

VERSIONS = ["2.0", "3.0"]


@pytest.mark.parametrize("version", VERSIONS)
def test_me_only_lag_is_chosen_automatically_and_matches_the_step_response(me_only, version):
    path = me_only("first_order_lag", version)
    comp = open_fmu("lag", path)
    assert isinstance(comp, MEComponent) and comp.fmi_version == version
    comp.set({"T": 0.25, "K": 3.0, "u": 2.0})
    comp.rtol, comp.atol = 1e-10, 1e-12
    system = System()
    system.add(comp)
    df = simulate(system, 0.0, 1.0, 1e-2)
    t = df["time"].to_numpy()
    np.testing.assert_allclose(df["lag.y"], 6.0 * (1 - np.exp(-t / 0.25)), rtol=0, atol=1e-7)


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("solver", ["LSODA", "DOP853", "Radau"])
def test_me_dahlquist_matches_exp(me_only, version, solver):
    comp = MEComponent("d", me_only("dahlquist", version), parameters={"lambda": -3.0, "x0": 2.0},
                       solver=solver, rtol=1e-10, atol=1e-12)
    system = System()
    system.add(comp)
    df = simulate(system, 0.0, 2.0, 0.1)
    t = df["time"].to_numpy()
    np.testing.assert_allclose(df["d.x"], 2.0 * np.exp(-3.0 * t), rtol=1e-7, atol=1e-10)


@pytest.mark.parametrize("version", VERSIONS)
def test_me_loop_equals_co_simulation_loop(build_test_fmu, version):
    """Two coupled lags: ME (integrated here) and CS (RK4 inside) differ only by integration error, and
    both converge to the exact coupled solution at first order in the step (zero-order hold)."""
    fmu = build_test_fmu("first_order_lag", version)
    results = {}
    for kind in ("me", "cs"):
        system = System()
        a = open_fmu("a", fmu, "model-exchange" if kind == "me" else "co-simulation",
                     solver={"rtol": 1e-10, "atol": 1e-12} if kind == "me" else None)
        b = open_fmu("b", fmu, "model-exchange" if kind == "me" else "co-simulation",
                     solver={"rtol": 1e-10, "atol": 1e-12} if kind == "me" else None)
        a.set({"T": 0.5, "K": 1.0, "y0": 1.0})
        b.set({"T": 0.2, "K": -1.0})
        if kind == "cs":
            a.set({"n_substeps": 50})
            b.set({"n_substeps": 50})
        system.add(a)
        system.add(b)
        system.connect("b.y", "a.u")
        system.connect("a.y", "b.u")
        results[kind] = simulate(system, 0.0, 1.0, 2e-3)
    np.testing.assert_allclose(results["me"][["a.y", "b.y"]], results["cs"][["a.y", "b.y"]], atol=1e-8)
    exact = expm(np.array([[-2.0, 2.0], [-5.0, -5.0]]) * 1.0) @ [1.0, 0.0]
    assert np.abs(results["me"].iloc[-1][["a.y", "b.y"]].to_numpy() - exact).max() < 1e-2


def test_scenario_interface_and_solver_keys(build_test_fmu, tmp_path):
    fmu = build_test_fmu("first_order_lag", "3.0")
    scenario = tmp_path / "me.toml"
    scenario.write_text(textwrap.dedent(f"""
        [experiment]
        stop = 1.0
        step = 0.05
        [components.lag]
        fmu = "{fmu}"
        interface = "model-exchange"
        solver = {{ method = "RK45", rtol = 1e-10, atol = 1e-12 }}
        parameters = {{ T = 0.5, K = 2.0, u = 1.0 }}
        """))
    sc = load_scenario(scenario)
    system = sc.build()
    assert isinstance(system.component("lag"), MEComponent)
    assert system.component("lag").solver == "RK45"
    for c in system.components:
        c.free()
    df = sc.execution(csv=False).run()
    np.testing.assert_allclose(df["lag.y"], 2.0 * (1 - np.exp(-df["time"] / 0.5)), atol=1e-8)


def test_interface_errors(me_only, build_test_fmu):
    with pytest.raises(FMUError, match="model exchange only"):
        open_fmu("x", me_only("first_order_lag", "2.0"), "co-simulation")
    with pytest.raises(ConfigError, match="only applies to model-exchange"):
        open_fmu("x", build_test_fmu("first_order_lag", "2.0"), solver={"rtol": 1e-3})
    with pytest.raises(ConfigError, match="not one of"):
        open_fmu("x", build_test_fmu("first_order_lag", "2.0"), "model_exchange")
    with pytest.raises(ConfigError, match="did you mean 'LSODA'"):
        open_fmu("x", build_test_fmu("first_order_lag", "2.0"), "model-exchange", solver={"method": "LSODE"})
    with pytest.raises(FMUError, match="no model-exchange interface"):
        MEComponent("c", build_test_fmu("counter", "2.0"))
    assert isinstance(open_fmu("x", build_test_fmu("first_order_lag", "2.0")), FMUComponent)


@pytest.mark.parametrize("version", VERSIONS)
def test_me_state_save_and_restore_repeats_a_step(me_only, version, me_path):
    comp = MEComponent("d", me_only("dahlquist", version), parameters={"lambda": -1.0}, rtol=1e-10, atol=1e-12)
    assert comp.can_get_set_state
    comp.instantiate()
    comp.setup(0.0, 1.0)
    comp.enter_initialization()
    comp.exit_initialization()
    comp.do_step(0.0, 0.5)
    state = comp.get_state()
    comp.do_step(0.5, 0.5)
    first = comp.get(["x"])[0]
    comp.set_state(state)
    comp.do_step(0.5, 0.5)
    assert comp.get(["x"])[0] == first
    assert first == pytest.approx(math.exp(-1.0), rel=1e-8)
    assert comp._c_path == (me_path == "c")
    comp.terminate()
    comp.free()
