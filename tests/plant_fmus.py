"""Raw fmpy drivers for the plant FMUs, independent of the cosim engine (used by the plant tests and benchmark)."""
from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from paths import ROOT



def build(name: str, fmi_version: str = "2.0") -> Path:
    """Build fmus/<name> (cached by the builder) and return the .fmu path; skip the test without FMI 3 glue."""
    from fmus.build import COMMON_DIR, build_fmu

    if fmi_version == "3.0" and not (COMMON_DIR / "fmi3_glue.c").is_file():
        import pytest
        pytest.skip("the FMI 3.0 glue (fmus/common/fmi3_glue.c) is not there yet")

    return Path(build_fmu(ROOT / "fmus" / name, fmi_version=fmi_version))


class Slave:
    """One co-simulation instance of an FMI 2.0 or 3.0 FMU, with Real variables addressed by name."""

    def __init__(self, path: Path, parameters: Mapping[str, float] | None = None, instance: str = "plant") -> None:
        self.md = read_model_description(str(path))
        self.version = self.md.fmiVersion
        self._dir = extract(str(path), unzipdir=tempfile.mkdtemp(prefix="plant_fmu_"))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self._int = {v.name for v in self.md.modelVariables if v.type in ("Integer", "Int32")}
        kw = dict(guid=self.md.guid, unzipDirectory=self._dir, instanceName=instance,
                  modelIdentifier=self.md.coSimulation.modelIdentifier)
        if self.version.startswith("3"):
            self.fmu = FMU3Slave(**kw)
            self.fmu.instantiate()
            self._set = self.fmu.setFloat64
            self._set_int = self.fmu.setInt32
            self._get = self.fmu.getFloat64
        else:
            self.fmu = FMU2Slave(**kw)
            self.fmu.instantiate()
            self.fmu.setupExperiment(startTime=0.0)
            self._set = self.fmu.setReal
            self._set_int = self.fmu.setInteger
            self._get = self.fmu.getReal
        if parameters:
            self.set(parameters)
        if self.version.startswith("3"):
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def set(self, values: Mapping[str, float]) -> None:
        """Set Real variables (and Integer ones such as n_substeps) by name."""
        ints = {k: v for k, v in values.items() if k in self._int}
        reals = {k: v for k, v in values.items() if k not in self._int}
        if ints:
            self._set_int([self.vr[k] for k in ints], [int(v) for v in ints.values()])
        if reals:
            self._set([self.vr[k] for k in reals], [float(v) for v in reals.values()])

    def get(self, names: Sequence[str]) -> list[float]:
        return list(self._get([self.vr[n] for n in names]))

    def step(self, t: float, h: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self) -> "Slave":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def run(path: Path, outputs: Sequence[str], stop: float, step: float,
        inputs: Callable[[float], Mapping[str, float]] | None = None,
        parameters: Mapping[str, float] | None = None) -> dict[str, np.ndarray]:
    """Fixed-step run: inputs(t) set at each communication point t, outputs read after init and every step."""
    n = int(round(stop / step))
    t = np.arange(n + 1) * step
    rec = np.empty((n + 1, len(outputs)))
    with Slave(path, parameters) as s:
        for k in range(n + 1):
            if inputs is not None:
                s.set(inputs(t[k]))
            rec[k] = s.get(outputs)
            if k < n:
                s.step(t[k], step)
    return {"time": t, **{name: rec[:, i] for i, name in enumerate(outputs)}}
