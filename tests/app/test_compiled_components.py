"""Each compiled component (components/compiled/) against its plain Python reference on random inputs, its state
round trip, and its NativeStep's C function called through ctypes as a native kernel would call it.

The reference is the plain Python class: the same equations written readably (components/*.py). Byte-identical
outputs are required of every one: the observers discretise their model by the same closed form
(components.observer.zoh), which numba compiles for the compiled one.
"""
from __future__ import annotations

import ctypes
from decimal import Decimal, getcontext

import numpy as np
import pytest
from scipy.linalg import expm

from components.compiled.observer import SlidingModeObserverCompiled
from components.compiled.rbf_smc import RBFSlidingModeControllerCompiled
from components.compiled.reference import GaitReferenceCompiled, SineReferenceCompiled
from components.compiled.sensor import ForceSensorCompiled
from components.compiled.smc import SlidingModeControllerCompiled
from components.observer import SlidingModeObserver
from components.rbf_smc import RBFSlidingModeController
from components.reference import GaitReference, SineReference
from components.sensor import ForceSensor
from components.smc import SlidingModeController
from cosim.core.errors import ComponentError
from cosim.core.native import NativeStep

H = 1e-3
STEPS = 400
SCALES = {"F_rod": 300.0, "F_L": 300.0, "xc_dot": 0.02, "F_meas": 300.0, "u": 0.01, "F_hat": 50.0,
          "xv_hat": 1e-3, "xc_ddot": 1.0, "d_hat": 1e4, "F_d": 50.0, "F_d_dot": 1e3, "F_d_ddot": 1e4}
RIG_SENSOR = {"measure_load_force": False, "noise_std": 3.0, "bias": 0.5, "adc_bits": 16, "adc_range": 2000.0,
              "velocity_noise_std": 5e-4, "velocity_bias": 1e-4, "sample_period": 2e-3, "seed": 11}
# (Python reference, compiled variant, parameters, relative tolerance: 0 means byte for byte)
CASES = {
    "sensor_ideal": (ForceSensor, ForceSensorCompiled, {"measure_load_force": True}, 0.0),
    "sensor_rig": (ForceSensor, ForceSensorCompiled, RIG_SENSOR, 0.0),
    "sensor_coarse_adc": (ForceSensor, ForceSensorCompiled, {**RIG_SENSOR, "adc_bits": 6, "adc_range": 100.0}, 0.0),
    "observer": (SlidingModeObserver, SlidingModeObserverCompiled, {"eps1": 600.0, "eps2": 1e-7, "k1": 50.0,
                                                                     "k2": 1e-4}, 0.0),
    "observer_friction": (SlidingModeObserver, SlidingModeObserverCompiled,
                          {"eps3": 5e4, "F_c_hat": 80.0, "F_s_hat": 120.0, "b_hat": 1e4, "F0": 5.0}, 0.0),
    "smc": (SlidingModeController, SlidingModeControllerCompiled, {"c": 2000.0, "K": 5e6}, 0.0),
    "smc_layer": (SlidingModeController, SlidingModeControllerCompiled,
                  {"boundary_layer": 1e5, "use_acceleration": 1.0, "u_max": 1.0}, 0.0),
    "smc_delay": (SlidingModeController, SlidingModeControllerCompiled, {"delay": 1.0, "u_max": 1.0}, 0.0),
    "rbf_delay_scaled_leaky": (RBFSlidingModeController, RBFSlidingModeControllerCompiled,
                               {"delay": 1.0, "scale_tau": 0.05, "leakage": 20.0, "eta": 1e5, "momentum": 0.3,
                                "u_max": 1.0}, 0.0),
    "rbf": (RBFSlidingModeController, RBFSlidingModeControllerCompiled,
            {"eta": 1e5, "momentum": 0.3, "u_max": 1.0, "scale_edot": 5000.0}, 0.0),
    "rbf_9_nodes": (RBFSlidingModeController, RBFSlidingModeControllerCompiled,
                    {"n_nodes": 9, "width": 0.5, "eta": 3e4, "K_min": 2e5, "w0": -1e5, "boundary_layer": 2e4}, 0.0),
    "sine": (SineReference, SineReferenceCompiled, {"amplitude": 150.0, "frequency": 7.0, "phase": 0.3,
                                                    "offset": 20.0}, 0.0),
    "gait": (GaitReference, GaitReferenceCompiled, {"stride_period": 1.3, "cycle_phase": 0.2}, 0.0),
}


def _start(cls, params, inputs, start=0.0, stop=1.0):
    c = cls("c")
    c.set(params)
    c.setup(start, stop)
    c.enter_initialization()
    c.set(inputs)
    c.exit_initialization()
    return c


def _random_inputs(c, rng):
    return {n: float(rng.normal(0.0, SCALES[n])) for n in c.inputs()}


