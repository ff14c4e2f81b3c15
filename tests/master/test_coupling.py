"""Iterative coupling ([experiment.coupling]) against analytic solutions, and its rollback through FMU state.

The algebraic loop of tests/loop_comps.py, y1 = a u1 + sin(3 t), y2 = c u2 + d with u1 = y2, u2 = y1, has the
exact solution y1 = (a d + sin(3 t)) / (1 - a c) at every instant: iterated, every step meets it to the
tolerance; plain, the loop lags one step (y1(t+h) = a y2(t) + sin(3 (t+h)) with Gauss-Seidel).
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import reference_plant as ref
from app.test_plant_coupled import AMPLITUDE, FREQUENCY, SineCommand, max_errors
from cosim.core.coupling_settings import Coupling
from cosim.core.errors import ComponentError, ConfigError, SimulationTerminated
from cosim.core.experiment import Experiment
from cosim.core.system import System
from cosim.fmi.cosimulation import FMUComponent
from cosim.formats.load import load_scenario
from cosim.master.execution import Execution
from fmus.build import builtin_fmu
from loop_comps import Affine, Held, Replay, StatelessAffine
from paths import TESTS
from pycomps import Constant, Gain

D = 0.5
STOP, STEP = 1.0, 0.01
COSIM = str(Path(sys.executable).parent / "cosim")


def loop(a: float, c: float, first=Affine) -> System:
    system = System()
    p = system.add(first("p"))
    q = system.add(Affine("q"))
    p.a, p.amplitude, q.a, q.b = a, 1.0, c, D
    system.connect("p.y", "q.u")
    system.connect("q.y", "p.u")
    return system


def execution(system: System, algorithm: str = "gauss-seidel", coupling: Coupling | None = None,
              **options) -> Execution:
    return Execution(system, Experiment(0.0, STOP, STEP, algorithm, coupling=coupling), **options)


def exact(t: np.ndarray, a: float, c: float) -> np.ndarray:
    return (a * D + np.sin(3.0 * t)) / (1.0 - a * c)


def iterations_per_step(ex: Execution) -> float:
    lp = ex.algorithm.iterated.loops[0]
    return lp.iterations / lp.steps


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("acceleration", ["none", "aitken", "iqn-ils"])
def test_iterated_loop_is_solved_at_every_step(algorithm: str, acceleration: str) -> None:
    a, c = 0.5, 0.8
    system = loop(a, c)
    ex = execution(system, algorithm, Coupling(tolerance=1e-10, acceleration=acceleration, max_iterations=100))
    df = ex.run()
    t, y1 = df["time"].to_numpy()[1:], df["p.y"].to_numpy()[1:]   # row 0: the initial outputs, not a step
    np.testing.assert_allclose(y1, exact(t, a, c), rtol=0, atol=1e-9)
    np.testing.assert_allclose(df["q.y"].to_numpy()[1:], c * y1 + D, rtol=0, atol=1e-9)
    assert system.component("p").steps == round(STOP / STEP)     # every rejected try was rolled back
    assert any("iterations per step" in n for n in ex.result.notes)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_plain_loop_lags_one_step(algorithm: str) -> None:
    a, c = 0.5, 0.8
    df = execution(loop(a, c), algorithm).run()
    t, y1, y2 = (df[k].to_numpy() for k in ("time", "p.y", "q.y"))
    if algorithm == "gauss-seidel":    # p first: it sees y2 of the step before, q the fresh y1
        np.testing.assert_allclose(y1[1:], a * y2[:-1] + np.sin(3.0 * t[1:]), rtol=0, atol=1e-14)
        np.testing.assert_allclose(y2[1:], c * y1[1:] + D, rtol=0, atol=1e-14)
    else:                              # both see the other's output of the step before
        np.testing.assert_allclose(y2[1:], c * y1[:-1] + D, rtol=0, atol=1e-14)
    assert np.abs(y1[1:] - exact(t[1:], a, c)).max() > 0.01


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_acceleration_needs_fewer_iterations_on_a_slow_loop(algorithm: str) -> None:
    """|a c| = 0.891: plain fixed point contracts slowly (about 100 iterations to 1e-9); Aitken and IQN-ILS
    need a few."""
    a, c = 0.9, 0.99
    counts = {}
    for acceleration in ("none", "aitken", "iqn-ils"):
        ex = execution(loop(a, c), algorithm, Coupling(acceleration=acceleration, max_iterations=500))
        df = ex.run()
        t = df["time"].to_numpy()[1:]
        np.testing.assert_allclose(df["p.y"].to_numpy()[1:], exact(t, a, c), rtol=1e-6, atol=0)
        counts[acceleration] = iterations_per_step(ex)
    assert counts["none"] > 50
    assert counts["iqn-ils"] < 5 and counts["aitken"] < (5 if algorithm == "gauss-seidel" else 10), counts


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_iqn_ils_solves_a_loop_where_plain_iteration_diverges(algorithm: str) -> None:
    a, c = -2.0, 0.8     # |a c| = 1.6 > 1
    with pytest.raises(ComponentError, match=r"loop p -> q -> p did not converge at t = 0 s"):
        execution(loop(a, c), algorithm, Coupling(acceleration="none")).run()
    ex = execution(loop(a, c), algorithm, Coupling(acceleration="iqn-ils"))
    df = ex.run()
    t = df["time"].to_numpy()[1:]
    np.testing.assert_allclose(df["p.y"].to_numpy()[1:], exact(t, a, c), rtol=0, atol=1e-8)
    assert iterations_per_step(ex) < 5


def test_nonconvergence_fails_naming_the_loop_time_and_residual() -> None:
    with pytest.raises(ComponentError) as info:
        execution(loop(0.9, 0.99), coupling=Coupling(acceleration="none", max_iterations=3)).run()
    msg = str(info.value)
    assert msg.startswith("iterative coupling of the loop p -> q -> p did not converge at t = 0 s: after 3 "
                          "iterations the residual of q.y -> p.u is ")
    assert "tolerance 1e-09" in msg and "on_nonconvergence = 'warn'" in msg
    assert info.value.time == 0.0


def test_nonconvergence_warns_with_a_count() -> None:
    ex = execution(loop(0.9, 0.99), coupling=Coupling(acceleration="none", max_iterations=3,
                                                      on_nonconvergence="warn"))
    df = ex.run()
    assert len(df) == round(STOP / STEP) + 1
    note = [n for n in ex.result.notes if "did not converge" in n]
    assert len(note) == 1
    assert note[0].startswith("iterative coupling, loop p -> q -> p: 100 of 100 steps did not converge in 3 iterations")


def test_cli_run_fails_with_the_loop_and_keeps_the_rows(tmp_path: Path) -> None:
    scenario = tmp_path / "loop.toml"
    scenario.write_text(_scenario("max_iterations = 3\nacceleration = \"none\"\n", a=0.9, c=0.99))
    out = subprocess.run([COSIM, "run", str(scenario), "-o", str(tmp_path / "loop.csv")], capture_output=True,
                         text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert out.returncode == 1, out.stderr
    assert "iterative coupling of the loop p -> q -> p did not converge at t = 0 s" in out.stderr
    assert "Traceback" not in out.stderr and "1 row computed before the failure is in" in out.stderr
    scenario.write_text(_scenario('max_iterations = 3\nacceleration = "none"\non_nonconvergence = "warn"\n',
                                  a=0.9, c=0.99))
    out = subprocess.run([COSIM, "run", str(scenario), "-o", str(tmp_path / "loop.csv")], capture_output=True,
                         text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert out.returncode == 0, out.stderr
    assert "iterative coupling, loop p -> q -> p: 10 of 10 steps did not converge in 3 iterations" in out.stdout + out.stderr
    assert len((tmp_path / "loop.csv").read_text().splitlines()) == 12


def _scenario(coupling: str, a: float = 0.5, c: float = 0.8, cls: str = "Affine", algorithm: str = "gauss-seidel") -> str:
    comps = TESTS / "loop_comps.py"
    return f"""
