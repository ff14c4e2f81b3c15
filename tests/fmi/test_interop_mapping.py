"""Importing an external plant FMU by path with a variable map (cosim.fmi.mapping, fmus/renamed.py, external_plant.toml)."""
from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from cosim.core.component import FastFunction
from cosim.core.errors import ConfigError
from cosim.fmi.cosimulation import FMUComponent
from cosim.fmi.mapping import RenamedComponent, parse_map
from cosim.formats.load import load_scenario
from fmus.build import builtin_fmu
from fmus.renamed import EXTERNAL_SERVO_NAMES, external_servo_fmu
from paths import ROOT



@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_renamed_plant_is_a_valid_fmu_with_only_the_names_changed(version, tmp_path):
    fmu = external_servo_fmu(version, tmp_path)
    assert validate_fmu(str(fmu)) == []
    renamed = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    original = {v.name: v for v in read_model_description(str(builtin_fmu("hydraulic_servo", version))).modelVariables}
    assert set(renamed) == {EXTERNAL_SERVO_NAMES.get(n, n) for n in original}
    for old, new in EXTERNAL_SERVO_NAMES.items():
        assert (renamed[new].valueReference, renamed[new].causality, renamed[new].unit) == \
               (original[old].valueReference, original[old].causality, original[old].unit)


def test_external_plant_scenario_equals_the_builtin_plant_scenario():
    """scenarios/external_plant.toml (renamed FMU + map) gives bit for bit what the same scenario gives with the
    built-in plant in its place (no map)."""
    external_servo_fmu("2.0")
    ext = load_scenario(ROOT / "scenarios" / "external_plant.toml", stop_time=0.1)
    builtin = load_scenario(ROOT / "scenarios" / "external_plant.toml", stop_time=0.1)
    builtin.components["plant"].fmu, builtin.components["plant"].map = "builtin:hydraulic_servo", {}
    a = ext.execution(csv=False).run()
    b = builtin.execution(csv=False).run()
    np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())
    assert np.abs(a["plant.F_L"]).max() > 1.0


def _scenario(tmp_path: Path, map_table: str) -> Path:
    fmu = external_servo_fmu("2.0", tmp_path / "ext")
    path = tmp_path / "s.toml"
    path.write_text(textwrap.dedent(f"""
        [experiment]
        stop = 0.01
        step = 1e-3
        [components.plant]
        fmu = "{fmu}"
        parameters = {{ u = 0.001 }}
        [components.plant.map]
        """) + textwrap.dedent(map_table) + textwrap.dedent("""
        [output]
        variables = ["plant.*"]
        """))
    return path


def test_map_renames_parameters_outputs_and_patterns(tmp_path):
    path = _scenario(tmp_path, """
        u = { name = "valve.current", unit = "A" }
        F_L = { name = "cylinder.force", unit = "N" }
        """)
    df = load_scenario(path).execution(csv=False).run()
    assert "plant.F_L" in df and "plant.rod.force" in df and "plant.cylinder.force" not in df
    direct = load_scenario(path)
    direct.components["plant"].map = {}
    direct.components["plant"].parameters = {"valve.current": 0.001}
    ref = direct.execution(csv=False).run()
    np.testing.assert_array_equal(df["plant.F_L"], ref["plant.cylinder.force"])


@pytest.mark.parametrize("table, message", [
    ('F_L = { name = "cylinder.force", unit = "kN" }', "unit mismatch.*'N'.*'kN'"),
    ('F_L = "cylinder.forc"', "no variable 'cylinder.forc'.*did you mean 'cylinder.force'"),
    ('F_L = "cylinder.force"\nF_rod = "cylinder.force"', "mapped twice"),
    ('F_L = 3', "must be"),
])
def test_map_errors(tmp_path, table, message):
    with pytest.raises(ConfigError, match=message):
        load_scenario(_scenario(tmp_path, "u = \"valve.current\"\n" + table)).build()


def test_map_cannot_hide_a_variable(build_test_fmu):
    with pytest.raises(ConfigError, match="hides the component's own variable 'y'"):
        RenamedComponent(FMUComponent("lag", build_test_fmu("first_order_lag")), {"y": "u"})


def test_renamed_component_keeps_the_fast_path(build_test_fmu):
    """Readers and steppers are the FMU's own (FastFunctions the compiled step inlines), so renaming costs nothing
    per step."""
    comp = RenamedComponent(FMUComponent("lag", build_test_fmu("first_order_lag")), parse_map({"out": "y"}, "t"))
    comp.instantiate()
    try:
        _, fetch = comp.reader(["out"])
        assert isinstance(fetch, FastFunction)
        assert comp.fmi_version == "2.0" and comp.can_get_set_state
    finally:
        comp.free()
