"""The two paths of a CVODE model-exchange component (cosim.fmi.model_exchange): the right-hand side and step in C
(cosim.fmi.me_native, the native kernel calling the step) and Python callbacks into the FMU (cosim.fmi.me_solvers).
Both against exact solutions, FMI 2.0 and 3.0; the C path against the Python one within the integrator's tolerance;
the native kernel and the Python step, which call the same C step, alike to the bit."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import cosim.fmi.model_exchange as me
from cosim.core.experiment import Experiment
from cosim.core.system import System
from cosim.fmi.model_exchange import MEComponent
from cosim.master.execution import Execution

from .test_me_integrator import bounce_times, feedback_exact, feedback_pair

VERSIONS = ["2.0", "3.0"]
PATHS = ["c", "python"]


def run(system: System, stop: float, step: float, native: bool = True, **options):
    ex = Execution(system, Experiment(stop=stop, step=step, native=native, **options))
    df = ex.run()
    return df, ex.result.notes


def vdp_reference():
    return solve_ivp(lambda t, x: [x[1], (1 - x[0] ** 2) * x[1] - x[0]], (0, 10.0), [2.0, 0.0], method="DOP853",
                     rtol=1e-12, atol=1e-14, dense_output=True)


@pytest.mark.parametrize("version", VERSIONS)
def test_both_paths_against_exact_solutions_and_each_other(me_only, monkeypatch, version):
    """Dahlquist (exp(-t)), Van der Pol (solve_ivp at rtol 1e-12) and the bouncing ball (its exact bounce times)
    at 10 ms: each path within the tolerance of the exact answer, the two within it of each other; the notes
    say which path each took."""
    ref = vdp_reference()
    results = {}
    for which in PATHS:
        if which == "python":   # as without a compiler (conftest.me_path)
            monkeypatch.setattr(me, "library", lambda: "no compiler (test)")
        system = System()
        system.add(MEComponent("d", me_only("dahlquist", version), rtol=1e-6))
        system.add(MEComponent("v", me_only("van_der_pol", version), rtol=1e-6))
        ball = MEComponent("b", me_only("bouncing_ball", version), rtol=1e-6)
        system.add(ball)
        df, notes = run(system, 3.0, 0.01)
        t = df["time"].to_numpy()
        assert abs(df["d.x"].iloc[-1] / math.exp(-3.0) - 1) < 1e-5, which
        assert np.abs(df["v.x0"].to_numpy() - ref.sol(t)[0]).max() < 1e-4, which
        bounces = [te for te, kind in ball.event_log if kind == "state"]
        exact = bounce_times()
        assert len(bounces) == len(exact) and np.abs(np.array(bounces) - exact).max() < 1e-6, which
        results[which] = df
        said = [n for n in notes if n.startswith("model exchange v:")]
        assert said and ("right-hand side and step in C (me_native.c), the step a NativeStep of the native kernel"
                         if which == "c" else "a Python callback into the FMU's C functions (the C path is "
                         "unavailable: no compiler (test))") in said[0], said
    for column in ("d.x", "v.x0", "v.x1", "b.h"):
        a, b = results["c"][column].to_numpy(), results["python"][column].to_numpy()
        assert np.abs(a - b).max() < 1e-5, column
    assert (results["c"]["b.bounces"] == results["python"]["b.bounces"]).all()


@pytest.mark.parametrize("version", VERSIONS)
def test_the_kernel_and_the_python_step_run_the_same_c_step(me_only, version):
    """A feedback pair of state_space FMUs (held inputs the kernel writes into the C step) and the bouncing ball
    (state events handled in Python from inside a kernel run): the native kernel and the Python step give the
    same numbers to the bit, and those are the exact solution's within the coupling error."""
    frames = {}
    for native in (True, False):
        system = feedback_pair(me_only("state_space", version), "zoh")
        system.add(MEComponent("ball", me_only("bouncing_ball", version)))
        df, notes = run(system, 2.0, 1e-3, native=native)
        frames[native] = df
        kernel = "the step a NativeStep of the native kernel" if native else "the step called from the Python step"
        assert all(kernel in n for n in notes if n.startswith("model exchange")), notes
    assert frames[True].equals(frames[False])
    last = frames[True].iloc[-1]
    assert np.abs(np.array([last["a.y1"], last["b.y1"]]) - feedback_exact(2.0)).max() < 5e-3


def test_what_takes_the_python_callbacks_is_said(me_only):
    """The scipy solvers run as Python callbacks; linear inputs (set at every right-hand side, in C) keep the step
    out of the kernel, which moves no slopes into a native step; the notes say so."""
    system = feedback_pair(me_only("state_space", "2.0"), "linear")
    system.add(MEComponent("s", me_only("dahlquist", "2.0"), solver="LSODA"))
    _, notes = run(system, 0.05, 0.01)
    said = {n.split(":")[0]: n for n in notes if n.startswith("model exchange")}
    assert said["model exchange a"].endswith("its right-hand side and step in C (me_native.c), the step called back "
                                             "from the native kernel (linear inputs: the kernel moves no slopes into "
                                             "a native step)")
    assert said["model exchange s"].endswith("(the scipy solver LSODA calls Python)")


@pytest.mark.parametrize("version", VERSIONS)
def test_linear_inputs_in_c_and_in_python_callbacks_agree(me_only, monkeypatch, version):
    """The feedback pair with linear inputs (u = u(t0) + du (t - t0) set at every evaluation): the C path and the
    Python callbacks within the tolerance of each other, both within the coupling error of expm at 2 s."""
    ends = {}
    for which in PATHS:
        if which == "python":
            monkeypatch.setattr(me, "library", lambda: "no compiler (test)")
        df, _ = run(feedback_pair(me_only("state_space", version), "linear", rtol=1e-8), 2.0, 5e-3)
        last = df.iloc[-1]
        ends[which] = np.array([last["a.y1"], last["b.y1"]])
        assert np.abs(ends[which] - feedback_exact(2.0)).max() < 1e-4, which
    assert np.abs(ends["c"] - ends["python"]).max() < 1e-7


@pytest.mark.parametrize("native", [True, False])
def test_an_fmu_failing_inside_the_c_right_hand_side_is_named(build_test_fmu, tmp_path, me_path, native):
    """The crasher (mode 5: Error from fail_time on) as model exchange: the failing FMI call, its status and the
    FMU's log in the error, alike from the kernel, the Python step and the Python callbacks."""
    from cosim.core.errors import ComponentError
    from patched_fmus import strip_co_simulation

    fmu = strip_co_simulation(build_test_fmu("crasher", "2.0"), tmp_path / "crasher_me.fmu")
    system = System()
    system.add(MEComponent("c", fmu, parameters={"mode": 5, "fail_time": 0.05}))
    with pytest.raises(ComponentError, match=r"component 'c': fmi2GetDerivatives returned Error; FMU log: \[Error\] "
                                             r"crasher: error at t = .* at t = 0.02 s \(step 2 of 10\)"):
        run(system, 0.1, 0.01, native=native)


def test_a_kept_system_run_again_holds_only_its_last_binding(me_only):
    """A sweep's kept system (instantiated once, reset before each run) binds the C step again each run: the same
    numbers every run, and the C step holds the arrays of its last binding only, not one set more per run."""
    system = feedback_pair(me_only("state_space", "3.0"), "zoh")
    for c in system.components:
        c.instantiate()
    try:
        frames, held = [], []
        for _ in range(3):
            frames.append(Execution(system, Experiment(stop=0.2, step=1e-3), reuse=True).run())
            held.append([len(c._native.keep) + len(getattr(c._native, "bound", [])) for c in system.components])
            for c in system.components:
                c.reset()
            system.component("a").set({"x1_0": 1.0})   # its parameter again, as a sweep's reset applies it
        assert all(f.equals(frames[0]) for f in frames[1:])
        assert held[0] == held[1] == held[2]
    finally:
        for c in system.components:
            c.free()
