"""Extracting untrusted archives (FMUs, SSP files) safely."""

from __future__ import annotations

import zipfile
from pathlib import Path, PurePosixPath

from .errors import ResourceError


def safe_extract(archive: Path, target: Path) -> None:
    """Extract ``archive`` into ``target``; refuse absolute, ``..`` and link entries first."""
    try:
        zf = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, OSError) as exc:
        raise ResourceError(f"{archive} is not a readable archive: {exc}") from None
    with zf:
        for info in zf.infolist():
            name = PurePosixPath(info.filename.replace("\\", "/"))
            is_link = (info.external_attr >> 16) & 0o170000 == 0o120000
            if name.is_absolute() or ".." in name.parts or is_link or ":" in info.filename:
                raise ResourceError(
                    f"{archive}: entry {info.filename!r} points outside the archive; refused"
                )
        zf.extractall(target)
