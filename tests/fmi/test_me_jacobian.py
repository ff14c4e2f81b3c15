"""Directional derivatives (fmi2GetDirectionalDerivative / fmi3GetDirectionalDerivative) from the test FMUs' model
hook, read through fmpy's own bindings against the analytic Jacobians, and the Jacobian CVODE and the implicit
scipy solvers get from them (cosim.fmi.me_solvers, me_scipy): every Jacobian they ask for comes from the FMU, at the
accuracy of difference quotients against a tight reference.
"""
from __future__ import annotations

import ctypes
import functools
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from cosim.core.errors import ConfigError
from cosim.core.system import System
from cosim.fmi.model_exchange import MEComponent
from cosim.master.simulation import simulate

VERSIONS = ["2.0", "3.0"]


def started(path, parameters=None) -> MEComponent:
    comp = MEComponent("m", path, parameters=parameters)
    comp.instantiate()
    comp.setup(0.0, 1.0)
    comp.enter_initialization()
    comp.exit_initialization()
    return comp


def vrs(comp: MEComponent, *names: str) -> list[int]:
    return [comp.variable(n).vr for n in names]


def directional(comp: MEComponent, unknowns: list[int], knowns: list[int], seed: list[float]) -> list[float]:
    """fmpy's getDirectionalDerivative on the component's instance (not the wrapper's own prototypes)."""
    return list(comp._fmu.getDirectionalDerivative(unknowns, knowns, seed))


@pytest.mark.parametrize("version", VERSIONS)
def test_declared_only_where_the_model_provides_them_and_fmpy_validates(build_test_fmu, version):
    attribute = "providesDirectionalDerivative" + ("s" if version == "3.0" else "")
    for name, provided in (("van_der_pol", True), ("state_space", True), ("dahlquist", False)):
        path = build_test_fmu(name, version)
        assert validate_fmu(str(path)) == []
        with zipfile.ZipFile(path) as zf:
            xml = zf.read("modelDescription.xml").decode()
        assert (f'{attribute}="true"' in xml) is provided, name
    md = read_model_description(str(build_test_fmu("van_der_pol", version)))   # the sparsity the Jacobian has
    assert [[v.name for v in d.dependencies] for d in md.derivatives] == [["x1"], ["x0", "x1"]]


@pytest.mark.parametrize("version", VERSIONS)
def test_van_der_pol_directional_derivatives_are_the_analytic_jacobian(me_only, version):
    comp = started(me_only("van_der_pol", version), {"mu": 2.5})
    states, ders = vrs(comp, "x0", "x1"), vrs(comp, "der(x0)", "der(x1)")
    for x0, x1 in ((2.0, 0.0), (-0.7, 1.3), (0.1, -2.0)):
        comp._fmu.setContinuousStates((ctypes.c_double * 2)(x0, x1), 2)
        exact = np.array([[0.0, 1.0], [-2 * 2.5 * x0 * x1 - 1.0, 2.5 * (1 - x0 ** 2)]])
        columns = [directional(comp, ders, states, list(seed)) for seed in np.eye(2)]
        np.testing.assert_allclose(np.array(columns).T, exact, rtol=1e-15, atol=1e-15)
        both = directional(comp, ders, states, [0.3, -1.1])     # a seed on both states at once
        np.testing.assert_allclose(both, exact @ [0.3, -1.1], rtol=1e-14, atol=1e-15)
        outputs = directional(comp, states, states, [0.3, -1.1])   # the outputs x0, x1 are the states
        np.testing.assert_allclose(outputs, [0.3, -1.1], rtol=0, atol=0)
    comp.terminate()
    comp.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_state_space_directional_derivatives_are_a_and_b(me_only, version):
    a = np.array([[-1.0, 0.5, 0.2], [0.3, -2.0, 0.1], [0.0, 0.7, -0.5]])
    b = np.array([2.0, -1.0, 0.5])
    params = {f"a{i + 1}{j + 1}": a[i, j] for i in range(3) for j in range(3)}
    params.update({f"b{i + 1}": b[i] for i in range(3)})
    comp = started(me_only("state_space", version), params)
    states, inputs = vrs(comp, "x1", "x2", "x3"), vrs(comp, "u1", "u2", "u3")
    ders, outputs = vrs(comp, "der(x1)", "der(x2)", "der(x3)"), vrs(comp, "y1", "y2", "y3")
    np.testing.assert_allclose(np.array([directional(comp, ders, states, list(e)) for e in np.eye(3)]).T, a,
                               rtol=1e-15)
    np.testing.assert_allclose([directional(comp, ders, inputs, list(e)) for e in np.eye(3)], np.diag(b), rtol=1e-15)
    np.testing.assert_allclose([directional(comp, outputs, inputs, list(e)) for e in np.eye(3)], np.zeros((3, 3)))
    np.testing.assert_allclose([directional(comp, outputs, states, list(e)) for e in np.eye(3)], np.eye(3))
    # the wrapper's own Jacobian call (the one CVODE gets) gives the same matrix, column-major
    jac = np.zeros((3, 3), order="F")
    x = (ctypes.c_double * 3)(0.1, 0.2, 0.3)
    assert comp.calls.jacobian(0.0, ctypes.addressof(x), jac.ctypes.data) == 0
    np.testing.assert_allclose(jac, a, rtol=1e-15)
    comp.terminate()
    comp.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_a_known_that_is_no_state_or_input_is_rejected_and_the_instance_stays_usable(me_only, version):
    comp = started(me_only("van_der_pol", version))
    with pytest.raises(Exception, match="status 3"):
        directional(comp, vrs(comp, "der(x1)"), vrs(comp, "mu"), [1.0])
    assert "known value reference 5 (mu) is not a continuous state or a Real input" in " ".join(comp._log)
    with pytest.raises(Exception, match="status 3"):
        directional(comp, vrs(comp, "mu"), vrs(comp, "x1"), [1.0])
    assert "unknown value reference 5 (mu) is not a state derivative or a Real output" in " ".join(comp._log)
    assert directional(comp, vrs(comp, "der(x0)"), vrs(comp, "x1"), [1.0]) == [1.0]
    comp.terminate()
    comp.free()


