"""fmpy's validation of an FMU runs once per process for a file unchanged since (a report or a sweep's checks build
the same loop hundreds of times); a changed file is validated again and its problems still refuse it."""
from __future__ import annotations

import shutil
import zipfile

import fmpy.validation
import pytest

from cosim.core.errors import FMUError
from cosim.fmi.cosimulation import FMUComponent


def _rewrite(path, old: str, new: str) -> None:
    """The FMU at `path` with `old` replaced by `new` in its modelDescription.xml (a new file: another inode)."""
    with zipfile.ZipFile(path) as zf:
        entries = {n: zf.read(n) for n in zf.namelist()}
    xml = entries["modelDescription.xml"].decode()
    assert old in xml
    entries["modelDescription.xml"] = xml.replace(old, new).encode()
    path.unlink()
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for n, data in entries.items():
            zf.writestr(n, data)


def test_an_unchanged_fmu_is_validated_once_and_a_changed_one_again(build_test_fmu, tmp_path, monkeypatch):
    fmu = tmp_path / "lag.fmu"
    shutil.copy(build_test_fmu("first_order_lag"), fmu)
    calls = []
    real = fmpy.validation.validate_fmu
    monkeypatch.setattr(fmpy.validation, "validate_fmu", lambda path: calls.append(path) or real(path))
    for _ in range(3):
        FMUComponent("lag", fmu).free()
    assert len(calls) == 1
    _rewrite(fmu, 'name="T"', 'name="T bad"')      # not a structured name: fmpy refuses it
    with pytest.raises(FMUError, match="fails validation"):
        FMUComponent("lag", fmu)
    with pytest.raises(FMUError, match="fails validation"):
        FMUComponent("lag", fmu)
    assert len(calls) == 2
    FMUComponent("lag", fmu, validate=False).free()    # validate = false still loads it
