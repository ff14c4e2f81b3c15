"""Model exchange: the FMU's DefaultExperiment tolerance is the integrator's when the scenario gives none."""
from __future__ import annotations

import re
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.fmi.model_exchange import MEComponent
from cosim.fmi.opening import DEFAULT_RTOL
from patched_fmus import strip_co_simulation
from cosim.core.system import System
from cosim.master.simulation import simulate


def _with_tolerance(fmu: Path, target: Path, tolerance: str) -> Path:
    """A copy of `fmu` whose DefaultExperiment declares `tolerance`."""
    with zipfile.ZipFile(fmu) as zf:
        entries = {i.filename: zf.read(i.filename) for i in zf.infolist()}
    xml = entries["modelDescription.xml"].decode()
    entries["modelDescription.xml"] = re.sub(r"<DefaultExperiment", f'<DefaultExperiment tolerance="{tolerance}"',
                                             xml, count=1).encode()
    with zipfile.ZipFile(target, "w") as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
    return target


def _error(comp: MEComponent) -> float:
    system = System()
    system.add(comp)
    df = simulate(system, 0.0, 4.0, 0.1)
    return float(np.abs(df["d.x"] - 2.0 * np.exp(-3.0 * df["time"])).max())


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_default_experiment_tolerance_reaches_the_integrator(build_test_fmu, tmp_path, version):
    plain = strip_co_simulation(build_test_fmu("dahlquist", version), tmp_path / "plain.fmu")
    tight = _with_tolerance(plain, tmp_path / "tight.fmu", "1e-11")
    params = {"lambda": -3.0, "x0": 2.0}
    default = MEComponent("d", plain, parameters=params)
    declared = MEComponent("d", tight, parameters=params)
    given = MEComponent("d", tight, parameters=params, rtol=1e-4)
    assert (default.rtol, default.atol) == (DEFAULT_RTOL, 1e-3 * DEFAULT_RTOL)
    assert (declared.rtol, declared.atol) == (1e-11, 1e-14)
    assert given.rtol == 1e-4 and given.atol == pytest.approx(1e-7)
    loose, tight_error, default_error = _error(given), _error(declared), _error(default)
    assert tight_error < 1e-9 < default_error < loose   # exp(-3 t): the declared tolerance is the one used


def test_scenario_solver_rtol_overrides_the_fmu(build_test_fmu, tmp_path):
    from cosim.formats.load import load_scenario

    tight = _with_tolerance(strip_co_simulation(build_test_fmu("dahlquist", "2.0"), tmp_path / "p.fmu"),
                            tmp_path / "tight.fmu", "1e-11")
    scenario = tmp_path / "s.toml"
    for solver, rtol in (("", 1e-11), ("solver = { rtol = 1e-5 }", 1e-5)):
        scenario.write_text(f'[experiment]\nstop = 1.0\nstep = 0.1\n[components.d]\nfmu = "{tight}"\n{solver}\n')
        system = load_scenario(scenario).build()
        try:
            assert system.component("d").rtol == rtol
        finally:
            for comp in system.components:
                comp.free()
