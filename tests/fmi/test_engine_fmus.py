"""The engine driving real FMUs built from tests/fmus: analytic references, FMI 2.0 = 3.0, input extrapolation."""
from __future__ import annotations

import math
import shutil
import zipfile

import numpy as np
import pytest
from scipy.linalg import expm

from cosim.core.errors import ComponentError, FMUError
from cosim.fmi.cosimulation import FMUComponent
from cosim.core.system import System
from cosim.master.simulation import simulate

TA, TB, KB = 0.5, 0.2, -1.0


def lag_loop(fmu_a, fmu_b, h: float, algorithm: str = "gauss-seidel", approximation: str = "zoh", stop: float = 2.0):
    system = System()
    system.add(FMUComponent("a", fmu_a, parameters={"T": TA, "K": 1.0, "y0": 1.0, "n_substeps": 20}))
    system.add(FMUComponent("b", fmu_b, parameters={"T": TB, "K": KB, "n_substeps": 20}))
    system.connect("b.y", "a.u")
    system.connect("a.y", "b.u")
    return simulate(system, 0.0, stop, h, algorithm, input_approximation=approximation)


def exact_loop(t: float) -> np.ndarray:
    A = np.array([[-1 / TA, 1 / TA], [KB / TB, -1 / TB]])
    return expm(A * t) @ np.array([1.0, 0.0])


def test_fmu_lag_matches_analytic_step_response(build_test_fmu):
    system = System()
    system.add(FMUComponent("lag", build_test_fmu("first_order_lag"),
                            parameters={"T": 0.25, "K": 3.0, "u": 2.0, "n_substeps": 10}))
    df = simulate(system, 0.0, 1.0, 1e-3)
    t = df["time"].to_numpy()
    np.testing.assert_allclose(df["lag.y"], 6.0 * (1 - np.exp(-t / 0.25)), atol=1e-12)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_fmi2_and_fmi3_give_identical_results(build_test_fmu, algorithm):
    r2 = lag_loop(build_test_fmu("first_order_lag", "2.0"), build_test_fmu("first_order_lag", "2.0"), 1e-2, algorithm)
    r3 = lag_loop(build_test_fmu("first_order_lag", "3.0"), build_test_fmu("first_order_lag", "3.0"), 1e-2, algorithm)
    mixed = lag_loop(build_test_fmu("first_order_lag", "2.0"), build_test_fmu("first_order_lag", "3.0"), 1e-2, algorithm)
    np.testing.assert_array_equal(r2.to_numpy(), r3.to_numpy())
    np.testing.assert_array_equal(r2.to_numpy(), mixed.to_numpy())


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_linear_input_extrapolation_raises_the_coupling_order(build_test_fmu, algorithm):
    fmu = build_test_fmu("first_order_lag")
    exact = exact_loop(2.0)
    order = {}
    for approx in ("zoh", "linear"):
        errs = [np.abs(lag_loop(fmu, fmu, h, algorithm, approx).iloc[-1][["a.y", "b.y"]].to_numpy() - exact).max()
                for h in (8e-3, 4e-3, 2e-3)]
        order[approx] = [math.log2(errs[i] / errs[i + 1]) for i in range(2)]
    assert all(0.9 < p < 1.1 for p in order["zoh"]), order
    assert all(1.8 < p < 2.2 for p in order["linear"]), order


def test_linear_extrapolation_on_a_component_that_cannot_interpolate_is_refused(build_test_fmu):
    from cosim.core.errors import ConfigError
    from pycomps import Gain

    system = System()
    system.add(FMUComponent("a", build_test_fmu("first_order_lag")))
    system.add(Gain("g"), input_approximation="linear")
    system.connect("a.y", "g.u")
    with pytest.raises(ConfigError, match="'g' cannot: use 'zoh'"):
        simulate(system, 0.0, 0.1, 1e-2)