def _equal(a, b, rel, scale=None):
    """Byte for byte (rel = 0), else |a - b| <= rel * scale per output (scale: its largest magnitude so far: the
    observer's F_hat is a small difference of large terms)."""
    a, b = np.asarray(a), np.asarray(b)
    if rel == 0.0:
        return a.tobytes() == b.tobytes()
    return bool(np.all(np.abs(a - b) <= rel * (np.abs(a) if scale is None else scale)))


@pytest.mark.parametrize("case", CASES)
def test_the_compiled_component_gives_the_python_numbers(case):
    py_cls, compiled_cls, params, rel = CASES[case]
    rng = np.random.default_rng(5)
    first = _random_inputs(py_cls("x"), rng)
    py, cc = _start(py_cls, params, first), _start(compiled_cls, params, first)
    outputs = py.outputs()
    assert cc.outputs() == outputs and cc.inputs() == py.inputs()
    assert _equal(py.get(outputs), cc.get(outputs), rel)
    scale = np.zeros(len(outputs))
    for k in range(STEPS):
        inputs = _random_inputs(py, rng)
        for c in (py, cc):
            c.set(inputs)
            c.do_step(k * H, H)
        a, b = py.get(outputs), cc.get(outputs)
        scale = np.maximum(scale, np.abs(a))
        assert _equal(a, b, rel, scale), f"step {k}: {dict(zip(outputs, a))} != {dict(zip(outputs, b))}"
    assert scale.any()


def test_the_compiled_sensor_draws_the_python_sensor_noise_stream():
    """Noise only, no quantisation: F_meas - F and xc_dot_meas - xc_dot are the stream itself, for longer than one
    of the Python sensor's blocks of 4096 samples."""
    params = {"measure_load_force": True, "noise_std": 1.0, "velocity_noise_std": 1.0, "seed": 3}
    py = _start(ForceSensor, params, {}, stop=5.0)
    cc = _start(ForceSensorCompiled, params, {}, stop=5.0)
    drawn = [cc.get(["F_meas", "xc_dot_meas"])]      # the sample at the start; the step from t samples at t
    for k in range(5001):
        for c in (py, cc):
            c.do_step(k * H, H)
        a = cc.get(["F_meas", "xc_dot_meas"])
        assert a == py.get(["F_meas", "xc_dot_meas"])
        if k:
            drawn.append(a)
    rng = np.random.default_rng(3)
    expected = np.concatenate([rng.standard_normal((4096, 2)) for _ in range(2)])
    assert np.array_equal(np.array(drawn), expected[:5001])


def test_the_compiled_sensor_reports_noise_used_up_past_its_stop_time():
    cc = _start(ForceSensorCompiled, {}, {}, stop=0.01)
    with pytest.raises(ComponentError, match="noise drawn for the run is used up"):
        for k in range(10_000):
            cc.do_step(k * H, H)


def _expm_exact(M):
    """exp(M) of a small matrix by its Taylor series in 50-digit decimals (the reference for expm itself)."""
    getcontext().prec = 50
    A = [[Decimal(float(x)) for x in row] for row in M]
    n = len(A)
    E = [[Decimal(int(i == j)) for j in range(n)] for i in range(n)]
    term = [row[:] for row in E]
    for k in range(1, 80):
        term = [[sum(term[i][m] * A[m][j] for m in range(n)) / k for j in range(n)] for i in range(n)]
        E = [[E[i][j] + term[i][j] for j in range(n)] for i in range(n)]
    return np.array([[float(x) for x in row] for row in E])


@pytest.mark.parametrize("params", [{}, {"K_c": 0.0, "C_t": 0.0}, {"tau": 1.0 / 2024.1493333333333}],
                         ids=["paper", "no leakage", "eigenvalues 3e-5 apart"])
def test_the_closed_form_discretisation_is_the_matrix_exponential(params):
    """Phi and Gamma of Eq 16 (components.observer.zoh, in the compiled observer's state) against the exponential
    of the augmented system [[A h, B h], [0, 0]] (exact, and scipy's expm, which the Python observer called before
    the closed form), also where the two eigenvalues nearly meet (n3 = 1/tau) and without leakage (n3 = 0)."""
    from components.compiled import observer as o
    cc = _start(SlidingModeObserverCompiled, params, {})
    cc.do_step(0.0, H)
    s = cc._state
    n1, n3, tau = s[o.N1], s[o.N3], s[o.TAU]
    M = np.zeros((4, 4))
    M[:2, :2] = np.array([[-n3, n1], [0.0, -1.0 / tau]]) * H
    M[:2, 2:] = np.array([[0.0, 1.0], [1.0 / tau, 0.0]]) * H
    mine = np.array([[s[o.P11], s[o.P12], s[o.G11], s[o.G12]], [0.0, s[o.P22], s[o.G21], 0.0]])
    exact = _expm_exact(M)[:2]
    assert np.allclose(mine, exact, rtol=4e-16, atol=1e-16 * np.abs(exact).max())
    assert np.allclose(expm(M)[:2], exact, rtol=1e-11, atol=1e-11 * np.abs(exact).max())


