"""FMUs in worker processes: the same numbers as in process, and crashes or hangs turned into errors."""
from __future__ import annotations


import numpy as np
import pytest

from cosim.core.errors import ComponentError
from cosim.master.execution import Execution, Experiment
from cosim.fmi.cosimulation import FMUComponent
from cosim.fmi.isolation.proxy import CHANNELS, IsolatedFMUComponent
from cosim.master.manipulators import Event
from cosim.core.system import System
from cosim.master.simulation import simulate

LAG_A = {"T": 0.5, "K": 1.0, "y0": 1.0, "n_substeps": 5}
LAG_B = {"T": 0.2, "K": -1.0, "n_substeps": 5}


def lag_loop(fmu, isolated: tuple[bool, bool], channel: str = "shm", algorithm: str = "gauss-seidel",
             approximation: str = "zoh", events=()):
    system = System()
    for name, params, iso in (("a", LAG_A, isolated[0]), ("b", LAG_B, isolated[1])):
        comp = (IsolatedFMUComponent(name, fmu, parameters=params, channel=channel) if iso
                else FMUComponent(name, fmu, parameters=params))
        system.add(comp)
    system.connect("b.y", "a.u")
    system.connect("a.y", "b.u")
    return Execution(system, Experiment(0.0, 1.0, 1e-2, algorithm, approximation), events=events).run()


@pytest.mark.parametrize("channel", CHANNELS)
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_isolated_results_are_bit_identical_to_in_process(build_test_fmu, channel, algorithm, private_tmp):
    fmu = build_test_fmu("first_order_lag")
    reference = lag_loop(fmu, (False, False), algorithm=algorithm)
    for isolated in ((True, True), (True, False), (False, True)):
        np.testing.assert_array_equal(lag_loop(fmu, isolated, channel, algorithm).to_numpy(), reference.to_numpy())
    assert list(private_tmp.iterdir()) == []


@pytest.mark.parametrize("fmi_version", ["2.0", "3.0"])
def test_isolated_linear_inputs_and_fmi3(build_test_fmu, fmi_version):
    fmu = build_test_fmu("first_order_lag", fmi_version)
    approximation = "linear" if fmi_version == "2.0" else "zoh"
    reference = lag_loop(fmu, (False, False), approximation=approximation)
    isolated = lag_loop(fmu, (True, True), approximation=approximation)
    np.testing.assert_array_equal(isolated.to_numpy(), reference.to_numpy())


@pytest.mark.parametrize("channel", CHANNELS)
def test_events_reach_the_worker(build_test_fmu, channel):
    fmu = build_test_fmu("gain")
    results = []
    for iso in (False, True):
        system = System()
        system.add(IsolatedFMUComponent("g", fmu, channel=channel) if iso else FMUComponent("g", fmu))
        events = [Event(time=0.5, values={"g.u": 2.0}), Event(time=0.7, values={"g.k": -3.0})]
        results.append(Execution(system, Experiment(0.0, 1.0, 0.1), events=events).run())
    np.testing.assert_array_equal(results[0].to_numpy(), results[1].to_numpy())
    assert results[1]["g.y"].iloc[-1] == -6.0


def test_state_save_and_restore_in_the_worker(build_test_fmu):
    comp = IsolatedFMUComponent("lag", build_test_fmu("first_order_lag"), parameters={"T": 0.1, "u": 1.0})
    comp.instantiate()
    try:
        comp.setup(0.0, 1.0)
        comp.enter_initialization()
        comp.exit_initialization()
        step = comp.stepper()
        step(0.0, 0.1)
        saved = comp.get_state()
        y1 = comp.get(["y"])[0]
        step(0.1, 0.1)
        y2 = comp.get(["y"])[0]
        comp.set_state(saved)
        assert comp.get(["y"])[0] == y1
        step(0.1, 0.1)
        assert comp.get(["y"])[0] == y2
    finally:
        comp.free()


@pytest.mark.parametrize("mode,words", [
    (1, ["SIGSEGV", "during exit_initialization"]),
    (3, ["exited with code 3", "during exit_initialization"]),
])
def test_crash_during_initialisation(build_test_fmu, mode, words, private_tmp):
    system = System()
    comp = IsolatedFMUComponent("c", build_test_fmu("crasher"), parameters={"mode": mode, "fail_time": 0.0})
    system.add(comp)
    with pytest.raises(ComponentError) as info:
        simulate(system, 0.0, 0.1, 0.01)
    for word in words:
        assert word in str(info.value)
    assert info.value.component == "c"
    assert comp._proc is None and list(private_tmp.iterdir()) == []


