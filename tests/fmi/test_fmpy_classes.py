"""cosim.fmi.fmpy_classes.quick: fmpy's FMU classes declaring their FMI functions from a table made once per class."""
from __future__ import annotations

import inspect

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.fmi3 import FMU3Model

from cosim.fmi.fmpy_classes import quick


@pytest.mark.parametrize("cls, version", [(FMU2Slave, "2.0"), (FMU2Model, "2.0"), (FMU3Model, "3.0")])
def test_later_instances_declare_what_fmpy_declares_without_inspecting(build_test_fmu, tmp_path, monkeypatch, cls,
                                                                       version):
    fmu = build_test_fmu("dahlquist", version)
    md = read_model_description(str(fmu))
    token = md.instantiationToken if version == "3.0" else md.guid

    def load(kind: type):
        folder = extract(str(fmu), unzipdir=str(tmp_path / f"{kind.__name__}{len(list(tmp_path.iterdir()))}"))
        return kind(guid=token, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier
                    if md.coSimulation else md.modelExchange.modelIdentifier, instanceName="d")

    theirs = load(cls)
    assert type(load(quick(cls))).__name__ == cls.__name__   # fmpy picks the FMI prefix by the class name
    monkeypatch.setattr(inspect, "signature", lambda *a, **k: pytest.fail("inspect.signature called"))
    ours = load(quick(cls))
    assert isinstance(ours, cls) and quick(cls) is type(ours)
    assert ours._functions.keys() == theirs._functions.keys() and len(ours._functions) > 20
    for name, f in theirs._functions.items():
        g = ours._functions[name]
        assert (g.argnames, g.argtypes, g.restype) == (f.argnames, f.argtypes, f.restype), name
        assert g is getattr(ours.dll, name) and g is not f     # declared on the instance's own library


def test_a_model_description_is_parsed_once_per_file_version(build_test_fmu, tmp_path, monkeypatch):
    import os
    import shutil

    import fmpy

    from cosim.fmi.model_description import read_description

    fmu = shutil.copy(build_test_fmu("dahlquist", "2.0"), tmp_path / "d.fmu")
    parses = []
    real = fmpy.read_model_description
    monkeypatch.setattr(fmpy, "read_model_description", lambda *a, **k: parses.append(a) or real(*a, **k))
    first = read_description(fmu)
    assert read_description(fmu) is first and len(parses) == 1
    shutil.copy(build_test_fmu("van_der_pol", "2.0"), fmu)      # another FMU under the same name
    os.utime(fmu, ns=(os.stat(fmu).st_atime_ns, os.stat(fmu).st_mtime_ns + 10**9))
    assert read_description(fmu).modelName != first.modelName and len(parses) == 2
