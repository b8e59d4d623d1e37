"""Reading an FMU file's model description: the one check that a file is a usable FMU."""

from __future__ import annotations

import zipfile
from pathlib import Path

from fmpy import read_model_description
from fmpy.model_description import ModelDescription

from .errors import CosimError, ResourceError

#: The largest model description read (the shipped FMUs': 4 KiB to 14 KiB) and the most
#: variables an FMU may declare (theirs: 10 to 49), so that a hostile or broken FMU cannot
#: take the memory of a campaign before its first step.
MAX_DESCRIPTION_BYTES = 64 * 2**20
MAX_VARIABLES = 100_000


def model_description(
    path: Path, error: type[CosimError] = ResourceError, owner: str = ""
) -> ModelDescription:
    """The model description of the FMI 2.0 co-simulation FMU at ``path``, or ``error``
    naming why not (missing, unreadable, another FMI version or kind). ``owner`` (e.g.
    ``of component 'x'``) goes into the message."""
    path = Path(path)
    label = f"FMU {path}" + (f" {owner}" if owner else "")
    if not path.is_file():
        raise error(f"{label} not found")
    try:
        with zipfile.ZipFile(path) as archive:
            size = archive.getinfo("modelDescription.xml").file_size
            if size > MAX_DESCRIPTION_BYTES:
                raise error(
                    f"{label}: its modelDescription.xml of {size / 2**20:.0f} MiB is larger "
                    f"than {MAX_DESCRIPTION_BYTES // 2**20} MiB; refused"
                )
            with archive.open("modelDescription.xml") as xml:
                declared = _count(xml, b"<ScalarVariable")
        if declared > MAX_VARIABLES:
            raise error(
                f"{label} declares {declared} variables, more than {MAX_VARIABLES}; refused"
            )
        md = read_model_description(str(path), validate=False)
    except CosimError:
        raise
    except Exception as exc:  # fmpy raises plain Exceptions for broken archives
        raise error(f"{label} is not a readable FMU: {exc}") from None
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise error(f"{label} is not an FMI 2.0 co-simulation FMU")
    return md


def _count(stream, token: bytes, chunk: int = 2**20) -> int:
    """How often ``token`` occurs in ``stream``, read in chunks (before any parse)."""
    found, tail = 0, b""
    while block := stream.read(chunk):
        data = tail + block
        found += data.count(token)
        tail = data[-(len(token) - 1) :]  # too short to hold a token: none counted twice
    return found