connections = ["p.y -> q.u", "q.y -> p.u"]
[experiment]
stop = 0.1
step = 0.01
algorithm = "{algorithm}"
[experiment.coupling]
{coupling}
[components.p]
class = "{comps}:{cls}"
parameters = {{ a = {a}, amplitude = 1.0 }}
[components.q]
class = "{comps}:Affine"
parameters = {{ a = {c}, b = {D} }}
"""


# rollback leaves no trace ---------------------------------------------------------------------------------
def _csv(system: System, tmp_path: Path, name: str, coupling: Coupling | None) -> tuple[bytes, Execution]:
    path = tmp_path / f"{name}.csv"
    ex = execution(system, coupling=coupling, csv=path)
    ex.execute()
    return path.read_bytes(), ex


def test_iterated_run_without_a_loop_is_the_plain_run(tmp_path: Path) -> None:
    def chain() -> System:
        system = System()
        system.add(Constant("src"))
        system.add(Gain("g"))
        system.connect("src.y", "g.u")
        return system

    plain, _ = _csv(chain(), tmp_path, "plain", None)
    iterated, ex = _csv(chain(), tmp_path, "iterated", Coupling())
    assert iterated == plain
    assert any("no loop" in n and "nothing to iterate" in n for n in ex.result.notes)


def test_iterated_run_of_a_consistent_loop_is_the_plain_run(tmp_path: Path) -> None:
    """p -> h -> p where h holds its output: the first try of every step is already consistent, so the iterated
    run (which saves and checks every step) writes the plain run's CSV byte for byte."""
    def consistent() -> System:
        system = System()
        p = system.add(Affine("p"))
        system.add(Held("h"))
        p.amplitude = 1.0
        system.connect("p.y", "h.u")
        system.connect("h.y", "p.u")
        return system

    plain, _ = _csv(consistent(), tmp_path, "plain", None)
    iterated, ex = _csv(consistent(), tmp_path, "iterated", Coupling(acceleration="iqn-ils"))
    assert iterated == plain
    lp = ex.algorithm.iterated.loops[0]
    assert lp.steps == round(STOP / STEP) and lp.iterations == lp.steps


