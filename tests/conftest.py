"""Shared pytest fixtures. Keep each fixture small and documented; others add theirs here too.

FMU fixtures build with the project's own builder (fmus.build.build_fmu) into
`fmus.build.build_dir() / "test-fmus"`; the builder's up-to-date check makes later sessions reuse
them, and nothing is ever downloaded.
"""
from __future__ import annotations

import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

import pytest

TEST_FMUS_DIR = Path(__file__).resolve().parent / "fmus"


@pytest.fixture(scope="session")
def fmu_build_dir() -> Path:
    """Directory the test FMUs are built into (a cache shared between sessions)."""
    from fmus.build import build_dir

    return build_dir() / "test-fmus"


@pytest.fixture(scope="session")
def build_test_fmu(fmu_build_dir: Path) -> Callable[..., Path]:
    """`build_test_fmu(name, fmi_version="2.0") -> Path` of the FMU for tests/fmus/<name>, built once per session.

    Test models: first_order_lag, dahlquist, gain, twin, integrator, counter, crasher, stopper, deadline, sampler;
    model exchange: van_der_pol, bouncing_ball, timed_decay, state_space;
    FMI 3.0 co-simulation with event mode and early return: ball_cs, switch_source, switch_consumer;
    clocks (event mode): clock_ticker, clock_counter; scheduled execution: scheduled
    (see tests/fmus/*/model.toml).
    """
    from fmus.build import build_fmu

    built: dict[tuple[str, str], Path] = {}

    def build(name: str, fmi_version: str = "2.0") -> Path:
        key = (name, fmi_version)
        if key not in built:
            built[key] = build_fmu(TEST_FMUS_DIR / name, fmi_version, out_dir=fmu_build_dir)
        return built[key]

    return build


@pytest.fixture
def spawn() -> Callable[..., "subprocess.Popen"]:
    """`spawn(args, **popen_options)`: a subprocess.Popen that the test's teardown kills if it is still running
    (a failed assertion must not leave a cosim process behind on the machine)."""
    import subprocess

    started: list[subprocess.Popen] = []

    def start(args, **options) -> subprocess.Popen:
        started.append(subprocess.Popen(args, **options))
        return started[-1]

    try:
        yield start
    finally:
        for proc in started:
            if proc.poll() is None:
                proc.kill()
            proc.wait(timeout=60)


@pytest.fixture(scope="session")
def me_only(build_test_fmu: Callable[..., Path], tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Path]:
    """`me_only(name, version)`: the test FMU for tests/fmus/<name> with its CoSimulation element removed
    (model exchange only; the models with events have none to remove)."""
    from patched_fmus import strip_co_simulation

    out = tmp_path_factory.mktemp("me_only")

    def make(name: str, version: str) -> Path:
        return strip_co_simulation(build_test_fmu(name, version), out / f"{name}_{version}.fmu")
    return make


@pytest.fixture(params=["c", "python"])
def me_path(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """The test twice: model-exchange components on their C path ("c", cosim.fmi.me_native) and with it
    unavailable, as without a compiler ("python": CVODE calls Python callbacks)."""
    if request.param == "python":
        import cosim.fmi.model_exchange as me
        monkeypatch.setattr(me, "library", lambda: "no compiler (test)")
    return request.param


@pytest.fixture
def private_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A temp dir of this test's own (TMPDIR and tempfile point at it): what a run leaves behind there is visible."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setenv("TMPDIR", str(folder))
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder
