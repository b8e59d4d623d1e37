"""Reading an FMU file's model description: the one check that a file is a usable FMU."""

from __future__ import annotations

from pathlib import Path

from fmpy import read_model_description
from fmpy.model_description import ModelDescription

from .errors import CosimError, ResourceError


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
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises plain Exceptions for broken archives
        raise error(f"{label} is not a readable FMU: {exc}") from None
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise error(f"{label} is not an FMI 2.0 co-simulation FMU")
    return md