def test_multirate_fmu_chain(build_test_fmu):
    """A lag stepped every 5 base steps with 5 h sees its input held: its response equals a 5 h single-rate run."""
    fmu = build_test_fmu("first_order_lag")

    def chain(mult: int, h: float):
        system = System()
        system.add(FMUComponent("src", fmu, parameters={"T": 0.1, "K": 0.0, "y0": 1.0, "n_substeps": 10}), mult)
        system.add(FMUComponent("lag", fmu, parameters={"T": 0.3, "n_substeps": 10}), mult)
        system.connect("src.y", "lag.u")
        return simulate(system, 0.0, 1.0, h)

    fast = chain(5, 1e-3)
    slow = chain(1, 5e-3)
    np.testing.assert_allclose(fast["lag.y"].to_numpy()[::5], slow["lag.y"].to_numpy(), rtol=0, atol=1e-15)


def test_fmu_error_status_is_reported_with_the_fmu_log(build_test_fmu):
    system = System()
    system.add(FMUComponent("lag", build_test_fmu("first_order_lag"), parameters={"T": -1.0}))
    with pytest.raises(ComponentError, match="'lag'.*T"):
        simulate(system, 0.0, 0.1, 1e-2)


def test_not_a_zip_and_model_exchange_only_are_refused(build_test_fmu, tmp_path):
    bad = tmp_path / "bad.fmu"
    bad.write_text("not a zip")
    with pytest.raises(FMUError, match="not an FMU"):
        FMUComponent("x", bad)
    me_only = tmp_path / "me_only.fmu"
    with zipfile.ZipFile(build_test_fmu("first_order_lag")) as src, zipfile.ZipFile(me_only, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                start = text.index("<CoSimulation")
                end = text.index(">", text.index("</CoSimulation>") if "</CoSimulation>" in text else start) + 1
                data = (text[:start] + text[end:]).encode()
            dst.writestr(item, data)
    with pytest.raises(FMUError, match="model exchange only"):
        FMUComponent("x", me_only, validate=False)


def test_free_removes_the_extracted_folder(build_test_fmu):
    comp = FMUComponent("lag", build_test_fmu("first_order_lag"))
    comp.instantiate()
    folder = comp._unzipdir
    assert folder is not None and shutil.os.path.isdir(folder)
    comp.free()
    assert not shutil.os.path.exists(folder)


def test_fmi2_log_messages_reach_their_own_component_after_others_are_gone(build_test_fmu):
    import gc

    fmu = build_test_fmu("first_order_lag")
    first = FMUComponent("first", fmu, parameters={"T": -1.0})
    first.instantiate()
    others = [FMUComponent(f"other{i}", fmu) for i in range(3)]
    for comp in others:
        comp.instantiate()
        comp.free()
    del others, comp
    gc.collect()
    first.setup(0.0)
    with pytest.raises(ComponentError) as err:
        first.enter_initialization()
        first.exit_initialization()
    assert "T" in first.log_tail() and "'first'" in str(err.value)
    first.free()


def test_strict_fixed_step_refuses_a_step_that_is_no_multiple(build_test_fmu, tmp_path):
    """fixedInternalStepSize is information (a note; tests/fmi/test_capabilities.py); strict_fixed_step = true
    makes a communication step that is no whole multiple of it an error."""
    from cosim.core.errors import ConfigError

    fixed = tmp_path / "fixed_fmi3.fmu"
    with zipfile.ZipFile(build_test_fmu("first_order_lag", "3.0")) as src, zipfile.ZipFile(fixed, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = data.decode().replace("<CoSimulation", '<CoSimulation fixedInternalStepSize="0.004"', 1).encode()
            dst.writestr(item, data)
    for step, ok in ((4e-3, True), (8e-3, True), (1e-3, False), (6e-3, False)):
        system = System()
        system.add(FMUComponent("lag", fixed, validate=False))
        assert len(simulate(system, 0.0, 0.024, step)) == round(0.024 / step) + 1
        if ok:
            assert len(simulate(system, 0.0, 0.024, step, strict_fixed_step=True)) == round(0.024 / step) + 1
        else:
            with pytest.raises(ConfigError, match="fixed internal step of 0.004 s"):
                simulate(system, 0.0, 0.024, step, strict_fixed_step=True)
