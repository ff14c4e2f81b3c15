"""Model-exchange FMUs in a worker process (cosim.fmi.isolation.proxy.IsolatedMEComponent): the worker integrates as
the master does in process, so the results are the same to the bit (FMI 2.0 and 3.0), against exact solutions too:
alone, in a feedback loop with held and linear inputs, with state events, under step control (rollbacks restore
the worker's integrator; its tolerance tightened there)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.core.errors import ConfigError
from cosim.core.experiment import Experiment
from cosim.core.step_control_settings import StepControl
from cosim.core.system import System
from cosim.fmi.isolation.proxy import IsolatedMEComponent
from cosim.fmi.model_exchange import MEComponent
from cosim.master.execution import Execution
from fmi.test_me_integrator import bounce_times, feedback_exact

VERSIONS = ["2.0", "3.0"]


def component(isolated: bool, name: str, path, parameters=None, **solver):
    if isolated:
        if "solver" in solver:
            solver["method"] = solver.pop("solver")
        return IsolatedMEComponent(name, path, parameters=parameters, solver=solver)
    return MEComponent(name, path, parameters=parameters, **solver)


def pair(isolated: bool, path, approx: str, **solver) -> System:
    system = System()
    system.add(component(isolated, "a", path, {"x1_0": 1.0}, **solver), input_approximation=approx)
    system.add(component(isolated, "b", path, **solver), input_approximation=approx)
    system.connect("b.y1", "a.u1", gain=-2.0, offset=1.0)
    system.connect("a.y1", "b.u1")
    return system


def run(system: System, experiment: Experiment):
    ex = Execution(system, experiment)
    try:
        return ex.run(), ex.result.notes
    finally:
        for comp in system.components:
            comp.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_dahlquist_isolated_is_the_in_process_run(me_only, version):
    path = me_only("dahlquist", version)
    frames = []
    for isolated in (False, True):
        system = System()
        system.add(component(isolated, "d", path, rtol=1e-8))
        df, notes = run(system, Experiment(stop=10.0, step=0.01))
        frames.append(df)
    np.testing.assert_array_equal(frames[0].to_numpy(), frames[1].to_numpy())
    assert abs(frames[1]["d.x"].iloc[-1] / math.exp(-10.0) - 1.0) < 30 * 1e-8
    assert any(n.startswith("model exchange d: CVODE BDF") and n.endswith("in its own worker process (isolate = true)")
               for n in notes), notes


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("approx", ["zoh", "linear"])
def test_feedback_pair_isolated_is_the_in_process_run(me_only, version, approx):
    path = me_only("state_space", version)
    plain, _ = run(pair(False, path, approx, rtol=1e-9), Experiment(stop=1.0, step=0.01))
    isolated, _ = run(pair(True, path, approx, rtol=1e-9), Experiment(stop=1.0, step=0.01))
    np.testing.assert_array_equal(isolated.to_numpy(), plain.to_numpy())
    last = isolated.iloc[-1]
    bound = 5e-5 if approx == "linear" else 5e-3   # the coupling's error at 10 ms: h^2, or h
    assert np.abs(np.array([last["a.y1"], last["b.y1"]]) - feedback_exact(1.0)).max() < bound


@pytest.mark.parametrize("version", VERSIONS)
def test_bouncing_ball_isolated_bounces_at_the_exact_times(me_only, version):
    """State events located in the worker: the height rows equal the in-process run's, the ball at rest after its
    11 exact bounces."""
    path = me_only("bouncing_ball", version)
    plain, _ = run(_alone(False, path), Experiment(stop=3.0, step=0.01))
    isolated, _ = run(_alone(True, path), Experiment(stop=3.0, step=0.01))
    np.testing.assert_array_equal(isolated.to_numpy(), plain.to_numpy())
    assert isolated["b.bounces"].iloc[-1] == len(bounce_times()) == 11


def _alone(isolated: bool, path) -> System:
    system = System()
    system.add(component(isolated, "b", path))
    return system


@pytest.mark.parametrize("version", VERSIONS)
def test_step_control_with_isolated_model_exchange(me_only, version):
    """Step control on the linear-input pair: the worker's integrators run at the tightened tolerance and its
    rollbacks restore them, so accepted steps, rejections and values are those of the in-process run."""
    path = me_only("state_space", version)
    control = StepControl(tolerance=1e-5, min_step=1e-6, max_step=0.5)
    plain, notes_plain = run(pair(False, path, "linear"), Experiment(stop=1.0, step=1e-3, step_control=control))
    isolated, notes = run(pair(True, path, "linear"), Experiment(stop=1.0, step=1e-3, step_control=control))
    np.testing.assert_array_equal(isolated.to_numpy(), plain.to_numpy())
    summary = next(n for n in notes if n.startswith("step control"))
    assert summary == next(n for n in notes_plain if n.startswith("step control")) and " 0 rejected" not in summary
    assert any("model exchange a: CVODE BDF (rtol 1e-07" in n for n in notes), notes   # 1/100 of the tolerance
    _, notes = run(pair(True, path, "zoh"), Experiment(stop=0.01, step=1e-3, step_control=control))
    assert 'model-exchange a, b with held inputs' in next(n for n in notes if n.startswith("step control"))
    last = isolated.iloc[-1]
    assert np.abs(np.array([last["a.y1"], last["b.y1"]]) - feedback_exact(1.0)).max() < 1e-4


def test_solver_options_are_checked_in_the_master(me_only):
    path = me_only("dahlquist", "2.0")
    with pytest.raises(ConfigError, match="solver: unknown key 'mthod'"):
        IsolatedMEComponent("d", path, solver={"mthod": "CVODE:Adams"})
    with pytest.raises(ConfigError, match="jacobian = \"fmu\", but FMU"):
        IsolatedMEComponent("d", path, solver={"jacobian": "fmu"})


def test_a_scenario_isolates_a_model_exchange_fmu_with_its_solver_options(me_only, tmp_path, capsys):
    """`isolate = true` on a model-exchange component: cosim run integrates it in the worker with the scenario's
    solver table, says so, and writes the rows of the in-process run."""
    from cosim.cli import main

    fmu = me_only("van_der_pol", "3.0")
    rows = {}
    for isolate in ("false", "true"):
        scenario = tmp_path / f"vdp_{isolate}.toml"
        scenario.write_text(f'[experiment]\nstop = 2.0\nstep = 0.01\n[components.v]\nfmu = "{fmu}"\n'
                            f'isolate = {isolate}\nsolver = {{ method = "cvode:adams", rtol = 1e-8 }}\n')
        assert main(["run", str(scenario), "-o", str(tmp_path / f"{isolate}.csv")]) == 0
        rows[isolate] = (tmp_path / f"{isolate}.csv").read_bytes()
        out = capsys.readouterr().out
        assert ("note: model exchange v: CVODE Adams (rtol 1e-08, atol 1e-11, Jacobian from the FMU's directional "
                "derivatives) for the whole run") in out
        assert ("in its own worker process (isolate = true)" in out) is (isolate == "true")
    assert rows["true"] == rows["false"]
