"""The paper's loops with every component compiled run wholly in the native kernel (FMUs and NativeStep components
called from C) and write the bytes of the master's compiled Python step and of its interpreted step."""
from __future__ import annotations

import dataclasses

import pytest

from components.compiled import compiled
from cosim.formats.load import load_scenario
from cosim.master.execution import ExecutionOptions
from paths import ROOT


def _run(name: str, csv, native: bool, debug: bool = False):
    sc = compiled(load_scenario(ROOT / "scenarios" / f"{name}.toml", stop_time=0.3))
    sc.experiment = dataclasses.replace(sc.experiment, native=native)
    return sc.execution(csv=csv, options=ExecutionOptions(debug=debug)).execute()


@pytest.mark.parametrize("name, called_back", [("paper_smc_2hz", ""), ("paper_rbf_10hz", ""),
                                               ("rig_rbf_2hz", "; friction called back from C")])
def test_the_compiled_loop_in_the_kernel_writes_the_python_step_s_bytes(name, called_back, tmp_path):
    """The rig's friction compensation has no compiled variant: it is called back."""
    native = _run(name, tmp_path / "native.csv", native=True)
    note = next(n for n in native.notes if n.startswith("native stepping"))
    assert note.endswith(" in C" + called_back), note
    _run(name, tmp_path / "python.csv", native=False)
    _run(name, tmp_path / "interpreted.csv", native=False, debug=True)
    data = (tmp_path / "native.csv").read_bytes()
    assert data.count(b"\n") == 301 + 1
    assert data == (tmp_path / "python.csv").read_bytes() == (tmp_path / "interpreted.csv").read_bytes()