# FMUs on the loop -----------------------------------------------------------------------------------------
def plant(version: str = "2.0", replay: dict | None = None) -> System:
    """The valve + shank pair of tests/app/test_plant_coupled.py; with `replay`, each FMU alone, its inputs
    played back from a recorded run."""
    system = System()
    shank = FMUComponent("shank", builtin_fmu("shank", version), parameters=ref.shank_defaults())
    valve = FMUComponent("hydraulic_servo", builtin_fmu("hydraulic_servo", version),
                         parameters=ref.hydraulic_defaults())
    if replay is None:
        system.add(SineCommand())
    system.add(shank)
    system.add(valve)
    if replay is None:
        system.order = ["shank", "hydraulic_servo"]
        system.connect("command.u", "hydraulic_servo.u")
        system.connect("hydraulic_servo.F_rod", "shank.F_cyl")
        system.connect("shank.xc_dot", "hydraulic_servo.xc_dot")
        return system
    for name, values in replay.items():
        system.add(Replay(name.replace(".", "_"), values, 1e-3))
        system.connect(f"{name.replace('.', '_')}.y", name)
    return system


PLANT_SIGNALS = ["shank.phi", "shank.xc_dot", "shank.F_cyl", "hydraulic_servo.F_L", "hydraulic_servo.F_rod",
                 "hydraulic_servo.u", "hydraulic_servo.xc_dot"]


