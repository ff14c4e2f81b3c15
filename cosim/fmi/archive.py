"""FMU archives checked before anything is loaded, and extracted only into a folder that is always removed.

Each check turns one way an FMU file can be broken into an FMUError a user can act on: the file is
missing, is not a regular file (a folder, device, FIFO), is not a zip, is a truncated zip, has an entry
that would land outside the extraction folder, is encrypted or compressed by a method Python cannot read,
would unpack to more than the size limits allow (a zip bomb), lacks or has a malformed
modelDescription.xml, names its library by a path that leaves binaries/<platform>/, or has no binary for
this platform (the message lists the platforms it has). FMU and SSP archives share these checks.
"""
from __future__ import annotations

import os
import platform
import re
import stat
import posixpath
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree

from cosim.core.errors import ConfigError, FMUError, nearby_files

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

        from cosim.core import interrupts

        util.Finalize(None, _remove_leftovers, exitpriority=1)
        interrupts.on_emergency(_remove_leftovers)     # the watchdog ends the process without exit hooks
        _CLEANUP_PID[:] = [pid]
    return folder


def extraction_folder(path: str | Path) -> Path | None:
    """The temporary folder (made by temp_folder: an extracted FMU or SSP package) that `path` lies in, if any."""
    for folder in _FOLDERS:
        if Path(path).resolve().is_relative_to(Path(folder).resolve()):
            return Path(folder)
    return None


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


# Zip-bomb limits, checked on the sizes the archive declares before anything is decompressed (zipfile never
# writes more than an entry declares: a lie fails its CRC check). Raised by environment variables.
LIMITS = {"COSIM_ARCHIVE_MAX_TOTAL": 2 << 30,   # bytes unpacked in all
          "COSIM_ARCHIVE_MAX_ENTRY": 1 << 30,   # bytes unpacked by one entry
          "COSIM_ARCHIVE_MAX_RATIO": 200}       # unpacked / packed size of an entry above 1 MiB
_RATIO_FROM = 1 << 20
_UNITS = {"": 1, "k": 1 << 10, "kib": 1 << 10, "m": 1 << 20, "mib": 1 << 20, "g": 1 << 30, "gib": 1 << 30,
          "t": 1 << 40, "tib": 1 << 40}
_READABLE = (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA)
_METHODS = {9: "deflate64", 6: "implode", 93: "zstandard", 95: "xz", 98: "ppmd"}


def limit(variable: str) -> int:
    """A zip-bomb limit: the environment variable (a number, for sizes with KiB, MiB, GiB or TiB) or its default."""
    text = os.environ.get(variable)
    if text is None:
        return LIMITS[variable]
    match = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([a-zA-Z]*)\s*", text)
    unit = match.group(2).lower() if match else None
    if match is None or unit not in _UNITS or (unit and variable.endswith("RATIO")) or not float(match.group(1)) > 0:
        raise ConfigError(f"{variable}={text!r}: give a positive number" + (
            "" if variable.endswith("RATIO") else " of bytes, optionally with KiB, MiB, GiB or TiB (e.g. 4GiB)"))
    return int(float(match.group(1)) * _UNITS[unit])


def _too_big(size: int, variable: str, what: str) -> str:
    return (f"{what} {size:,} bytes, more than {variable} = {limit(variable):,} allows (refused before extracting, "
            f"as a zip bomb would be; if the archive is genuine, raise the limit: {variable}=...)")


