"""Build the hand-written all-types test FMUs (tests/fmus_raw/all_types2, all_types3) for the type tests."""
from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

RAW = Path(__file__).resolve().parent / "fmus_raw"


def build_all_types(fmi_version: str, out_dir: Path) -> Path:
    """Compile all_types2.c (FMI 2.0) or all_types3.c (FMI 3.0) and zip it with its modelDescription.xml."""
    from fmus.build import find_compiler, fmi_headers_dir, platform_folder, shared_library_suffix

    name = "all_types2" if fmi_version == "2.0" else "all_types3"
    folder = RAW / name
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