def run_plant(system: System, coupling: Coupling | None, stop: float = 0.2, approximation: str = "zoh",
              record=PLANT_SIGNALS):
    ex = Execution(system, Experiment(0.0, stop, 1e-3, "gauss-seidel", input_approximation=approximation,
                                      coupling=coupling), record=record)
    return ex.run(), ex


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_fmu_pair_iterates_through_fmu_state(version: str) -> None:
    """Iterated, the force the shank receives over each step is the valve's force at its end (to the tolerance);
    plain Gauss-Seidel hands it on one step late. Each FMU alone, driven by the inputs the iterated run gave it,
    repeats that run bit for bit: the rejected tries left nothing in the FMU states."""
    df, ex = run_plant(plant(version), Coupling(tolerance=1e-10))
    F_rod, F_cyl = df["hydraulic_servo.F_rod"].to_numpy(), df["shank.F_cyl"].to_numpy()
    peak = np.abs(F_rod).max()
    assert peak > 100.0
    assert np.abs(F_cyl[1:] - F_rod[1:]).max() <= 1e-10 * peak
    assert iterations_per_step(ex) > 1.5          # it did iterate (and roll back)
    plain, _ = run_plant(plant(version), None)
    assert np.abs(plain["shank.F_cyl"].to_numpy()[1:] - plain["hydraulic_servo.F_rod"].to_numpy()[:-1]).max() == 0.0
    assert np.abs(plain["shank.F_cyl"].to_numpy()[1:] - plain["hydraulic_servo.F_rod"].to_numpy()[1:]).max() > 1.0

    replay = {"shank.F_cyl": F_cyl, "hydraulic_servo.u": df["hydraulic_servo.u"].to_numpy(),
              "hydraulic_servo.xc_dot": df["hydraulic_servo.xc_dot"].to_numpy()}
    alone, _ = run_plant(plant(version, replay), None, record=["shank.phi", "hydraulic_servo.F_L"])
    np.testing.assert_array_equal(alone["shank.phi"].to_numpy(), df["shank.phi"].to_numpy())
    np.testing.assert_array_equal(alone["hydraulic_servo.F_L"].to_numpy(), df["hydraulic_servo.F_L"].to_numpy())


def test_iterated_linear_coupling_of_the_plant_against_the_monolithic_solve() -> None:
    """Iterated Gauss-Seidel with linear input interpolation at 1 ms: the force error against the monolithic
    plant (docs/model.md, measured 0.17 N) is below plain Gauss-Seidel with zero-order hold at 0.1 ms (0.44 N)."""
    reference = ref.solve_monolithic(ref.sine_command(AMPLITUDE, FREQUENCY), np.linspace(0.0, 1.0, 10001))
    df, _ = run_plant(plant(), Coupling(), stop=1.0, approximation="linear",
                      record=["shank.phi", "hydraulic_servo.F_L"])
    err = max_errors(df, reference)
    assert err["hydraulic_servo.F_L"] < 0.25 and err["shank.phi"] < 8e-5, err
    plain, _ = run_plant(plant(), None, stop=1.0, approximation="linear", record=["shank.phi", "hydraulic_servo.F_L"])
    assert err["hydraulic_servo.F_L"] < 0.7 * max_errors(plain, reference)["hydraulic_servo.F_L"]


# validation -----------------------------------------------------------------------------------------------
def test_validate_refuses_a_loop_component_without_state() -> None:
    ex = execution(loop(0.5, 0.8, first=StatelessAffine), coupling=Coupling())
    with pytest.raises(ConfigError, match=r"iterative coupling \(\[experiment.coupling\] iterate = true\) needs "
                                          r"every component involved to save and restore its state; 'p' cannot"):
        ex.validate()
    execution(loop(0.5, 0.8, first=StatelessAffine), coupling=Coupling(iterate=False)).validate()


def test_cli_validate_names_the_component_without_state(tmp_path: Path) -> None:
    scenario = tmp_path / "loop.toml"
    scenario.write_text(_scenario("iterate = true", cls="StatelessAffine"))
    out = subprocess.run([COSIM, "validate", str(scenario)], capture_output=True, text=True, timeout=120,
                         stdin=subprocess.DEVNULL)
    assert out.returncode == 2
    assert "'p' cannot (canGetAndSetFMUstate is false)" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.parametrize("text, message", [
    ("max_iteration = 5", r"\[experiment.coupling\]: unknown key 'max_iteration' \(did you mean 'max_iterations'"),
    ('tolerance = "1e-9"', r"\[experiment.coupling\] tolerance must be a positive number, not '1e-9'"),
    ("tolerance = -1e-9", r"\[experiment.coupling\] tolerance must be a positive number"),
    ("max_iterations = 0", r"\[experiment.coupling\] max_iterations must be a whole number >= 1, not 0"),
    ("max_iterations = 2.5", r"\[experiment.coupling\] max_iterations must be a whole number >= 1, not 2.5"),
    ('acceleration = "aitkin"', r"acceleration 'aitkin' is not one of 'none', 'aitken', 'iqn-ils' \(did you mean 'aitken'\?\)"),
    ('on_nonconvergence = "warning"', r"on_nonconvergence 'warning' is not 'fail' or 'warn'"),
    ("iterate = 1", r"\[experiment.coupling\] iterate must be true or false, not 1"),
])
def test_bad_coupling_settings_are_named(tmp_path: Path, text: str, message: str) -> None:
    scenario = tmp_path / "loop.toml"
    scenario.write_text(_scenario(text))
    with pytest.raises(ConfigError, match=message) as info:
        load_scenario(scenario)
    assert str(info.value).startswith(str(scenario))


