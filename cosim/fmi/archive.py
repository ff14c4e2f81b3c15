"""FMU archives checked before anything is loaded, and extracted only into a folder that is always removed.

Each check turns one way an FMU file can be broken into an FMUError a user can act on: the file is
missing, is not a zip, is a truncated zip, has an entry that would land outside the extraction
folder, lacks or has a malformed modelDescription.xml, or has no binary for this platform (the
message lists the platforms it has).
"""
from __future__ import annotations

import os
import platform
import posixpath
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree

from cosim.core.errors import FMUError, nearby_files

ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")

_FOLDERS: dict[str, int] = {}     # temporary folders not yet removed -> the process that made them
_CLEANUP_PID: list[int] = []      # the process whose exit hook is registered


def temp_folder(prefix: str) -> str:
    """A new temporary folder that is removed by remove(), or at the latest when this process exits.

    The exit hook (multiprocessing.util.Finalize, which also runs in pool workers, where atexit does
    not) only removes folders this very process made, so a forked child never touches its parent's.
    """
    folder = tempfile.mkdtemp(prefix=prefix)
    pid = os.getpid()
    _FOLDERS[folder] = pid
    if _CLEANUP_PID[:1] != [pid]:
        from multiprocessing import util

        util.Finalize(None, _remove_leftovers, exitpriority=1)
        _CLEANUP_PID[:] = [pid]
    return folder


def _remove_leftovers() -> None:
    pid = os.getpid()
    for folder, owner in list(_FOLDERS.items()):
        if owner == pid:
            remove(folder)


def _where(path: Path, name: str | None) -> str:
    return f"component {name!r}: " if name else ""


def unsafe_entry(entry: str) -> bool:
    """True for an archive entry that is absolute or climbs out of the folder it is extracted into."""
    if "\\" in entry or entry.startswith("/") or (len(entry) > 1 and entry[1] == ":"):
        return True
    return ".." in posixpath.normpath(entry).split("/")


def check_archive(path: str | Path, name: str | None = None) -> None:
    """Refuse a missing, non-zip, truncated or unsafe FMU, or one without a well-formed modelDescription.xml."""
    path = Path(path)
    where = _where(path, name)
    if not path.exists():
        raise FMUError(f"{where}FMU file {str(path)!r} does not exist{nearby_files(path, ('.fmu',))}")
    if path.is_dir():
        raise FMUError(f"{where}{str(path)!r} is a folder; give the .fmu file")
    with open(path, "rb") as f:
        magic = f.read(4)
    if not zipfile.is_zipfile(path):
        if magic in ZIP_MAGIC:
            raise FMUError(f"{where}{str(path)!r} is a truncated or damaged zip archive (its central directory "
                           "is missing); copy or export the FMU again")
        raise FMUError(f"{where}{str(path)!r} is not an FMU (not a zip archive)")
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
            bad = [n for n in names if unsafe_entry(n)]
            if bad:
                raise FMUError(f"{where}{str(path)!r} is refused: the archive entry {bad[0]!r} would be written "
                               "outside the extraction folder (absolute path or '..')")
            if "modelDescription.xml" not in names:
                shown = ", ".join(names[:8]) + (", ..." if len(names) > 8 else "")
                raise FMUError(f"{where}{str(path)!r} has no modelDescription.xml at its root "
                               f"(entries: {shown or 'none'})")
            damaged = zf.testzip()
            if damaged is not None:
                raise FMUError(f"{where}{str(path)!r} is damaged: entry {damaged!r} fails its CRC check")
            xml = zf.read("modelDescription.xml")
    except zipfile.BadZipFile as exc:
        raise FMUError(f"{where}{str(path)!r} is a damaged zip archive ({exc})") from None
    except (EOFError, OSError) as exc:
        raise FMUError(f"{where}{str(path)!r} is a truncated or damaged zip archive ({exc})") from None
    try:
        root = ElementTree.fromstring(xml)
    except ElementTree.ParseError as exc:
        line, column = exc.position
        raise FMUError(f"{where}modelDescription.xml of {str(path)!r} is not well-formed XML at line {line}, "
                       f"column {column + 1} ({str(exc).split(':')[0]})") from None
    if root.tag != "fmiModelDescription" or not root.get("fmiVersion"):
        raise FMUError(f"{where}modelDescription.xml of {str(path)!r} is not an FMI model description "
                       f"(root element <{root.tag}>, fmiVersion {root.get('fmiVersion')!r})")


def platform_folder(fmi_version: str) -> str:
    """binaries/<folder> for this machine and FMI version: linux64 style (FMI 2.0), x86_64-linux style (FMI 3.0)."""
    machine = platform.machine().lower()
    arch3 = {"amd64": "x86_64", "x86_64": "x86_64", "arm64": "aarch64", "aarch64": "aarch64",
             "i386": "x86", "i686": "x86"}.get(machine, machine)
    bits = "64" if sys.maxsize > 2 ** 32 else "32"
    system = sys.platform
    if fmi_version.startswith("2"):
        prefix = "win" if system.startswith("win") else "darwin" if system == "darwin" else "linux"
        return prefix + bits
    os_name = "windows" if system.startswith("win") else "darwin" if system == "darwin" else "linux"
    return f"{arch3}-{os_name}"


def shared_library_suffix() -> str:
    """The file suffix of a shared library on this platform."""
    return ".dll" if sys.platform.startswith("win") else ".dylib" if sys.platform == "darwin" else ".so"


def binary_entry(fmi_version: str, model_identifier: str) -> str:
    return f"binaries/{platform_folder(fmi_version)}/{model_identifier}{shared_library_suffix()}"


def check_binary(path: str | Path, fmi_version: str, model_identifier: str, name: str | None = None) -> None:
    """Refuse an FMU without a shared library for this platform; say which platforms it has."""
    path = Path(path)
    wanted = binary_entry(fmi_version, model_identifier)
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
    if wanted in names:
        return
    platforms = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2
                        and n.split("/")[1]})
    has_sources = any(n.startswith("sources/") and n.endswith(".c") for n in names)
    raise FMUError(f"{_where(path, name)}{str(path)!r} has no binary for this platform ({wanted}); it has "
                   f"binaries for: {', '.join(platforms) or 'no platform'}"
                   + ("; it ships C sources, so it could be recompiled for this platform" if has_sources else ""))


def extract(path: str | Path, name: str) -> str:
    """Extract the FMU into a new temporary folder cosim-<name>-*; the caller removes it (remove())."""
    check_archive(path, name)
    return unpack(path, f"cosim-{name}-")


def unpack(path: str | Path, prefix: str) -> str:
    """Extract the zip archive `path` into a new temporary folder (temp_folder: removed by remove(), or at
    the latest when this process exits). An entry that would land outside it, or a damaged archive, is an
    FMUError and leaves nothing behind."""
    folder = temp_folder(prefix)
    try:
        with zipfile.ZipFile(path) as zf:
            bad = [n for n in zf.namelist() if unsafe_entry(n)]
            if bad:
                raise FMUError(f"{str(path)!r} is refused: the archive entry {bad[0]!r} would be written outside "
                               "the extraction folder (absolute path or '..')")
            zf.extractall(folder)
    except (zipfile.BadZipFile, EOFError, OSError) as exc:   # is_zipfile only looks at the end record
        remove(folder)
        raise FMUError(f"{str(path)!r} is a damaged or truncated zip archive ({exc})") from None
    except BaseException:
        remove(folder)
        raise
    return folder


def remove(folder: str | None) -> None:
    """Remove a folder made by temp_folder or extract, ignoring one that is already gone."""
    if folder is not None:
        shutil.rmtree(folder, ignore_errors=True)
        _FOLDERS.pop(folder, None)