def test_hang_in_a_slow_call_times_out(build_test_fmu, private_tmp):
    comp = IsolatedFMUComponent("c", build_test_fmu("crasher"), parameters={"mode": 4, "fail_time": 0.0},
                                timeout=0.5)
    system = System()
    system.add(comp)
    with pytest.raises(ComponentError, match=r"exit_initialization did not return within 0.5 s"):
        simulate(system, 0.0, 0.1, 0.01)
    assert list(private_tmp.iterdir()) == []


def test_fmu_error_in_the_worker_keeps_its_message(build_test_fmu):
    system = System()
    system.add(IsolatedFMUComponent("lag", build_test_fmu("first_order_lag"), parameters={"T": -1.0}))
    with pytest.raises(ComponentError, match=r"'lag'.*time constant T = -1 must be positive"):
        simulate(system, 0.0, 0.1, 1e-2)


def test_master_survives_and_runs_again_after_a_crash(build_test_fmu):
    fmu = build_test_fmu("crasher")
    for _ in range(2):
        system = System()
        system.add(IsolatedFMUComponent("c", fmu, parameters={"mode": 2, "fail_time": 0.05}))
        with pytest.raises(ComponentError, match="SIGABRT"):
            simulate(system, 0.0, 0.1, 0.01)
    system = System()
    system.add(IsolatedFMUComponent("c", fmu))
    df = simulate(system, 0.0, 0.1, 0.01)
    assert df["c.y"].iloc[-1] == pytest.approx(0.1)


def test_bad_timeout_and_channel_are_refused(build_test_fmu):
    from cosim.core.errors import ConfigError

    with pytest.raises(ConfigError, match="timeout must be a positive number"):
        IsolatedFMUComponent("c", build_test_fmu("crasher"), timeout=0)
    with pytest.raises(ConfigError, match="channel 'socket' is not one of"):
        IsolatedFMUComponent("c", build_test_fmu("crasher"), channel="socket")


SWEEP = """
scenario = "{scenario}"
[grid]
"lag.T" = {{ linspace = [0.05, 0.5, 80] }}
[metrics]
y_end = "last(lag.y)"
"""


def test_a_reused_isolated_fmu_runs_a_long_sweep(build_test_fmu, tmp_path):
    """80 runs reset and rerun the same worker (more than its 63 buffer regions); metrics as in process."""
    from cosim.studies.sweep import clear_cache, run_sweep, worker_stats

    fmu = build_test_fmu("first_order_lag").as_posix()
    summaries = []
    try:
        for isolate in ("false", "true"):
            scenario = tmp_path / f"isolate_{isolate}.toml"
            scenario.write_text(f'[experiment]\nstop = 0.2\nstep = 0.01\n[components.lag]\nfmu = "{fmu}"\n'
                                f"isolate = {isolate}\nparameters = {{ u = 1.0 }}\n")
            sweep = tmp_path / f"sweep_{isolate}.toml"
            sweep.write_text(SWEEP.format(scenario=scenario.name))
            before = worker_stats()["resets"]
            summaries.append(run_sweep(sweep, workers=1))
            assert worker_stats()["resets"] - before == 80
    finally:
        clear_cache()
    assert (summaries[1]["status"] == "ok").all(), summaries[1]["error"].iloc[0]
    np.testing.assert_array_equal(summaries[0]["y_end"].to_numpy(), summaries[1]["y_end"].to_numpy())
    assert summaries[1]["y_end"].nunique() == 80


def test_free_then_instantiate_starts_a_new_worker(build_test_fmu, private_tmp):
    comp = IsolatedFMUComponent("lag", build_test_fmu("first_order_lag"), parameters={"y0": 2.0})
    for _ in range(2):
        comp.instantiate()
        comp.setup(0.0, 1.0)
        comp.enter_initialization()
        comp.exit_initialization()
        assert comp.get(["y"]) == [2.0]
        comp.free()
        comp.set({"y0": 2.0})    # a start value set before instantiation goes to the next worker only
    assert list(private_tmp.iterdir()) == []