def test_scenario_coupling_reaches_the_run(tmp_path: Path) -> None:
    scenario = tmp_path / "loop.toml"
    scenario.write_text(_scenario('max_iterations = 50\ntolerance = 1e-10\nacceleration = "iqn-ils"',
                                  algorithm="jacobi"))
    sc = load_scenario(scenario)
    assert sc.experiment.coupling == Coupling(max_iterations=50, tolerance=1e-10, acceleration="iqn-ils")
    df = sc.execution(csv=False).run()
    t = df["time"].to_numpy()[1:]
    np.testing.assert_allclose(df["p.y"].to_numpy()[1:], exact(t, 0.5, 0.8), rtol=0, atol=1e-9)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_interpreted_iterated_step_equals_the_compiled_one(algorithm: str) -> None:
    """cosim --debug runs the loops' tries through step.py: the same numbers as the compiled tries."""
    runs = []
    for debug in (False, True):
        ex = Execution(plant(), Experiment(0.0, 0.1, 1e-3, algorithm, input_approximation="linear",
                                           coupling=Coupling(acceleration="iqn-ils")), record=PLANT_SIGNALS,
                       debug=debug)
        runs.append(ex.run())
    np.testing.assert_array_equal(runs[0].to_numpy(), runs[1].to_numpy())


def test_multirate_loop_iterates_only_when_both_sides_step() -> None:
    """q steps every second base step: in between, p steps once against q's held output (nothing to iterate)."""
    a, c = 0.5, 0.8
    system = System()
    p = system.add(Affine("p"))
    q = system.add(Affine("q"), step_multiplier=2)
    p.a, p.amplitude, q.a, q.b = a, 1.0, c, D
    system.connect("p.y", "q.u")
    system.connect("q.y", "p.u")
    ex = execution(system, coupling=Coupling())
    df = ex.run()
    lp = ex.algorithm.iterated.loops[0]
    assert lp.steps == round(STOP / STEP) // 2
    t, y1, y2 = (df[k].to_numpy() for k in ("time", "p.y", "q.y"))
    odd = np.arange(2, len(t), 2)          # rows after a step where only p stepped (k = 1, 3, ...)
    np.testing.assert_allclose(y1[odd], a * y2[odd] + np.sin(3.0 * t[odd]), rtol=0, atol=1e-14)
    np.testing.assert_array_equal(y2[odd], y2[odd - 1])


def test_coupling_survives_the_ssp_round_trip(tmp_path: Path) -> None:
    from cosim.formats.ssp_import import export_ssp, load_ssp

    scenario = tmp_path / "pair.toml"
    scenario.write_text(f"""
connections = ["plant.F_rod -> shank.F_cyl", "shank.xc_dot -> plant.xc_dot"]
[experiment]
start = 0.0
stop = 0.05
step = 1e-3
[experiment.coupling]
max_iterations = 7
tolerance = 1e-8
acceleration = "iqn-ils"
on_nonconvergence = "warn"
[components.plant]
config = "{ref.ROOT / 'components' / 'hydraulic_servo.toml'}"
[components.shank]
config = "{ref.ROOT / 'components' / 'shank.toml'}"
""")
    original = load_scenario(scenario)
    imported = load_ssp(export_ssp(original, tmp_path / "pair.ssp"))
    assert imported.experiment.coupling == original.experiment.coupling == Coupling(
        max_iterations=7, tolerance=1e-8, acceleration="iqn-ils", on_nonconvergence="warn")
    plain = tmp_path / "plain.toml"
    plain.write_text(scenario.read_text().split("[experiment.coupling]")[0] + "[components.plant]" +
                     scenario.read_text().split("[components.plant]")[1])
    assert load_ssp(export_ssp(load_scenario(plain), tmp_path / "plain.ssp")).experiment.coupling is None