def check_entries(zf: zipfile.ZipFile, path: Path, where: str = "") -> None:
    """Refuse an archive that cannot be extracted safely: an entry outside the folder, an encrypted entry, an
    unreadable compression method, or sizes beyond the zip-bomb limits."""
    infos = zf.infolist()
    bad = [i.filename for i in infos if unsafe_entry(i.filename)]
    if bad:
        raise FMUError(f"{where}{str(path)!r} is refused: the archive entry {bad[0]!r} would be written "
                       "outside the extraction folder (absolute path or '..')")
    for info in infos:
        if info.flag_bits & 0x1:
            raise FMUError(f"{where}{str(path)!r}: the archive entry {info.filename!r} is encrypted; give an archive "
                           "without a password")
        if info.compress_type not in _READABLE:
            method = _METHODS.get(info.compress_type, f"method {info.compress_type}")
            raise FMUError(f"{where}{str(path)!r}: the archive entry {info.filename!r} is compressed with "
                           f"{method}, which cannot be read; zip it again with deflate (the default of zip tools)")
        if info.file_size > limit("COSIM_ARCHIVE_MAX_ENTRY"):
            raise FMUError(f"{where}{str(path)!r}: " + _too_big(info.file_size, "COSIM_ARCHIVE_MAX_ENTRY",
                                                                 f"the entry {info.filename!r} unpacks to"))
        ratio = info.file_size / max(info.compress_size, 1)
        if info.file_size > _RATIO_FROM and ratio > limit("COSIM_ARCHIVE_MAX_RATIO"):
            raise FMUError(f"{where}{str(path)!r}: the entry {info.filename!r} unpacks to {ratio:.0f} times its "
                           f"packed size, more than COSIM_ARCHIVE_MAX_RATIO = {limit('COSIM_ARCHIVE_MAX_RATIO')} "
                           "allows (refused before extracting, as a zip bomb would be; if the archive is genuine, "
                           "raise the limit: COSIM_ARCHIVE_MAX_RATIO=...)")
    total = sum(i.file_size for i in infos)
    if total > limit("COSIM_ARCHIVE_MAX_TOTAL"):
        raise FMUError(f"{where}{str(path)!r}: " + _too_big(total, "COSIM_ARCHIVE_MAX_TOTAL", "the archive unpacks to"))


def check_regular_file(path: Path, where: str = "") -> os.stat_result:
    """Refuse a path that is missing or is not a regular file (a folder, a device such as /dev/zero, a FIFO,
    a socket): reading one could block forever or never end. Returns the file's status."""
    from cosim.core.files import special_file      # here: fmus.build imports this module and nothing more

    try:
        status = path.stat()
        mode = status.st_mode
    except FileNotFoundError:
        raise FMUError(f"{where}FMU file {str(path)!r} does not exist{nearby_files(path, ('.fmu',))}") from None
    except OSError as exc:
        raise FMUError(f"{where}FMU file {str(path)!r} cannot be read ({exc.strerror or exc})") from None
    if stat.S_ISDIR(mode):
        raise FMUError(f"{where}{str(path)!r} is a folder; give the .fmu file")
    kind = special_file(path)
    if kind:
        raise FMUError(f"{where}{str(path)!r} is {kind}, not a regular file; give the .fmu file")
    return status


def check_container(path: str | Path, name: str | None = None) -> None:
    """The checks of an FMU file that read no entry: a regular file, a complete zip, entries safe to extract."""
    path = Path(path)
    where = _where(path, name)
    check_regular_file(path, where)
    with open(path, "rb") as f:
        magic = f.read(4)
    if not zipfile.is_zipfile(path):
        if magic in ZIP_MAGIC:
            raise FMUError(f"{where}{str(path)!r} is a truncated or damaged zip archive (its central directory "
                           "is missing); copy or export the FMU again")
        raise FMUError(f"{where}{str(path)!r} is not an FMU (not a zip archive)")
    try:
        with zipfile.ZipFile(path) as zf:
            check_entries(zf, path, where)
    except (zipfile.BadZipFile, EOFError, OSError) as exc:
        raise FMUError(f"{where}{str(path)!r} is a truncated or damaged zip archive ({exc})") from None


# Archives that passed check_archive, by _identity: a run opens an FMU's archive three times (the scenario's
# check, the component, the extraction), and the CRC pass of check_archive, which decompresses every entry, is
# the costly part (3 to 6 ms for a small FMU, more for a large one). unpack checks the entries again on the archive it extracts, and
# extraction verifies every CRC, so a file changed in a way its identity misses is still refused.
_CHECKED: set[tuple] = set()


