"""Test FMUs made from built ones by editing their modelDescription.xml (capabilities, interfaces)."""
from __future__ import annotations

import zipfile
from collections.abc import Callable
from pathlib import Path


def patch_model_description(src: Path, dst: Path, edit: Callable[[bytes], bytes]) -> Path:
    """Copy the FMU `src` to `dst` with its modelDescription.xml passed through `edit`."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            zout.writestr(item, edit(data) if item.filename == "modelDescription.xml" else data)
    return dst


def strip_co_simulation(src: Path, dst: Path) -> Path:
    """Copy the FMU `src` to `dst` without its CoSimulation element: a model-exchange-only FMU."""
    import re

    def edit(data: bytes) -> bytes:
        text = re.sub(r"<CoSimulation\b[^>]*/>", "", data.decode("utf-8"))
        return re.sub(r"<CoSimulation\b.*?</CoSimulation>", "", text, flags=re.S).encode("utf-8")
    return patch_model_description(Path(src), Path(dst), edit)


def fixed_step_sampler(build_test_fmu: Callable[..., Path], dst: Path) -> Path:
    """tests/fmus/sampler (FMI 3.0) declaring fixedInternalStepSize = 10 ms, the step it samples at."""
    return patch_model_description(build_test_fmu("sampler", "3.0"), dst,
                                   lambda d: d.replace(b"<CoSimulation", b'<CoSimulation fixedInternalStepSize="0.01"', 1))


def rebuilt_test_fmu(name: str, edits: dict[str, tuple[str, str]], work: Path) -> Path:
    """tests/fmus/<name> (FMI 3.0) built afresh in `work` with text replaced in its sources: {file: (old, new)}."""
    import shutil

    from fmus.build import build_fmu

    src = work / name
    shutil.copytree(Path(__file__).resolve().parent / "fmus" / name, src)
    for file, (old, new) in edits.items():
        text = (src / file).read_text()
        assert old in text, (file, old)
        (src / file).write_text(text.replace(old, new))
    return build_fmu(src, "3.0", out_dir=work / "built")
