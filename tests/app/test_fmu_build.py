"""The FMU builder and the FMI 2.0/3.0 glue, checked against analytic solutions and fmpy's validator."""
from __future__ import annotations

import math
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

import fmus.build as fb
from cosim.core.errors import BuildError, ConfigError

from conftest import TEST_FMUS_DIR

TEST_MODELS = ("first_order_lag", "dahlquist", "gain", "integrator", "counter")
VERSIONS = ("2.0", "3.0")


class Slave:
    """A co-simulation instance of a test FMU with variables addressed by name (FMI 2.0 or 3.0)."""

    def __init__(self, path: Path, tmp: Path) -> None:
        self.md = read_model_description(str(path))
        self.fmi3 = self.md.fmiVersion.startswith("3")
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        kw = dict(guid=self.md.guid, unzipDirectory=extract(str(path), unzipdir=str(tmp)),
                  modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="test")
        self.fmu = FMU3Slave(**kw) if self.fmi3 else FMU2Slave(**kw)
        if self.fmi3:
            self.fmu.instantiate()
        else:
            self.fmu.instantiate(callbacks=self._fmi2_callbacks())
            self.fmu.setupExperiment(startTime=0.0)

    def _fmi2_callbacks(self):
        """Own callbacks, without fmpy's process-global logger proxy, kept alive by the instance."""
        from fmpy import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

        def log(env, instance, status, category, message) -> None:  # noqa: ANN001
            print(f"[{status}] {message.decode()}")

        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(log)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        return self.callbacks

    def initialize(self, **values: float) -> "Slave":
        self.set_real(**values)
        if self.fmi3:
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        return self

    def set_real(self, **values: float) -> None:
        if values:
            setter = self.fmu.setFloat64 if self.fmi3 else self.fmu.setReal
            setter([self.vr[k] for k in values], [float(v) for v in values.values()])

    def set_int(self, **values: int) -> None:
        setter = self.fmu.setInt32 if self.fmi3 else self.fmu.setInteger
        setter([self.vr[k] for k in values], [int(v) for v in values.values()])

    def real(self, name: str) -> float:
        getter = self.fmu.getFloat64 if self.fmi3 else self.fmu.getReal
        return getter([self.vr[name]])[0]

    def integer(self, name: str) -> int:
        getter = self.fmu.getInt32 if self.fmi3 else self.fmu.getInteger
        return getter([self.vr[name]])[0]

    def boolean(self, name: str) -> bool:
        return bool(self.fmu.getBoolean([self.vr[name]])[0])

    def step(self, t: float, h: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def get_state(self):
        return self.fmu.getFMUState() if self.fmi3 else self.fmu.getFMUstate()

    def set_state(self, state) -> None:
        (self.fmu.setFMUState if self.fmi3 else self.fmu.setFMUstate)(state)

    def free_state(self, state) -> None:
        (self.fmu.freeFMUState if self.fmi3 else self.fmu.freeFMUstate)(state)


@pytest.fixture
def slave(tmp_path: Path, build_test_fmu):
    """`slave(name, fmi_version) -> Slave`, freed after the test."""
    made: list[Slave] = []

    def open_slave(name: str, fmi_version: str = "2.0") -> Slave:
        s = Slave(build_test_fmu(name, fmi_version), tmp_path / f"{name}-{fmi_version}-{len(made)}")
        made.append(s)
        return s

    yield open_slave
    for s in made:
        s.fmu.freeInstance()


def lag_analytic(t: np.ndarray, K: float, T: float, u: float, y0: float) -> np.ndarray:
    return K * u * (1 - np.exp(-t / T)) + y0 * np.exp(-t / T)


# building and validation -----------------------------------------------------------------------
@pytest.mark.parametrize("fmi_version", VERSIONS)
@pytest.mark.parametrize("name", TEST_MODELS)
def test_test_fmus_build_and_validate(build_test_fmu, name: str, fmi_version: str) -> None:
    fmu = build_test_fmu(name, fmi_version)
    assert fmu.name == (f"{name}.fmu" if fmi_version == "2.0" else f"{name}_fmi3.fmu")
    assert validate_fmu(str(fmu)) == []
    with zipfile.ZipFile(fmu) as zf:
        names = set(zf.namelist())
    platform = fb.platform_folder(fmi_version)
    assert f"binaries/{platform}/{name}{fb.shared_library_suffix()}" in names
    assert {"sources/model.c", "sources/model.h", "sources/model_variables.h", "sources/model_core.c"} <= names
    header = "sources/fmi2Functions.h" if fmi_version == "2.0" else "sources/fmi3Functions.h"
    assert header in names
    if fmi_version == "3.0":
        assert "sources/buildDescription.xml" in names


def test_fmi3_build_description_is_schema_valid(build_test_fmu) -> None:
    from lxml import etree

    schema_path = Path(fmpy.__file__).parent / "schema" / "fmi3" / "fmi3BuildDescription.xsd"
    schema = etree.XMLSchema(etree.parse(str(schema_path)))
    with zipfile.ZipFile(build_test_fmu("first_order_lag", "3.0")) as zf:
        doc = etree.fromstring(zf.read("sources/buildDescription.xml"))
    assert schema.validate(doc), schema.error_log


@pytest.mark.parametrize("fmi_version", VERSIONS)
def test_shipped_sources_rebuild_warning_free(build_test_fmu, tmp_path: Path, fmi_version: str) -> None:
    """The sources inside the FMU are complete: they compile alone, clean under -Wall -Wextra -pedantic."""
    cc = fb.find_compiler()
    for name in ("gain", "dahlquist", "counter"):   # no states / no inputs / step hook: the edge cases
        with zipfile.ZipFile(build_test_fmu(name, fmi_version)) as zf:
            zf.extractall(tmp_path / name)
        sources = tmp_path / name / "sources"
        c_files = sorted(str(p) for p in sources.glob("*.c"))
        result = subprocess.run([*cc, *fb.CFLAGS, "-pedantic", "-Werror", "-fsyntax-only", "-I", str(sources),
                                 *c_files], capture_output=True, text=True)
        assert result.returncode == 0, result.stderr


def test_model_description_content(build_test_fmu) -> None:
    md = read_model_description(str(build_test_fmu("first_order_lag", "2.0")))
    assert md.coSimulation.canInterpolateInputs and md.coSimulation.canGetAndSetFMUstate
    assert md.modelExchange.canGetAndSetFMUstate
    assert {u.name for u in md.unitDefinitions} == {"1", "1/s", "s"}
    T = next(v for v in md.modelVariables if v.name == "T")
    assert (T.unit, T.description, T.start) == ("s", "Time constant", "1.0")
    assert [d.variable.name for d in md.derivatives] == ["der(y)"]
    assert md.defaultExperiment.stopTime == "5.0"
    gain = read_model_description(str(build_test_fmu("gain", "3.0")))
    (y,) = gain.outputs
    assert [d.name for d in y.dependencies] == ["u"]
    counter = read_model_description(str(build_test_fmu("counter", "3.0")))
    assert counter.modelExchange is None, "a model with a step hook is co-simulation only"
    assert {v.name: v.type for v in counter.modelVariables}["even"] == "Boolean"


def test_build_is_cached_deterministic_and_atomic(tmp_path: Path) -> None:
    source = TEST_FMUS_DIR / "gain"
    first = fb.build_fmu(source, "2.0", out_dir=tmp_path)
    data, mtime = first.read_bytes(), first.stat().st_mtime_ns
    assert fb.build_fmu(source, "2.0", out_dir=tmp_path).stat().st_mtime_ns == mtime, "up-to-date FMU rebuilt"
    again = fb.build_fmu(source, "2.0", out_dir=tmp_path, force=True)
    assert again.read_bytes() == data, "zip is not byte-for-byte reproducible"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gain.fmu"], "temporary files left behind"
    with zipfile.ZipFile(again) as zf:
        infos = zf.infolist()
    assert [i.filename for i in infos] == sorted(i.filename for i in infos)
    assert {i.date_time for i in infos} == {fb.ZIP_DATE}


def test_stale_fmu_is_rebuilt(tmp_path: Path) -> None:
    source = tmp_path / "lag"
    shutil.copytree(TEST_FMUS_DIR / "first_order_lag", source)
    fmu = fb.build_fmu(source, "2.0", out_dir=tmp_path / "out")
    token = read_model_description(str(fmu)).guid
    (source / "model.c").write_text((source / "model.c").read_text() + "\n/* changed */\n")
    rebuilt = fb.build_fmu(source, "2.0", out_dir=tmp_path / "out")
    assert read_model_description(str(rebuilt)).guid != token


# errors ------------------------------------------------------------------------------------------
def test_missing_compiler_is_a_build_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(BuildError, match="CC") as info:
        fb.build_fmu(TEST_FMUS_DIR / "gain", "2.0", out_dir=tmp_path, force=True)
    assert "no-such-cc" in str(info.value)
    assert not list(tmp_path.iterdir())


def test_no_compiler_on_path_names_what_was_tried(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setattr(fb.shutil, "which", lambda name: None)
    with pytest.raises(BuildError, match="install"):
        fb.find_compiler()


def test_compile_error_carries_compiler_output(tmp_path: Path) -> None:
    source = tmp_path / "broken"
    shutil.copytree(TEST_FMUS_DIR / "gain", source)
    (source / "model.c").write_text('#include "model.h"\nint model_initialize(Model *m) { return m->nope; }\n')
    with pytest.raises(BuildError, match="nope"):
        fb.build_fmu(source, "2.0", out_dir=tmp_path / "out")
    assert not (tmp_path / "out" / "gain.fmu").exists()


def test_bad_model_toml_is_a_config_error(tmp_path: Path) -> None:
    source = tmp_path / "bad"
    shutil.copytree(TEST_FMUS_DIR / "gain", source)
    text = (source / "model.toml").read_text().replace('causality = "input"', 'causality = "inptu"')
    (source / "model.toml").write_text(text)
    with pytest.raises(ConfigError, match="did you mean 'input'"):
        fb.build_fmu(source, "2.0", out_dir=tmp_path / "out")


def test_unknown_builtin_suggests_the_closest(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fb, "FMUS_DIR", TEST_FMUS_DIR)
    assert "first_order_lag" in fb.builtin_models()
    with pytest.raises(ConfigError, match="did you mean 'first_order_lag'"):
        fb.builtin_fmu("first_order_lga")


def test_builtin_models_are_the_model_folders() -> None:
    assert {p.parent.name for p in fb.FMUS_DIR.glob("*/model.toml")} == set(fb.builtin_models())
    assert "common" not in fb.builtin_models()


def test_build_dir_honours_environment(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("COSIM_BUILD_DIR", str(tmp_path))
    assert fb.build_dir() == tmp_path
    monkeypatch.delenv("COSIM_BUILD_DIR")
    assert fb.build_dir() == fb.FMUS_DIR.parent / "build" / "fmus"


def test_platform_folders() -> None:
    assert fb.platform_folder("2.0") in ("linux64", "darwin64", "win64", "linux32", "win32")
    assert "-" in fb.platform_folder("3.0")


# numerics ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_first_order_lag_matches_analytic(build_test_fmu, fmi_type: str) -> None:
    K, T, u, y0 = 2.0, 0.5, 1.5, -0.3
    inputs = np.array([(0.0, u)], dtype=[("time", float), ("u", float)])
    results = {}
    for v in VERSIONS:
        results[v] = fmpy.simulate_fmu(str(build_test_fmu("first_order_lag", v)), fmi_type=fmi_type,
                                       start_values={"K": K, "T": T, "y0": y0}, input=inputs,
                                       output_interval=0.01, stop_time=3.0)
    r = results["2.0"]
    tol = 1e-9 if fmi_type == "CoSimulation" else 1e-4   # fmpy's ME solver is CVode with rtol 1e-4
    np.testing.assert_allclose(r["y"], lag_analytic(r["time"], K, T, u, y0), rtol=0, atol=tol)
    np.testing.assert_array_equal(results["2.0"]["y"], results["3.0"]["y"])


@pytest.mark.parametrize("fmi_version", VERSIONS)
def test_dahlquist_is_one_rk4_step_per_communication_step(slave, fmi_version: str) -> None:
    lam, t_end = -2.0, 1.0
    errors = []
    for n in (16, 32, 64, 128):
        h = t_end / n
        s = slave("dahlquist", fmi_version).initialize(**{"lambda": lam, "x0": 1.0})
        for k in range(n):
            s.step(k * h, h)
        z = lam * h
        rk4_amplification = 1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24
        assert s.real("x") == pytest.approx(rk4_amplification ** n, rel=1e-13)
        errors.append(abs(s.real("x") - math.exp(lam * t_end)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.95) & (orders < 4.1)), orders


@pytest.mark.parametrize("fmi_version", VERSIONS)
def test_max_substep_bounds_the_internal_step(slave, fmi_version: str) -> None:
    """n_substeps=4 and max_substep=h/4 integrate identically; either is 4 RK4 steps of h/4."""
    h = 0.5
    by_count = slave("dahlquist", fmi_version)
    by_count.set_int(n_substeps=4)
    by_count.initialize(**{"lambda": -3.0})
    by_size = slave("dahlquist", fmi_version).initialize(**{"lambda": -3.0, "max_substep": h / 4})
    z = -3.0 * h / 4
    expected = (1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24) ** 4
    for s in (by_count, by_size):
        s.step(0.0, h)
        assert s.real("x") == pytest.approx(expected, rel=1e-14)


@pytest.mark.parametrize("fmi_version", VERSIONS)
def test_state_round_trip_restores_the_trajectory_exactly(slave, fmi_version: str) -> None:
    s = slave("first_order_lag", fmi_version).initialize(T=0.3, K=1.7)
    h = 0.05

    def run(k0: int, steps: int) -> list[float]:
        out = []
        for k in range(k0, k0 + steps):
            s.set_real(u=math.sin(k * h))
            s.step(k * h, h)
            out.append(s.real("y"))
        return out

    run(0, 10)
    state = s.get_state()
    first = run(10, 20)
    s.set_state(state)
    assert run(10, 20) == first
    s.free_state(state)


@pytest.mark.parametrize("fmi_version", ["2.0"])
def test_input_derivatives_give_the_ramp_response(slave, fmi_version: str) -> None:
    """u(t) = a + b t given as value and slope at each communication point: exact ramp response."""
    K, T, y0, a, b, h, n = 1.5, 0.4, 0.2, 0.5, 2.0, 0.1, 20
    t = h * n

    def analytic(t: float) -> float:
        return K * (a + b * t - b * T) + (y0 - K * (a - b * T)) * math.exp(-t / T)

    ramp = slave("first_order_lag", fmi_version).initialize(K=K, T=T, y0=y0, u=a)
    held = slave("first_order_lag", fmi_version).initialize(K=K, T=T, y0=y0, u=a)
    vr = ramp.vr["u"]
    for k in range(n):
        for s in (ramp, held):
            s.set_real(u=a + b * k * h)
        ramp.fmu.setRealInputDerivatives([vr], [1], [b])
        ramp.step(k * h, h)
        held.step(k * h, h)
    assert ramp.real("y") == pytest.approx(analytic(t), abs=1e-7)
    assert abs(held.real("y") - analytic(t)) > 1e-2, "a held input should be visibly different"
    assert ramp.real("u") == pytest.approx(a + b * t), "the input is extrapolated to the step end"


def test_input_derivatives_only_for_real_inputs(slave) -> None:
    from fmpy.fmi1 import FMICallException

    s = slave("first_order_lag", "2.0").initialize()
    with pytest.raises(FMICallException):
        s.fmu.setRealInputDerivatives([s.vr["T"]], [1], [1.0])
    with pytest.raises(FMICallException):
        s.fmu.setRealInputDerivatives([s.vr["u"]], [2], [1.0])


@pytest.mark.parametrize("fmi_version", VERSIONS)
def test_direct_feedthrough_is_evaluated_on_read(slave, fmi_version: str) -> None:
    s = slave("gain", fmi_version).initialize(k=3.0, offset=0.5, u=1.0)
    assert s.real("y") == 3.5
    s.set_real(u=2.0)
    assert s.real("y") == 6.5, "output not refreshed after an input change"
    s.step(0.0, 0.1)
    s.set_real(k=-1.0)
    assert s.real("y") == -1.5, "tunable parameter not honoured"


@pytest.mark.parametrize("fmi_version", VERSIONS)
def test_integer_and_boolean_variables(slave, fmi_version: str) -> None:
    s = slave("counter", fmi_version)
    s.set_int(start_count=3, increment=2)
    s.initialize()
    assert (s.integer("count"), s.boolean("even")) == (3, False)
    s.step(0.0, 0.1)
    s.step(0.1, 0.1)
    assert (s.integer("count"), s.boolean("even")) == (7, False)
    s.set_int(increment=1)
    s.step(0.2, 0.1)
    assert (s.integer("count"), s.boolean("even")) == (8, True)
    s.fmu.setBoolean([s.vr["enabled"]], [False])
    s.step(0.3, 0.1)
    assert s.integer("count") == 8


@pytest.mark.parametrize("fmi_version", VERSIONS)
def test_reset_returns_to_start_values(slave, fmi_version: str) -> None:
    s = slave("integrator", fmi_version).initialize(u=1.0, y0=2.0)
    s.step(0.0, 1.0)
    assert s.real("y") == pytest.approx(3.0)
    s.fmu.reset()
    if fmi_version == "2.0":
        s.fmu.setupExperiment(startTime=0.0)
    s.initialize()
    assert s.real("y") == 0.0 and s.real("u") == 0.0


@pytest.mark.parametrize("fmi_version", VERSIONS)
def test_calls_in_the_wrong_state_fail(slave, fmi_version: str) -> None:
    s = slave("integrator", fmi_version)
    with pytest.raises(Exception):
        s.step(0.0, 0.1)            # before initialisation
    s.initialize()
    with pytest.raises(Exception):
        s.set_real(y0=5.0)          # fixed parameter after initialisation
    with pytest.raises(Exception):
        s.set_real(y=1.0)           # an output is never settable after initialisation
    s.step(0.0, 0.1)                # the instance is still usable


@pytest.mark.parametrize("fmi_version", VERSIONS)
def test_model_errors_fail_the_call_and_are_logged(slave, capsys: pytest.CaptureFixture, fmi_version: str) -> None:
    from fmpy.fmi1 import FMICallException

    s = slave("first_order_lag", fmi_version)
    s.set_real(T=-1.0)
    with pytest.raises(FMICallException):
        s.initialize()
    assert "time constant T = -1 must be positive" in capsys.readouterr().out


def test_command_line_builds_a_folder(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert fb.main([str(TEST_FMUS_DIR / "gain"), "--fmi-version", "3.0", "--out-dir", str(tmp_path)]) == 0
    assert (tmp_path / "gain_fmi3.fmu").is_file()
    assert fb.main([str(tmp_path / "missing")]) == 1
    assert "no model.toml" in capsys.readouterr().err


@pytest.mark.parametrize("fmi_version", VERSIONS)
@pytest.mark.parametrize("name", fb.builtin_models())
def test_builtin_models_build_and_validate(tmp_path_factory: pytest.TempPathFactory, name: str,
                                           fmi_version: str) -> None:
    fmu = fb.build_fmu(fb.FMUS_DIR / name, fmi_version, out_dir=tmp_path_factory.getbasetemp() / "builtin")
    assert validate_fmu(str(fmu)) == []


@pytest.mark.parametrize(("old", "new", "message"), [
    ("[experiment]", "[experiement]", "did you mean 'experiment'"),
    ('name = "offset"', 'name = "int"', "give the variable a c_name"),
    ('name = "offset"', 'name = "time"', "reserved"),
    ('depends_on = ["u"]', 'depends_on = ["k"]', "not an input or state"),
])
def test_model_toml_mistakes_are_named(tmp_path: Path, old: str, new: str, message: str) -> None:
    source = tmp_path / "gain"
    shutil.copytree(TEST_FMUS_DIR / "gain", source)
    (source / "model.toml").write_text((source / "model.toml").read_text().replace(old, new))
    with pytest.raises(ConfigError, match=message):
        fb.build_fmu(source, "2.0", out_dir=tmp_path / "out")


def test_compiler_warnings_are_surfaced(tmp_path: Path) -> None:
    source = tmp_path / "gain"
    shutil.copytree(TEST_FMUS_DIR / "gain", source)
    code = (source / "model.c").read_text().replace("(void)m;\n    return MODEL_OK;\n}\n\nint model_outputs",
                                                    "int unused;\n    (void)m;\n    return MODEL_OK;\n}\n\n"
                                                    "int model_outputs", 1)
    (source / "model.c").write_text(code)
    with pytest.warns(UserWarning, match="unused"):
        fb.build_fmu(source, "2.0", out_dir=tmp_path / "out")


@pytest.mark.parametrize("fmi_version", VERSIONS)
def test_binary_exports_only_fmi_functions(build_test_fmu, tmp_path: Path, fmi_version: str) -> None:
    import ctypes

    with zipfile.ZipFile(build_test_fmu("first_order_lag", fmi_version)) as zf:
        zf.extractall(tmp_path)
    lib = ctypes.CDLL(str(next((tmp_path / "binaries").rglob("*" + fb.shared_library_suffix()))))
    prefix = "fmi2" if fmi_version == "2.0" else "fmi3"
    for name in ("Instantiate" if prefix == "fmi2" else "InstantiateCoSimulation", "DoStep", "GetFMUstate"
                 if prefix == "fmi2" else "GetFMUState", "GetDerivatives" if prefix == "fmi2"
                 else "GetContinuousStateDerivatives"):
        assert hasattr(lib, prefix + name)
    for private in ("model_outputs", "model_initialize", "core_do_step"):
        assert not hasattr(lib, private), f"{private} leaks out of the shared library"


def test_fmpy_simulates_the_fmi3_counter(build_test_fmu) -> None:
    r = fmpy.simulate_fmu(str(build_test_fmu("counter", "3.0")), start_values={"increment": 3},
                          output_interval=0.1, stop_time=0.5)
    assert list(r["count"]) == [0, 3, 6, 9, 12, 15]
    assert list(r["even"]) == [True, False, True, False, True, False]


def test_start_value_of_the_wrong_type_is_a_config_error(tmp_path: Path) -> None:
    source = tmp_path / "counter"
    shutil.copytree(TEST_FMUS_DIR / "counter", source)
    text = (source / "model.toml").read_text().replace("start = 1\n", 'start = "one"\n')
    (source / "model.toml").write_text(text)
    with pytest.raises(ConfigError, match="'one' of 'increment' is not of type Integer"):
        fb.build_fmu(source, "2.0", out_dir=tmp_path / "out")