def _identity(path: Path, status: os.stat_result) -> tuple:
    """The file as checked: its place, inode, size and times (a write changes ctime), and the zip-bomb limits."""
    return (str(path.resolve()), status.st_dev, status.st_ino, status.st_size, status.st_mtime_ns,
            status.st_ctime_ns, tuple(limit(v) for v in LIMITS))


def identity(path: str | Path) -> tuple:
    """What makes a file the same file for this process's caches: place, inode, size and times."""
    path = Path(path)
    return _identity(path, path.stat())


def check_archive(path: str | Path, name: str | None = None) -> None:
    """Refuse a missing, non-zip, truncated or unsafe FMU, or one without a well-formed modelDescription.xml.
    A file already checked in this process and unchanged since is not read again."""
    path = Path(path)
    where = _where(path, name)
    identity = _identity(path, check_regular_file(path, where))
    if identity in _CHECKED:
        return
    check_container(path, name)
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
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
    for interface in root:
        if interface.tag in ("CoSimulation", "ModelExchange", "ScheduledExecution"):
            check_identifier(path, root.get("fmiVersion", ""), interface.get("modelIdentifier", ""), name)
    _CHECKED.add(identity)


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


def check_identifier(path: str | Path, fmi_version: str, model_identifier: str, name: str | None = None) -> None:
    """Refuse a modelIdentifier that is not a plain file name: the library it names must lie in the archive's
    binaries/<platform>/ (an absolute path or '..' would load, and run, a library from anywhere)."""
    ident = str(model_identifier)
    if not ident or ident in (".", "..") or any(ch in ident for ch in '/\\:\0') or os.path.isabs(ident):
        raise FMUError(f"{_where(Path(path), name)}{str(path)!r} is refused: its modelIdentifier {ident!r} is not a "
                       f"plain name, so the library would not be {binary_entry(fmi_version, 'NAME')} inside the "
                       "FMU (the standard asks for a C identifier)")


def library_inside(folder: str, fmi_version: str, model_identifier: str, name: str | None = None) -> None:
    """After extraction: the library file resolves inside folder/binaries/<platform>/ (no link leads out)."""
    platform_dir = Path(folder, "binaries", platform_folder(fmi_version)).resolve()
    library = Path(folder, binary_entry(fmi_version, model_identifier)).resolve()
    if library.parent != platform_dir:
        raise FMUError(f"{_where(Path(folder), name)}the library {binary_entry(fmi_version, model_identifier)!r} "
                       f"resolves to {str(library)!r}, outside the FMU's {platform_dir.name} folder; refused")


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


# What an FMU's code never reads while it runs (the standard gives it binaries/ and resources/): its C sources
# and its documentation are not written to disk only to be removed again (each file and folder costs time at
# extraction and at removal: 3 ms per folder removed on a loaded ext4).
UNUSED_AT_RUN_TIME = ("sources/", "documentation/")


def extract(path: str | Path, name: str, library: tuple[str, str] | None = None) -> str:
    """Extract the FMU into a new temporary folder cosim-<name>-*; the caller removes it (remove()).
    `library` = (fmiVersion, modelIdentifier): the library that will be loaded must resolve inside the folder."""
    check_archive(path, name)
    folder = unpack(path, f"cosim-{name}-", skip=UNUSED_AT_RUN_TIME)
    if library is not None:
        try:
            library_inside(folder, *library, name)
        except BaseException:
            remove(folder)
            raise
    return folder


def unpack(path: str | Path, prefix: str, skip: tuple[str, ...] = ()) -> str:
    """Extract the zip archive `path`, but for the entries under the folders `skip`, into a new temporary folder
    (temp_folder: removed by remove(), or at the latest when this process exits). An entry that would land
    outside it, or a damaged archive, is an FMUError and leaves nothing behind."""
    folder = temp_folder(prefix)
    try:
        with zipfile.ZipFile(path) as zf:
            check_entries(zf, Path(path))
            zf.extractall(folder, [i for i in zf.infolist() if not i.filename.startswith(skip)])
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
