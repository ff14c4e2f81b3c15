"""Build the hand-written test FMUs of tests/fmus_raw/<name>: <name>.c and its own modelDescription.xml."""
from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path
from paths import TESTS

RAW = TESTS / "fmus_raw"


def build_raw_fmu(folder: Path, out_dir: Path, fmi_version: str = "3.0") -> Path:
    """Compile folder/<name>.c with the system C compiler and zip it with folder/modelDescription.xml."""
    from fmus.build import find_compiler, fmi_headers_dir, platform_folder, shared_library_suffix

    name = folder.name
    library = out_dir / (name + shared_library_suffix())
    result = subprocess.run([*find_compiler(), "-std=c99", "-O2", "-fPIC", "-shared", "-Wall",
                             "-I", str(fmi_headers_dir()), str(folder / f"{name}.c"), "-o", str(library)],
                            capture_output=True, text=True)
    assert result.returncode == 0, f"compiling {name}.c failed:\n{result.stderr}"
    fmu = out_dir / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.write(folder / "modelDescription.xml", "modelDescription.xml")
        zf.write(library, f"binaries/{platform_folder(fmi_version)}/{library.name}")
        zf.write(folder / f"{name}.c", f"sources/{name}.c")
    return fmu


def build_all_types(fmi_version: str, out_dir: Path) -> Path:
    """The all-types Feedthrough: all_types2 (FMI 2.0) or all_types3 (FMI 3.0)."""
    return build_raw_fmu(RAW / ("all_types2" if fmi_version == "2.0" else "all_types3"), out_dir, fmi_version)
