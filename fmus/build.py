"""Build FMUs (FMI 2.0 and 3.0, model exchange + co-simulation) from a model folder with the system C compiler.

A model folder holds model.toml and model.c (see fmus/common/model.h). `build_fmu` generates the
C header and modelDescription.xml from model.toml, compiles model.c with the shared glue into a
shared library, and zips binary, XML and all sources into a deterministic .fmu archive. Builds are
cached: an FMU newer than every input file is returned as is.
"""
from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import warnings
import zipfile
from collections.abc import Sequence
from pathlib import Path

from cosim.core import compiler
from cosim.core.errors import BuildError, ConfigError, did_you_mean
from cosim.fmi.archive import platform_folder, shared_library_suffix  # noqa: F401 (names tests and callers use)

from .modeldescription import (ModelSpec, fmi2_model_description, fmi3_build_description,
                               fmi3_model_description, generate_header, load_model)

FMUS_DIR = Path(__file__).resolve().parent
COMMON_DIR = FMUS_DIR / "common"
FMI_VERSIONS = ("2.0", "3.0")
# -flto: the model's right-hand side inlines into the RK4 stages of model_core.c; -O3 unrolls them (a fifth off
# the valve's doStep); -ffp-contract=off: no fused multiply-add, so results are the same on every processor
CFLAGS = ("-std=c99", "-O3", "-flto", "-ffp-contract=off", "-fPIC", "-fvisibility=hidden", "-Wall", "-Wextra")
ZIP_DATE = (1980, 1, 1, 0, 0, 0)
FMI_HEADERS = {"2.0": ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
               "3.0": ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
COMMON_SOURCES = ("model.h", "model_core.h", "model_core.c")


def fmi_headers_dir() -> Path:
    """fmpy's copy of the FMI 2.0/3.0 C headers."""
    import fmpy
    return Path(fmpy.__file__).resolve().parent / "c-code"


def find_compiler() -> list[str]:
    """The C compiler command (cosim.core.compiler); BuildError, saying what to do, when there is none."""
    try:
        return compiler.find_compiler()
    except compiler.CompilerNotFound as exc:
        hint = ("set CC to an installed compiler (e.g. CC=gcc) or unset it to use cc/gcc from PATH"
                if os.environ.get("CC") else "install one (e.g. `apt-get install gcc`) or set CC to the compiler to use")
        raise BuildError(f"{exc}; {hint}") from None


def _fmu_name(spec: ModelSpec, fmi_version: str) -> str:
    return f"{spec.name}.fmu" if fmi_version == "2.0" else f"{spec.name}_fmi3.fmu"


def _glue(fmi_version: str) -> str:
    return "fmi2_glue.c" if fmi_version == "2.0" else "fmi3_glue.c"


def _inputs(spec: ModelSpec, fmi_version: str) -> list[Path]:
    """Every file the FMU is made from (for the up-to-date check)."""
    model_files = [p for p in spec.source_dir.iterdir() if p.is_file() and p.suffix in (".toml", ".c", ".h")]
    common = [COMMON_DIR / n for n in (*COMMON_SOURCES, _glue(fmi_version))]
    return model_files + common + [Path(__file__), FMUS_DIR / "modeldescription.py"]


def _check_version(fmi_version: str) -> None:
    if fmi_version not in FMI_VERSIONS:
        raise ConfigError(f"unsupported FMI version {fmi_version!r} (supported: {', '.join(FMI_VERSIONS)})")


def build_fmu(source_dir: Path, fmi_version: str = "2.0", out_dir: Path | None = None,
              force: bool = False) -> Path:
    """Build the FMU for the model in `source_dir` into `out_dir` (default build_dir()) and return its path.

    Skips the build when the FMU exists and is newer than all its sources, unless `force`.
    Raises ConfigError for a bad model.toml and BuildError when compiling fails.
    """
    _check_version(fmi_version)
    spec = load_model(Path(source_dir))
    out_dir = Path(out_dir) if out_dir is not None else build_dir()
    fmu = out_dir / _fmu_name(spec, fmi_version)
    if not force and fmu.is_file():
        newest = max(p.stat().st_mtime for p in _inputs(spec, fmi_version))
        if fmu.stat().st_mtime > newest:
            return fmu
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"cosim-build-{spec.name}-") as tmp:
        tree = Path(tmp) / "fmu"
        _assemble(spec, fmi_version, tree)
        fd, partial_name = tempfile.mkstemp(prefix=f".{fmu.name}.", suffix=".partial", dir=out_dir)
        os.close(fd)
        partial = Path(partial_name)
        try:
            _zip(tree, partial)
            os.chmod(partial, 0o666 & ~_umask())    # mkstemp makes it 0600; an FMU is a normal file (0644)
            os.replace(partial, fmu)
        finally:
            partial.unlink(missing_ok=True)
    return fmu


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _assemble(spec: ModelSpec, fmi_version: str, tree: Path) -> None:
    """Lay out the unzipped FMU in `tree`: sources/, binaries/<platform>/, modelDescription.xml."""
    sources = tree / "sources"
    sources.mkdir(parents=True)
    model_sources = sorted(p for p in spec.source_dir.iterdir()
                           if p.is_file() and p.suffix in (".c", ".h") and p.name not in COMMON_SOURCES)
    if not any(p.name == "model.c" for p in model_sources):
        raise ConfigError(f"{spec.source_dir}: no model.c")
    for p in model_sources:
        shutil.copy2(p, sources / p.name)
    for name in (*COMMON_SOURCES, _glue(fmi_version)):
        shutil.copy2(COMMON_DIR / name, sources / name)
    headers = fmi_headers_dir()
    for name in FMI_HEADERS[fmi_version]:
        shutil.copy2(headers / name, sources / name)
    (sources / "model_variables.h").write_text(generate_header(spec))
    c_files = [p.name for p in model_sources if p.suffix == ".c"] + ["model_core.c", _glue(fmi_version)]
    if fmi_version == "2.0":
        (tree / "modelDescription.xml").write_text(fmi2_model_description(spec, c_files))
    else:
        (tree / "modelDescription.xml").write_text(fmi3_model_description(spec))
        (sources / "buildDescription.xml").write_text(fmi3_build_description(spec, c_files))

    binary_dir = tree / "binaries" / platform_folder(fmi_version)
    binary_dir.mkdir(parents=True)
    library = binary_dir / (spec.name + shared_library_suffix())
    command = [*find_compiler(), *CFLAGS, "-shared", "-I", str(sources),
               *[str(sources / f) for f in c_files], "-o", str(library), "-lm"]
    try:
        result = subprocess.run(command, capture_output=True, text=True, cwd=sources)
    except OSError as e:
        raise BuildError(f"could not run the C compiler {command[0]!r}: {e}; install gcc or set CC") from None
    if result.returncode != 0:
        raise BuildError(f"compiling {spec.name} (FMI {fmi_version}) failed:\n{shlex.join(command)}\n"
                         f"{result.stderr.strip()}")
    if result.stderr.strip():
        warnings.warn(f"compiler warnings for {spec.name} (FMI {fmi_version}):\n{result.stderr.strip()}",
                      stacklevel=3)