class CountingAffine(Affine):
    """An Affine that counts the states it hands out and gets back to free (in the class: a restored state
    would bring back the instance's own counters)."""

    taken: list[int] = []
    freed: list[int] = []

    def get_state(self):
        state = super().get_state()
        CountingAffine.taken.append(id(state))
        return state

    def free_state(self, state) -> None:
        CountingAffine.freed.append(id(state))


@pytest.mark.parametrize("fail", [False, True])
def test_every_saved_state_is_freed_at_the_end(fail: bool) -> None:
    CountingAffine.taken, CountingAffine.freed = [], []
    coupling = Coupling(acceleration="none", max_iterations=3) if fail else Coupling()
    ex = execution(loop(0.9, 0.99, first=CountingAffine), coupling=coupling)
    if fail:
        with pytest.raises(ComponentError):
            ex.run()
    else:
        ex.run()
    # one state per macro step (the failing run fails in its first), and the reset point taken at instantiation
    assert len(CountingAffine.taken) == 1 + (1 if fail else round(STOP / STEP))
    assert sorted(CountingAffine.taken) == sorted(CountingAffine.freed)


class EndsOnFirstCall(Affine):
    """Asks to end the simulation in its first do_step ever (counted in the class: a restore cannot undo it)."""

    calls = 0

    def do_step(self, t: float, h: float) -> None:
        super().do_step(t, h)
        EndsOnFirstCall.calls += 1
        if EndsOnFirstCall.calls == 1:
            raise SimulationTerminated("p: done", component="p")


def test_a_request_to_end_from_a_rejected_try_is_rolled_back() -> None:
    """The first try of step 0 starts from inconsistent inputs and is rejected: its request to end the run goes
    with it. Without iteration the same request ends the run after one step."""
    EndsOnFirstCall.calls = 0
    ex = execution(loop(0.5, 0.8, first=EndsOnFirstCall), coupling=Coupling())
    df = ex.run()
    assert ex.result.terminated is None and len(df) == round(STOP / STEP) + 1
    EndsOnFirstCall.calls = 0
    ex = execution(loop(0.5, 0.8, first=EndsOnFirstCall))
    df = ex.run()
    assert ex.result.terminated is not None and len(df) == 2


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_components_outside_the_loop_step_once_in_the_plain_order(algorithm: str) -> None:
    """src -> (p <-> q) -> g: src and g step once. Gauss-Seidel: the loop sees src at the end of the step and g
    the loop's converged output; Jacobi: both see the values at the start of the step, as in a plain step."""
    a, c = 0.5, 0.8
    system = loop(a, c)
    src = system.add(Affine("src"))
    g = system.add(Gain("g"))
    src.a, src.amplitude, src.omega, g.k = 0.0, 1.0, 5.0, 2.0
    system.connect("src.y", "p.v")
    system.connect("p.y", "g.u")
    df = execution(system, algorithm, Coupling(tolerance=1e-12, acceleration="iqn-ils")).run()
    t, y1, gy = (df[k].to_numpy() for k in ("time", "p.y", "g.y"))
    v = np.sin(5.0 * (t[1:] if algorithm == "gauss-seidel" else t[:-1]))
    np.testing.assert_allclose(y1[1:], exact(t[1:], a, c) + v / (1 - a * c), rtol=0, atol=1e-10)
    np.testing.assert_array_equal(gy[1:], 2.0 * (y1[1:] if algorithm == "gauss-seidel" else y1[:-1]))
    assert system.component("src").steps == round(STOP / STEP)
