"""FMU capabilities are one value (cosim.core.component.Capabilities) that every wrapper passes through, and
FMI 3.0 fixedInternalStepSize is information (a note), not a constraint on the communication step.

The test FMU tests/fmus/sampler takes the input u at each internal step of 10 ms (its output y and the
time t_sample of that internal step change only every 10 ms); the FMI 3.0 build gets
fixedInternalStepSize="0.01" patched into its CoSimulation element.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from patched_fmus import fixed_step_sampler

from cosim.cli import main
from cosim.core.component import Capabilities

EVENTS = '[[events]]\ntime = 0.005\nset = { "m.u" = 1.0 }\n[[events]]\ntime = 0.013\nset = { "m.u" = 2.0 }\n'


@pytest.fixture(scope="module")
def sampler(build_test_fmu, tmp_path_factory) -> Path:
    return fixed_step_sampler(build_test_fmu, tmp_path_factory.mktemp("sampler") / "sampler_fixed_fmi3.fmu")


def test_the_patched_fmu_is_valid(sampler):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(sampler)) == []


def _run(tmp_path: Path, sampler: Path, table: str = "", experiment: str = "") -> tuple[int, str, pd.DataFrame]:
    path = tmp_path / "s.toml"
    path.write_text(f"[experiment]\nstop = 0.035\nstep = 0.001\n{experiment}"
                    f'[components.m]\nfmu = "{sampler}"\n{table}' + EVENTS)
    csv = tmp_path / "out.csv"
    code = main(["run", str(path), "-o", str(csv), "--quiet"])
    return code, path.read_text(), pd.read_csv(csv) if csv.is_file() else pd.DataFrame()


@pytest.mark.parametrize("table,ts", [("", "t_sample"), ("isolate = true\n", "t_sample"),
                                      ('map = { ts = "t_sample" }\n', "ts")], ids=["in-process", "isolated", "mapped"])
def test_a_1ms_scenario_runs_with_a_10ms_fixed_internal_step(tmp_path, capsys, sampler, table, ts):
    code, _, df = _run(tmp_path, sampler, table)
    out = capsys.readouterr().out
    assert code == 0
    assert ("m declares a fixedInternalStepSize of 10 ms; its communication step of 1 ms is no whole multiple of it"
            in out)
    assert len(df) == 36
    t = df["time"].to_numpy()
    reached = np.array([0.01 * math.floor(x / 0.01 + 1e-9) for x in t])
    np.testing.assert_allclose(df[f"m.{ts}"], reached, atol=1e-15)
    # u = 1 from 0.005 s, 2 from 0.013 s; y takes the input held over the step that completes an internal step
    expected_y = np.where(reached >= 0.02 - 1e-12, 2.0, np.where(reached >= 0.01 - 1e-12, 1.0, 0.0))
    np.testing.assert_array_equal(df["m.y"], expected_y)
    assert sorted(set(np.round(t[np.diff(df[f"m.{ts}"], prepend=0.0) != 0], 9))) == [0.01, 0.02, 0.03]


def test_strict_fixed_step_makes_it_an_error(tmp_path, capsys, sampler):
    code, _, _ = _run(tmp_path, sampler, experiment="strict_fixed_step = true\n")
    assert code == 2
    err = capsys.readouterr().err
    assert "fixed internal step of 0.01 s" in err and "strict_fixed_step = true" in err


def test_a_step_that_is_a_multiple_gives_no_note(tmp_path, capsys, sampler):
    path = tmp_path / "s.toml"
    path.write_text(f'[experiment]\nstop = 0.04\nstep = 0.02\n[components.m]\nfmu = "{sampler}"\n')
    assert main(["run", str(path), "-o", str(tmp_path / "o.csv"), "--quiet"]) == 0
    assert "fixedInternalStepSize" not in capsys.readouterr().out


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_every_wrapper_passes_the_capabilities_through(build_test_fmu, sampler, version):
    from cosim.fmi.isolation.proxy import IsolatedFMUComponent
    from cosim.fmi.mapping import RenamedComponent
    from cosim.fmi.model_exchange import MEComponent
    from cosim.fmi.opening import open_fmu

    path = sampler if version == "3.0" else build_test_fmu("first_order_lag", "2.0")
    plain = open_fmu("m", path)
    caps = plain.capabilities
    assert isinstance(caps, Capabilities)
    if version == "3.0":
        assert caps == Capabilities(can_get_set_state=True, can_interpolate_inputs=False,
                                    max_output_derivative_order=0, can_handle_variable_step=True,
                                    fixed_internal_step=0.01, might_return_early=False)
    else:
        assert caps.can_get_set_state and caps.can_interpolate_inputs and caps.fixed_internal_step is None
    assert RenamedComponent(plain, {"x": "u"}).capabilities is caps
    isolated = IsolatedFMUComponent("m", path)
    assert isolated.capabilities == caps
    assert RenamedComponent(isolated, {"x": "u"}).capabilities == caps
    assert RenamedComponent(isolated, {"x": "u"}).fixed_internal_step == caps.fixed_internal_step
    if version == "2.0":
        me = MEComponent("m", path)
        # the wrapper interpolates inputs itself (it sets them at every evaluation of the right-hand side)
        assert me.capabilities == Capabilities(can_get_set_state=True, can_interpolate_inputs=True)
        me.free()
    plain.free()
    isolated.free()