def test_an_fmu_without_them_says_so(me_only):
    comp = started(me_only("dahlquist", "2.0"))
    with pytest.raises(Exception, match="status 3"):
        directional(comp, vrs(comp, "der(x)"), vrs(comp, "x"), [1.0])
    assert "directional derivatives are not provided by this FMU" in " ".join(comp._log)
    comp.terminate()
    comp.free()


def test_jacobian_option(me_only):
    assert MEComponent("v", me_only("van_der_pol", "3.0")).jacobian == "fmu"
    assert MEComponent("v", me_only("van_der_pol", "3.0"), jacobian="difference").jacobian == "difference"
    assert MEComponent("v", me_only("van_der_pol", "3.0"), solver="RK45").jacobian == "difference"
    assert MEComponent("d", me_only("dahlquist", "2.0")).jacobian == "difference"
    with pytest.raises(ConfigError, match="does not declare providesDirectionalDerivative; leave jacobian out"):
        MEComponent("d", me_only("dahlquist", "2.0"), jacobian="fmu")
    with pytest.raises(ConfigError, match="jacobian 'fmus' is not one of auto, fmu, difference"):
        MEComponent("v", me_only("van_der_pol", "2.0"), jacobian="fmus")
    with pytest.raises(ConfigError, match="needs an implicit solver"):
        MEComponent("v", me_only("van_der_pol", "2.0"), solver="RK45", jacobian="fmu")


MU, STOP = 10.0, 30.0   # stiff enough that BDF evaluates the Jacobian some 20 times


@functools.lru_cache(maxsize=1)
def reference():
    return solve_ivp(lambda t, x: [x[1], MU * (1 - x[0] ** 2) * x[1] - x[0]], (0, STOP), [2.0, 0.0], method="LSODA",
                     rtol=1e-11, atol=1e-13, dense_output=True)


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("solver", ["CVODE:BDF", "CVODE:Adams"])
def test_the_integrator_takes_the_fmu_jacobian_with_the_same_accuracy(me_only, version, solver):
    """Van der Pol at mu = 10 to 30 s (three relaxation cycles) against LSODA at rtol 1e-11: with the FMU's Jacobian
    (every Jacobian the integrator asked for came from the FMU's directional derivatives) and with difference
    quotients (none did) equally close to it. The saving, nx right-hand sides per Jacobian, is in
    benchmarks/model_exchange.py."""
    ref = reference()
    stats, errors = {}, {}
    for jacobian in ("fmu", "difference"):
        comp = MEComponent("v", me_only("van_der_pol", version), parameters={"mu": MU}, solver=solver, rtol=1e-6,
                           jacobian=jacobian)
        system = System()
        system.add(comp)
        df = simulate(system, 0.0, STOP, 0.03)
        errors[jacobian] = np.abs(df["v.x0"].to_numpy() - ref.sol(df["time"].to_numpy())[0]).max()
        stats[jacobian] = dict(comp.statistics, from_fmu=comp.calls.jacobian_calls)
    assert stats["fmu"]["from_fmu"] == stats["fmu"]["jacobians"] > 5, stats
    assert stats["difference"]["from_fmu"] == 0, stats
    assert max(errors.values()) < 5e-4, errors   # rtol 1e-6 over three cycles of a relaxation oscillation