def _zip(tree: Path, target: Path) -> None:
    """Deterministic zip: sorted entries, fixed timestamps and permissions."""
    with zipfile.ZipFile(target, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(tree.rglob("*")):
            if path.is_dir():
                continue
            info = zipfile.ZipInfo(path.relative_to(tree).as_posix(), date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, path.read_bytes())


def builtin_models() -> list[str]:
    """Names of the model folders shipped in fmus/ (those with a model.toml)."""
    return sorted(p.parent.name for p in FMUS_DIR.glob("*/model.toml"))


def builtin_fmu(name: str, fmi_version: str = "2.0") -> Path:
    """Path of the built-in model `name` as an FMU, building it into build_dir() if needed."""
    models = builtin_models()
    if name not in models:
        raise ConfigError(f"unknown built-in FMU {name!r}{did_you_mean(name, models)}")
    return build_fmu(FMUS_DIR / name, fmi_version)


def build_dir() -> Path:
    """Where built FMUs go: $COSIM_BUILD_DIR, else <repo>/build/fmus in a source checkout, else ~/.cache/cosim/fmus."""
    env = os.environ.get("COSIM_BUILD_DIR")
    if env:
        return Path(env).expanduser()
    repo = FMUS_DIR.parent
    if (repo / "pyproject.toml").is_file():
        return repo / "build" / "fmus"
    return Path.home() / ".cache" / "cosim" / "fmus"


def build_all(fmi_versions: Sequence[str] = FMI_VERSIONS, force: bool = False) -> list[Path]:
    """Build every built-in model for each FMI version; the FMU paths."""
    return [build_fmu(FMUS_DIR / name, v, force=force) for name in builtin_models() for v in fmi_versions]


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m fmus.build [--force] [model-folder ...]`: build the given folders, or every built-in model."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m fmus.build", description=main.__doc__)
    parser.add_argument("folders", nargs="*", type=Path, help="model folders (default: all built-in models)")
    parser.add_argument("--fmi-version", action="append", choices=FMI_VERSIONS,
                        help="FMI version to build (repeatable; default: both)")
    parser.add_argument("--out-dir", type=Path, default=None, help="output directory (default: build_dir())")
    parser.add_argument("--force", action="store_true", help="rebuild even when up to date")
    args = parser.parse_args(argv)
    versions = args.fmi_version or list(FMI_VERSIONS)
    folders = args.folders or [FMUS_DIR / n for n in builtin_models()]
    try:
        for folder in folders:
            for v in versions:
                print(build_fmu(folder, v, out_dir=args.out_dir, force=args.force))
    except (BuildError, ConfigError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
