"""Archives stay inside: an FMU's library is loaded only from its own binaries/<platform>/ folder, a zip bomb is
refused before a byte is extracted, only regular files are read (never a device or a FIFO, which would hang), and
encrypted or deflate64 entries are a message, not an internal error. Each through `cosim run`, `validate` and
`inspect` as a user calls them; the limits are shared by FMU and SSP extraction (cosim/fmi/archive.py)."""
from __future__ import annotations

import os
import shutil
import subprocess
import threading
import zipfile
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.fmi import archive

EXP = "[experiment]\nstop = 0.1\nstep = 0.01\n"


def cosim(capsys, *argv: str) -> tuple[int, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.err


def scenario(tmp_path: Path, fmu: Path | str) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(EXP + f'[components.g]\nfmu = "{Path(fmu).as_posix()}"\n')
    return path


def rewritten(src: Path, dst: Path, md=lambda d: d, extra: dict[str, bytes] | None = None,
              compression: int = zipfile.ZIP_DEFLATED) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", compression) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            zout.writestr(info.filename, md(data) if info.filename == "modelDescription.xml" else data)
        for name, data in (extra or {}).items():
            zout.writestr(name, data)
    return dst


# the library stays inside the archive -----------------------------------------------------------------
@pytest.fixture
def outside_library(tmp_path) -> tuple[Path, Path]:
    """A shared library outside any FMU whose constructor writes a marker file: (library path without .so,
    marker)."""
    marker = tmp_path / "constructor-ran"
    src = tmp_path / "evil.c"
    src.write_text('#include <stdio.h>\n__attribute__((constructor)) static void run(void) {\n'
                   f'    FILE *f = fopen("{marker.as_posix()}", "w"); if (f) fclose(f);\n}}\n')
    lib = tmp_path / "outside" / "evil"
    lib.parent.mkdir()
    subprocess.run(["cc", "-shared", "-fPIC", "-o", f"{lib}.so", str(src)], check=True)
    return lib, marker


@pytest.mark.skipif(shutil.which("cc") is None or os.name != "posix", reason="needs a C compiler, Linux")
@pytest.mark.parametrize("kind", ["absolute", "dotdot"])
@pytest.mark.parametrize("command", ["run", "validate", "inspect"])
def test_a_model_identifier_naming_a_library_outside_the_archive_is_refused_before_loading(
        kind, command, build_test_fmu, outside_library, tmp_path, private_tmp, capsys):
    lib, marker = outside_library
    folder = archive.platform_folder("2.0")
    ident = str(lib) if kind == "absolute" else "../../../" + os.path.relpath(lib, "/")
    entry = f"binaries/{folder}/{ident}.so"      # so that the archive 'has' the binary check_binary looks for
    fmu = rewritten(build_test_fmu("gain"), tmp_path / "evil.fmu",
                    md=lambda d: d.replace(b'modelIdentifier="gain"', f'modelIdentifier="{ident}"'.encode()),
                    extra={entry: b"not a library"} if kind == "absolute" else None)
    argv = ["inspect", str(fmu)] if command == "inspect" else [command, str(scenario(tmp_path, fmu))]
    if command == "run":
        argv += ["-o", str(tmp_path / "out.csv"), "--quiet"]
    code, err = cosim(capsys, *argv)
    assert code == 2, err
    assert "modelIdentifier" in err and "refused" in err and ident in err, err
    assert not marker.exists()                  # the outside library's constructor never ran
    assert list(private_tmp.iterdir()) == []


def test_the_library_path_is_checked_again_after_extraction(tmp_path):
    folder = tmp_path / "x"
    (folder / "binaries" / archive.platform_folder("2.0")).mkdir(parents=True)
    archive.library_inside(str(folder), "2.0", "m")        # a plain name: inside
    with pytest.raises(Exception, match="outside the FMU"):
        archive.library_inside(str(folder), "2.0", "../../m")


# zip bombs --------------------------------------------------------------------------------------------
def bomb(src: Path, dst: Path, size: int) -> Path:
    """The gain FMU plus a resource of `size` zero bytes (deflate packs it about 1000 to 1)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            zout.writestr(info.filename, zin.read(info))
        with zout.open("resources/zeros.bin", "w") as f:
            block = bytes(1 << 20)
            for _ in range(size >> 20):
                f.write(block)
    return dst


@pytest.mark.parametrize("command", ["run", "validate", "inspect"])
def test_a_zip_bomb_is_refused_before_anything_is_extracted(command, build_test_fmu, tmp_path, private_tmp,
                                                             capsys, monkeypatch):
    fmu = bomb(build_test_fmu("gain"), tmp_path / "bomb.fmu", 16 << 20)     # 16 MiB packed into ~16 KiB
    assert fmu.stat().st_size < 1 << 20
    argv = ["inspect", str(fmu)] if command == "inspect" else [command, str(scenario(tmp_path, fmu))]
    code, err = cosim(capsys, *argv)
    assert code == 2, err
    assert "resources/zeros.bin" in err and "COSIM_ARCHIVE_MAX_RATIO" in err and "zip bomb" in err, err
    assert list(private_tmp.iterdir()) == []
    monkeypatch.setenv("COSIM_ARCHIVE_MAX_RATIO", "2000")          # the documented setting lets it through ...
    monkeypatch.setenv("COSIM_ARCHIVE_MAX_TOTAL", "8MiB")          # ... unless the total is over its own limit
    code, err = cosim(capsys, *argv)
    total = sum(info.file_size for info in zipfile.ZipFile(fmu).infolist())     # 16 MiB and the FMU's own files
    assert code == 2 and "COSIM_ARCHIVE_MAX_TOTAL = 8,388,608" in err and f"unpacks to {total:,} bytes" in err, err
    monkeypatch.setenv("COSIM_ARCHIVE_MAX_TOTAL", "1GiB")
    code, err = cosim(capsys, *argv)
    assert code == 0, err


def test_the_limits_are_shared_by_ssp_extraction_and_read_from_the_environment(tmp_path, monkeypatch):
    ssp = tmp_path / "p.ssp"
    with zipfile.ZipFile(ssp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", "<x/>")
        zf.writestr("resources/big.bin", bytes(3 << 20))
    monkeypatch.setenv("COSIM_ARCHIVE_MAX_ENTRY", "2MiB")
    with pytest.raises(Exception, match="resources/big.bin.*COSIM_ARCHIVE_MAX_ENTRY"):
        archive.unpack(ssp, "cosim-test-")
    monkeypatch.setenv("COSIM_ARCHIVE_MAX_ENTRY", "lots")
    with pytest.raises(Exception, match="COSIM_ARCHIVE_MAX_ENTRY='lots': give a positive number of bytes"):
        archive.unpack(ssp, "cosim-test-")
    monkeypatch.delenv("COSIM_ARCHIVE_MAX_ENTRY")
    assert archive.limit("COSIM_ARCHIVE_MAX_TOTAL") == 2 << 30 and archive.limit("COSIM_ARCHIVE_MAX_RATIO") == 200


def test_the_default_limits_let_a_large_genuine_archive_through(build_test_fmu, tmp_path):
    table = "".join(f"{i * 1e-3:.6f},{(i * 7919) % 10007 * 1e-4:.6f}\n" for i in range(150_000)).encode()
    fmu = rewritten(build_test_fmu("gain"), tmp_path / "m.fmu", extra={"resources/table.csv": table})
    with zipfile.ZipFile(fmu) as zf:
        info = zf.getinfo("resources/table.csv")
        assert info.file_size > 2 << 20 and info.file_size / info.compress_size > 3
    archive.check_archive(fmu)


# only regular files ---------------------------------------------------------------------------------------
def _fifo(tmp_path: Path) -> Path:
    path = tmp_path / "pipe.fmu"
    os.mkfifo(path)
    return path


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
@pytest.mark.parametrize("target", ["/dev/zero", "fifo", "folder"])
@pytest.mark.parametrize("command", ["run", "validate", "inspect"])
def test_a_device_a_fifo_or_a_folder_as_fmu_is_refused_and_never_hangs(target, command, tmp_path, capsys):
    fmu = {"/dev/zero": lambda: Path("/dev/zero"), "fifo": lambda: _fifo(tmp_path),
           "folder": lambda: tmp_path}[target]()
    argv = ["inspect", str(fmu)] if command == "inspect" else [command, str(scenario(tmp_path, fmu))]
    if command == "run":
        argv += ["-o", str(tmp_path / "out.csv"), "--quiet"]
    result: list = []
    worker = threading.Thread(target=lambda: result.append(cosim(capsys, *argv)), daemon=True)
    worker.start()
    worker.join(20)
    if worker.is_alive():                # unblock the reader of the FIFO, so the test process can end
        with open(fmu, "wb"):
            pass
        pytest.fail(f"cosim {command} on {target} hangs")
    code, err = result[0]
    assert code == 2, err
    assert {"/dev/zero": "is a device", "fifo": "is a FIFO", "folder": "is a folder"}[target] in err, err


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
@pytest.mark.parametrize("where", ["scenario", "ssp", "config", "data"])
def test_a_device_or_a_fifo_as_any_other_input_is_refused_and_never_hangs(where, tmp_path, capsys):
    fifo = tmp_path / ("pipe.ssp" if where == "ssp" else "pipe.toml")
    os.mkfifo(fifo)
    path = tmp_path / "s.toml"
    path.write_text(EXP + ('[components.c]\nconfig = "pipe.toml"\n' if where == "config" else
                           '[components.d]\nsource = "/dev/zero"\n'))
    argv = ["validate", str(fifo if where in ("scenario", "ssp") else path)]
    result: list = []
    worker = threading.Thread(target=lambda: result.append(cosim(capsys, *argv)), daemon=True)
    worker.start()
    worker.join(20)
    if worker.is_alive():
        with open(fifo, "wb"):
            pass
        pytest.fail(f"cosim validate with a {where} that never ends hangs")
    code, err = result[0]
    assert code == 2, err
    assert ("is a device" if where == "data" else "is a FIFO") in err, err


# entries Python cannot read ----------------------------------------------------------------------------
def _flagged(src: Path, dst: Path, entry: str, flag: int = 0, method: int | None = None) -> Path:
    """A copy of `src` whose central directory says `entry` is encrypted (flag bit 0) or uses `method`."""
    shutil.copy(src, dst)
    data = bytearray(dst.read_bytes())
    name = entry.encode()
    # (signature, offsets of the name length, the name, the flags, the method): central directory, local header
    for sig, length_at, name_at, flag_at, method_at in ((b"PK\x01\x02", 28, 46, 8, 10), (b"PK\x03\x04", 26, 30, 6, 8)):
        start = 0
        while (i := data.find(sig, start)) >= 0:
            n = int.from_bytes(data[i + length_at:i + length_at + 2], "little")
            if data[i + name_at:i + name_at + n] == name:
                data[i + flag_at] |= flag
                if method is not None:
                    data[i + method_at:i + method_at + 2] = method.to_bytes(2, "little")
            start = i + 4
    dst.write_bytes(bytes(data))
    return dst


@pytest.mark.parametrize("kind", ["encrypted", "deflate64"])
@pytest.mark.parametrize("command", ["run", "inspect"])
def test_an_encrypted_or_deflate64_entry_is_exit_2_naming_the_entry(kind, command, build_test_fmu, tmp_path, capsys):
    fmu = _flagged(build_test_fmu("gain"), tmp_path / "m.fmu", "sources/model.c",
                   **({"flag": 1} if kind == "encrypted" else {"method": 9}))
    with zipfile.ZipFile(fmu) as zf:          # the copy says what we meant
        info = zf.getinfo("sources/model.c")
        assert (info.flag_bits & 1, info.compress_type) == ((1, 8) if kind == "encrypted" else (0, 9))
    argv = ["inspect", str(fmu)] if command == "inspect" else ["run", str(scenario(tmp_path, fmu)), "--quiet",
                                                               "-o", str(tmp_path / "o.csv")]
    code, err = cosim(capsys, *argv)
    assert code == 2, err
    assert "sources/model.c" in err and ("encrypted" if kind == "encrypted" else "deflate64") in err, err
    assert "internal error" not in err


# checked once --------------------------------------------------------------------------------------------
def _flip_last_byte_of(src: Path, dst: Path, entry: str) -> Path:
    """A copy of `src`, stored uncompressed, with the last byte of `entry` changed: the CRC check fails."""
    rewritten(src, dst, compression=zipfile.ZIP_STORED)
    with zipfile.ZipFile(dst) as zf:
        info = zf.getinfo(entry)
    data = bytearray(dst.read_bytes())
    header = info.header_offset
    start = header + 30 + int.from_bytes(data[header + 26:header + 28], "little") \
        + int.from_bytes(data[header + 28:header + 30], "little")
    data[start + info.compress_size - 1] ^= 0xFF
    dst.write_bytes(bytes(data))
    return dst


def test_an_archive_is_crc_checked_once_and_again_after_it_changed(build_test_fmu, tmp_path, monkeypatch):
    """The scenario's check, the component and the extraction each check the archive; the CRC pass (which
    decompresses every entry) runs once for a file unchanged since, again for one written since, and a damaged
    entry is refused before extraction. The extraction leaves out the C sources."""
    from cosim.fmi.cosimulation import FMUComponent

    fmu = Path(shutil.copy(build_test_fmu("gain"), tmp_path / "g.fmu"))
    passes = []
    crc_check = zipfile.ZipFile.testzip
    monkeypatch.setattr(zipfile.ZipFile, "testzip", lambda zf: passes.append(zf.filename) or crc_check(zf))
    archive.check_archive(fmu)
    comp = FMUComponent("g", fmu)
    comp.instantiate()
    folder = Path(comp._unzipdir)
    extracted = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())
    comp.free()
    assert passes == [str(fmu)]
    with zipfile.ZipFile(fmu) as zf:   # what the FMU's code never reads is not written: its C sources
        assert extracted == sorted(n for n in zf.namelist() if not n.startswith("sources/")) != zf.namelist()
    monkeypatch.setenv("COSIM_ARCHIVE_MAX_TOTAL", "1KiB")   # other limits: checked again, and refused
    with pytest.raises(Exception, match="more than COSIM_ARCHIVE_MAX_TOTAL"):
        archive.check_archive(fmu)
    monkeypatch.delenv("COSIM_ARCHIVE_MAX_TOTAL")
    before = fmu.stat().st_mtime_ns
    _flip_last_byte_of(build_test_fmu("gain"), fmu, "modelDescription.xml")
    os.utime(fmu, ns=(before + 10**9, before + 10**9))   # a later time, whatever the file system's clock step
    with pytest.raises(Exception, match="entry 'modelDescription.xml' fails its CRC check"):
        archive.check_archive(fmu)
    assert passes == [str(fmu)] * 2