@pytest.mark.parametrize("case", CASES)
def test_get_state_and_set_state_go_back_exactly(case):
    _, compiled_cls, params, _ = CASES[case]
    rng = np.random.default_rng(8)
    cc = _start(compiled_cls, params, _random_inputs(compiled_cls("x"), rng))
    for k in range(20):
        cc.set(_random_inputs(cc, rng))
        cc.do_step(k * H, H)
    saved = cc.get_state()
    later = [_random_inputs(cc, rng) for _ in range(30)]

    def run_on():
        rows = []
        for k, inputs in enumerate(later):
            cc.set(inputs)
            cc.do_step((20 + k) * H, H)
            rows.append(cc.get(cc.outputs()))
        return rows

    first = run_on()
    cc.set_state(saved)
    assert run_on() == first


def _native_run(ns: NativeStep, inputs_per_step):
    """Step through the C function at ns.address with the arrays of the NativeStep, as the kernel does."""
    fn = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_double, ctypes.c_double, ctypes.POINTER(ctypes.c_double),
                          ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double))(ns.address)
    ptr = [a.ctypes.data_as(ctypes.POINTER(ctypes.c_double)) for a in (ns.state, ns.inputs, ns.outputs)]
    rows = []
    for k, inputs in enumerate(inputs_per_step):
        ns.inputs[:] = [inputs[n] for n in ns.input_names]
        assert fn(k * H, H, *ptr) == 0
        rows.append(ns.outputs.tolist())
    return rows


@pytest.mark.parametrize("case", CASES)
def test_the_native_step_called_through_ctypes_gives_do_steps_numbers(case):
    _, compiled_cls, params, _ = CASES[case]
    rng = np.random.default_rng(13)
    first = _random_inputs(compiled_cls("x"), rng)
    inputs = [_random_inputs(compiled_cls("x"), rng) for _ in range(100)]
    native, python = _start(compiled_cls, params, first), _start(compiled_cls, params, first)
    ns = native.native_step()
    assert isinstance(ns, NativeStep) and ns.keep is not None
    assert ns.input_names == tuple(native.inputs()) and ns.output_names == tuple(native.outputs())
    for a in (ns.state, ns.inputs, ns.outputs):
        assert a.dtype == np.float64 and a.flags.c_contiguous
    assert ns.outputs.tolist() == python.get(python.outputs())      # valid after exit_initialization
    rows = []
    for k, x in enumerate(inputs):
        python.set(x)
        python.do_step(k * H, H)
        rows.append(python.get(python.outputs()))
    assert _native_run(ns, inputs) == rows
    assert native.get(native.outputs()) == rows[-1]                 # the Python contract sees the same arrays


def test_a_native_error_code_has_a_message():
    cc = _start(ForceSensorCompiled, {}, {}, stop=0.002)     # noise for one block of 4096 samples
    ns = cc.native_step()
    fn = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_double, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p,
                          ctypes.c_void_p)(ns.address)
    codes = {fn(k * H, H, ns.state.ctypes.data, ns.inputs.ctypes.data, ns.outputs.ctypes.data) for k in range(4100)}
    assert codes == {0, 2}
    assert "used up" in ns.error(2)


def test_a_parameter_set_during_the_run_reaches_the_compiled_step():
    """An event such as `set = { "reference.amplitude" = 100.0 }` changes what the next step computes, as in
    the Python reference; get reads it back."""
    py, cc = _start(SineReference, {}, {}), _start(SineReferenceCompiled, {}, {})
    for c in (py, cc):
        c.do_step(0.0, H)
        c.set({"amplitude": 100.0})
        c.do_step(0.05, H)
    assert cc.get(["F_d", "amplitude"]) == py.get(["F_d", "amplitude"]) and cc.get(["amplitude"]) == [100.0]


def test_contiguous_readers_and_writers_are_the_arrays_themselves():
    cc = _start(SlidingModeControllerCompiled, {}, {})
    buf, flush = cc.writer(["F_hat", "xv_hat"])
    buf[0], buf[1] = 12.0, 3e-4
    flush()
    assert cc.get(["F_hat", "xv_hat"]) == [12.0, 3e-4]
    buf, flush = cc.writer(["F_d", "F_hat"])               # not in declaration order: copied on flush
    buf[0], buf[1] = 1.0, 2.0
    flush()
    assert cc.get(["F_d", "F_hat"]) == [1.0, 2.0]
    out, fetch = cc.reader(["s", "u", "c"])                # an output pair out of order and a parameter
    cc.do_step(0.0, H)
    fetch()
    assert out == cc.get(["s", "u", "c"])
