"""The paper's closed loops run with the plain Python components and with the compiled ones (components/compiled/).

- Everything compiled that has a compiled variant: every recorded signal agrees to 1e-9 of its largest magnitude.
  They are not byte-identical because the compiled observer discretises its model in closed form (exact to 1e-16)
  where the Python observer calls scipy's expm; the difference of a few units in the last place propagates.
- Everything compiled but the observer: the arithmetic is the same, and so is every recorded value, byte for
  byte (with the rig's noise, quantisation and friction compensation too).
- A loop of compiled components gives the same bytes through the master's compiled step (which calls their C
  step directly) and its interpreted step (which calls their Python do_step).
"""
from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from components.compiled import VARIANTS, compiled
from cosim.formats.load import load_scenario
from cosim.master.execution import ExecutionOptions
from cosim.master.simulation import run_scenario
from paths import ROOT

STOP = 0.5
PAPER = ["paper_smc_2hz", "paper_smc_10hz", "paper_rbf_2hz", "paper_rbf_10hz"]


def _scenario(name: str, stop: float = STOP):
    return load_scenario(ROOT / "scenarios" / f"{name}.toml", stop_time=stop)


def _compiled_except(scenario, keep_plain: set[str]):
    specs = {n: s if n in keep_plain else dataclasses.replace(s, cls=VARIANTS.get(s.cls, s.cls))
             for n, s in scenario.components.items()}
    return dataclasses.replace(scenario, components=specs)


def _compiled_classes(scenario) -> set[str]:
    return {n for n, s in scenario.components.items() if s.cls and ".compiled." in s.cls}


@pytest.mark.parametrize("name", PAPER)
def test_the_compiled_loop_agrees_with_the_python_loop_to_1e_9(name):
    plain = run_scenario(_scenario(name), csv=False)
    sc = compiled(_scenario(name))
    assert _compiled_classes(sc) == {"sensor", "observer", "controller", "reference"}
    fast = run_scenario(sc, csv=False)
    assert list(fast.columns) == list(plain.columns) and len(fast) == len(plain) == round(STOP / 1e-3) + 1
    for col in plain.columns:
        a, b = plain[col].to_numpy(), fast[col].to_numpy()
        scale = np.abs(a).max()
        assert np.abs(a - b).max() <= 1e-9 * scale, col
    assert plain["reference.F_d"].to_numpy().tobytes() == fast["reference.F_d"].to_numpy().tobytes()
    e = (fast["sensor.F_L_sample"] - fast["reference.F_d"])[fast["time"] >= 0.3]
    assert np.abs(e).max() < 10.0           # it is the paper's loop: it tracks (tests/app/test_closed_loop.py)


@pytest.mark.parametrize("name", [*PAPER, "rig_rbf_2hz", "gait_smc"])
def test_with_the_python_observer_the_compiled_loop_is_byte_identical(name):
    plain = run_scenario(_scenario(name), csv=False)
    sc = _compiled_except(_scenario(name), {"observer"})
    assert {"sensor", "controller", "reference"} <= _compiled_classes(sc)
    fast = run_scenario(sc, csv=False)
    for col in plain.columns:
        assert plain[col].to_numpy().tobytes() == fast[col].to_numpy().tobytes(), col


@pytest.mark.parametrize("name", ["paper_rbf_10hz", "rig_smc_2hz"])
def test_the_compiled_and_the_interpreted_master_step_drive_compiled_components_alike(name):
    frames = []
    for debug in (False, True):
        sc = compiled(_scenario(name, stop=0.2))
        frames.append(sc.execution(csv=False, options=ExecutionOptions(debug=debug)).run())
    assert frames[0].to_numpy().tobytes() == frames[1].to_numpy().tobytes()


def _scenario_text(name: str, compiled_configs: set[str], events: str = "") -> str:
    """The scenario's text with absolute config paths (it may live anywhere), chosen configs swapped for their
    compiled twins (components/*_compiled.toml), and `events` appended."""
    text = (ROOT / "scenarios" / f"{name}.toml").read_text()
    text = re.sub(r'"\.\./components/(\w+)\.toml"',
                  lambda m: f'"{ROOT}/components/{m[1]}{"_compiled" if m[1] in compiled_configs else ""}.toml"', text)
    return text.replace('csv = "../results/', 'csv = "results/') + events


EVENTS = """
[[events]]
time = 0.1
set = { "reference.amplitude" = 100.0, "controller.c" = 1500.0 }
[[events]]
time = 0.2
ramp = { "reference.amplitude" = 250.0 }
duration = 0.1
"""


@pytest.mark.parametrize("name, configs", [("paper_smc_2hz", {"sensor_ideal", "smc", "reference"}),
                                           ("rig_rbf_2hz", {"sensor", "rbf_smc", "reference"})])
def test_compiled_configs_select_the_compiled_classes_and_events_reach_them(tmp_path, name, configs):
    """A scenario chooses a compiled component by its config (components/smc_compiled.toml and its twins); set and
    ramp events on parameters the compiled steps read give the plain loop's bytes."""
    plain_file, fast_file = tmp_path / "plain.toml", tmp_path / "fast.toml"
    plain_file.write_text(_scenario_text(name, set(), EVENTS))
    fast_file.write_text(_scenario_text(name, configs, EVENTS))
    fast_sc = load_scenario(fast_file, stop_time=0.4)
    assert _compiled_classes(fast_sc) == {"sensor", "controller", "reference"}
    plain = run_scenario(load_scenario(plain_file, stop_time=0.4), csv=False)
    fast = run_scenario(fast_sc, csv=False)
    assert plain.to_numpy().tobytes() == fast.to_numpy().tobytes()
    late = fast["time"] > 0.35
    assert np.abs(fast["reference.F_d"][late]).max() > 200.0         # the ramp to 250 N arrived
