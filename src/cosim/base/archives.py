"""Extracting untrusted archives (FMUs, SSP files) safely.

Refused before anything is written: entries that would land outside the target (absolute,
``..``, links, drive letters), more than :data:`MAX_ENTRIES` entries, and more than
:data:`MAX_BYTES` uncompressed in all (a small archive of a huge entry). A corrupt entry
(a bad CRC) or a full disk while extracting is one line naming the archive.
"""

from __future__ import annotations

import zipfile
import zlib
from pathlib import Path, PurePosixPath

from cosim.base.errors import ResourceError

#: The most an archive may hold uncompressed (an FMU with its resources is a few MB; an SSP
#: carries several FMUs).
MAX_BYTES = 2 * 2**30
MAX_ENTRIES = 100_000
_CHUNK = 2**20


def safe_extract(archive: Path, target: Path) -> None:
    """Extract ``archive`` into ``target``, checked first (see the module's docstring)."""
    try:
        zf = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, OSError) as exc:
        raise ResourceError(f"{archive} is not a readable archive: {exc}") from None
    with zf:
        check_entries(zf, archive)
        for info in zf.infolist():
            _extract_one(zf, info, target, archive)


def check_entries(zf: zipfile.ZipFile, archive: Path) -> None:
    """What :func:`safe_extract` refuses before writing anything, from the archive's
    directory alone (also for a command that only reads it: ``check``)."""
    infos = zf.infolist()
    if len(infos) > MAX_ENTRIES:
        raise ResourceError(f"{archive} has {len(infos)} entries, more than {MAX_ENTRIES}")
    total = sum(info.file_size for info in infos)
    if total > MAX_BYTES:
        raise ResourceError(
            f"{archive} would extract to {total / 2**30:.1f} GiB, more than "
            f"{MAX_BYTES / 2**30:.0f} GiB; refused"
        )
    for info in infos:
        name = PurePosixPath(info.filename.replace("\\", "/"))
        is_link = (info.external_attr >> 16) & 0o170000 == 0o120000
        if name.is_absolute() or ".." in name.parts or is_link or ":" in info.filename:
            raise ResourceError(
                f"{archive}: entry {info.filename!r} points outside the archive; refused"
            )


def _extract_one(zf: zipfile.ZipFile, info: zipfile.ZipInfo, target: Path, archive: Path) -> None:
    """One entry, read no further than its declared size (a lying header cannot grow it)."""
    path = target / info.filename
    try:
        if info.is_dir():
            path.mkdir(parents=True, exist_ok=True)
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        with zf.open(info) as src, open(path, "wb") as dst:
            left = info.file_size
            while True:
                chunk = src.read(min(_CHUNK, left + 1))
                if not chunk:
                    break
                left -= len(chunk)
                if left < 0:
                    raise ResourceError(
                        f"{archive}: entry {info.filename!r} is larger than "
                        "its header says; refused"
                    )
                dst.write(chunk)
        if info.external_attr >> 16 & 0o111:  # keep executables executable (binaries)
            path.chmod(0o755)
    except (zipfile.BadZipFile, zlib.error, EOFError, RuntimeError, NotImplementedError) as exc:
        raise ResourceError(f"{archive}: entry {info.filename!r} is corrupt: {exc}") from None
    except OSError as exc:  # a full disk, a file size limit: the caller removes the target
        raise ResourceError(
            f"{archive}: cannot extract {info.filename!r}: {exc.strerror or exc}"
        ) from None