@pytest.mark.parametrize("solver", ["Radau", "BDF"])
def test_scipy_implicit_solvers_take_the_fmu_jacobian(me_only, solver):
    """state_space x' = A x (A with coupling, eigenvalues -0.3 .. -2.2) to 2 s against expm: scipy's Radau and
    BDF get the FMU's Jacobian (every one they asked for came from it)."""
    import scipy.linalg

    a = np.array([[-1.0, 0.5, 0.2], [0.3, -2.0, 0.1], [0.0, 0.7, -0.5]])
    params = {f"a{i + 1}{j + 1}": a[i, j] for i in range(3) for j in range(3)}
    params.update({"x1_0": 1.0, "x2_0": -0.5, "x3_0": 0.25})
    comp = MEComponent("s", me_only("state_space", "3.0"), parameters=params, solver=solver, rtol=1e-8)
    system = System()
    system.add(comp)
    last = simulate(system, 0.0, 2.0, 0.1).iloc[-1]
    exact = scipy.linalg.expm(2.0 * a) @ [1.0, -0.5, 0.25]
    np.testing.assert_allclose([last["s.y1"], last["s.y2"], last["s.y3"]], exact, rtol=0, atol=1e-7)
    assert comp.statistics["jacobians"] == comp.calls.jacobian_calls > 0


@pytest.mark.parametrize("version", VERSIONS)
def test_the_plant_linearisation_matches_central_differences(version):
    """The hydraulic servo (fmus/hydraulic_servo): every derivative and output against states and inputs, at
    points with the rod moving either way (the friction is smooth there), against central differences of the
    FMU's own derivatives and outputs; fmpy validates the FMU."""
    from fmus.build import builtin_fmu

    path = builtin_fmu("hydraulic_servo", version)
    assert validate_fmu(str(path)) == []
    comp = MEComponent("p", path)
    comp.instantiate()
    comp.setup(0.0, 1.0)
    comp.enter_initialization()
    comp.exit_initialization()
    fmu = comp._fmu
    knowns = ["F_L", "x_v", "u", "xc_dot"]
    unknowns = ["der(F_L)", "der(x_v)", "F_f", "F_rod", "p_L", "p_1", "p_2", "q_L"]
    k_vr, u_vr = vrs(comp, *knowns), vrs(comp, *unknowns)
    get = fmu.getFloat64 if version == "3.0" else fmu.getReal
    put = fmu.setFloat64 if version == "3.0" else fmu.setReal

    def values(point: np.ndarray) -> np.ndarray:
        fmu.setContinuousStates((ctypes.c_double * 2)(*point[:2]), 2)
        put(k_vr[2:], list(point[2:]))
        return np.array(get(u_vr))

    for point in (np.array([500.0, 0.2, 0.1, 0.03]), np.array([-800.0, -0.5, -0.2, -0.004])):
        values(point)
        exact = np.array([directional(comp, u_vr, k_vr, list(e)) for e in np.eye(4)]).T
        steps = 1e-6 * np.maximum(np.abs(point), [1.0, 1e-3, 1e-3, 1e-4])
        central = np.column_stack([(values(point + h * e) - values(point - h * e)) / (2 * h)
                                   for h, e in zip(steps, np.eye(4))])
        values(point)
        for row, name in enumerate(unknowns):   # each row on its own scale (der(F_L) ~ 1e9, der(x_v) ~ 1e2)
            np.testing.assert_allclose(exact[row], central[row], rtol=1e-6, atol=1e-8 * np.abs(central[row]).max(),
                                       err_msg=name)
    comp.terminate()
    comp.free()
