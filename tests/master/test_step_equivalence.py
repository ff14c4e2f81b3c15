"""The interpreted step (`Execution(debug=True)`, `cosim --debug run`) and the compiled step run one plan: their
CSVs are equal byte for byte, for every algorithm and option.

The system exercises each kind of plan entry: an FMI 2.0 and an FMI 3.0 FMU (fast calls), a Python component,
a feedback loop (Gauss-Seidel order), a connection with gain and offset, linear input approximation (derivative
writers), a component stepping every second base step (multi-rate) and scheduled events (a set and a ramp).
"""
from __future__ import annotations

import itertools
import linecache
import traceback

import pytest
from pycomps import Faulty, Gain

from cosim.core.errors import ComponentError
from cosim.core.experiment import Experiment
from cosim.core.system import System
from cosim.fmi.cosimulation import FMUComponent
from cosim.master.execution import Execution
from cosim.master.manipulators import Event

CASES = list(itertools.product(("gauss-seidel", "jacobi"), ("zoh", "linear"), (1, 2), (False, True)))


def _system(build_test_fmu, multiplier: int) -> System:
    system = System()
    system.add(FMUComponent("a", build_test_fmu("first_order_lag", "2.0"),
                            parameters={"T": 0.05, "K": 1.0, "y0": 1.0, "n_substeps": 4}))
    system.add(FMUComponent("b", build_test_fmu("first_order_lag", "3.0"),
                            parameters={"T": 0.02, "K": -0.8, "n_substeps": 4}), step_multiplier=multiplier)
    system.add(Gain("g"))
    system.connect("b.y", "a.u")
    system.connect("a.y", "g.u", gain=2.5, offset=-0.25)
    system.connect("g.y", "b.u")
    return system


def _csv(build_test_fmu, tmp_path, algorithm, approximation, multiplier, events, debug) -> bytes:
    experiment = Experiment(start=0.0, stop=0.2, step=0.01, algorithm=algorithm, input_approximation=approximation)
    schedule = [Event(0.05, {"g.k": 1.5}), Event(0.1, {"g.k": 0.5}, duration=0.04)] if events else []
    csv = tmp_path / f"{'interpreted' if debug else 'compiled'}.csv"
    Execution(_system(build_test_fmu, multiplier), experiment, csv=csv, events=schedule, keep=False,
              debug=debug).run()
    return csv.read_bytes()


@pytest.mark.parametrize("algorithm, approximation, multiplier, events", CASES,
                         ids=[f"{a}-{x}-x{m}{'-events' if e else ''}" for a, x, m, e in CASES])
def test_interpreted_and_compiled_steps_write_the_same_bytes(build_test_fmu, tmp_path, algorithm, approximation,
                                                            multiplier, events):
    compiled = _csv(build_test_fmu, tmp_path, algorithm, approximation, multiplier, events, debug=False)
    interpreted = _csv(build_test_fmu, tmp_path, algorithm, approximation, multiplier, events, debug=True)
    assert compiled.count(b"\n") == 22            # header + t = 0 .. 0.2 s
    assert interpreted == compiled


@pytest.mark.parametrize("debug", [False, True])
def test_each_form_is_the_one_that_runs_and_its_traceback_shows_the_line(debug):
    """A component error raised inside the step: its traceback passes through the generated step (its source
    registered with linecache, so the line shows) or through cosim/master/step.py under debug."""
    system = System()
    system.add(Faulty("f"), step_multiplier=1)
    with pytest.raises(ComponentError, match="the model diverged") as info:
        Execution(system, Experiment(start=0.0, stop=1.0, step=0.1), debug=debug).run()
    frames = traceback.extract_tb(info.value.__cause__.__traceback__)
    files = [f.filename for f in frames]
    if debug:
        assert any(f.replace("\\", "/").endswith("cosim/master/step.py") for f in files), files
        assert not any(f.startswith("<cosim-step") for f in files), files
    else:
        generated = [f for f in frames if f.filename.startswith("<cosim-step")]
        assert generated, files
        assert linecache.getline(generated[0].filename, generated[0].lineno).strip() == generated[0].line != ""


def test_the_cli_debug_run_writes_the_same_csv(tmp_path):
    """`cosim --debug run` selects the interpreted step; `cosim run` the compiled one."""
    from cosim.cli import main
    from paths import ROOT

    scenario = ROOT / "scenarios" / "paper_smc_2hz.toml"
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["run", str(scenario), "-o", str(a), "--quiet", "--stop-time", "0.2"]) == 0
    assert main(["--debug", "run", str(scenario), "-o", str(b), "--quiet", "--stop-time", "0.2"]) == 0
    assert a.read_bytes() == b.read_bytes()
