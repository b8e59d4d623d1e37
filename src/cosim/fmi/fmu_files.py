"""Reading an FMU file's model description: the one check that a file is a usable FMU
(FMI 2.0 or 3.0, co-simulation or Model Exchange, with nothing this master cannot run:
:mod:`cosim.fmi.versions`)."""

from __future__ import annotations

import zipfile
from pathlib import Path

from fmpy import read_model_description
from fmpy.model_description import ModelDescription

from cosim.base.archives import check_entries
from cosim.base.errors import CosimError, ResourceError
from cosim.fmi.versions import MODEL_EXCHANGE, chosen_interface, major, unsupported

#: The largest model description read (the shipped FMUs': 4 KiB to 14 KiB) and the most
#: variables an FMU may declare (theirs: 10 to 49), so that a hostile or broken FMU cannot
#: take the memory of a campaign before its first step.
MAX_DESCRIPTION_BYTES = 64 * 2**20
MAX_VARIABLES = 100_000
#: Layered standards (``extra/<name>/``) whose FMUs this master cannot run, and why.
UNSUPPORTED_LAYERED = {
    "org.fmi-standard.fmi-ls-dae": (
        "implements the DAE layered standard (extra/org.fmi-standard.fmi-ls-dae): its "
        "algebraic variables need a DAE solver in the importer, which this master is not"
    )
}


def model_description(
    path: Path, error: type[CosimError] = ResourceError, owner: str = ""
) -> ModelDescription:
    """The model description of the FMI 2.0 or 3.0 FMU at ``path``, or
    ``error`` naming why not (missing, unreadable, another FMI version or kind, or what an
    FMI 3.0 FMU needs that the master lacks). ``owner`` (e.g.
    ``of component 'x'``) goes into the message."""
    path = Path(path)
    label = f"FMU {path}" + (f" {owner}" if owner else "")
    if not path.is_file():
        raise error(f"{label} not found")
    try:
        with zipfile.ZipFile(path) as archive:
            check_entries(archive, path)  # what extracting it would refuse
            size = archive.getinfo("modelDescription.xml").file_size
            if size > MAX_DESCRIPTION_BYTES:
                raise error(
                    f"{label}: its modelDescription.xml of {size / 2**20:.0f} MiB is larger "
                    f"than {MAX_DESCRIPTION_BYTES // 2**20} MiB; refused"
                )
            with archive.open("modelDescription.xml") as xml:
                scalars, references = _count(xml, (b"<ScalarVariable", b"valueReference"))
            layered = sorted(
                {
                    n.split("/")[1]
                    for n in archive.namelist()
                    if n.startswith("extra/") and n.count("/") > 1
                }
                & set(UNSUPPORTED_LAYERED)
            )
        # FMI 2.0 has one ScalarVariable per variable; FMI 3.0 names the types, and its
        # structure refers to variables by valueReference as well: both are bounded.
        declared, what = (scalars, "variables") if scalars else (references, "value references")
        if declared > MAX_VARIABLES:
            raise error(f"{label} declares {declared} {what}, more than {MAX_VARIABLES}; refused")
        md = read_model_description(str(path), validate=False)
    except CosimError:
        raise
    except (AttributeError, TypeError, KeyError, IndexError):  # fmpy on a foreign XML
        raise error(
            f"{label} is not a readable FMU: its modelDescription.xml is no FMI 2.0 or 3.0 "
            "model description"
        ) from None
    except Exception as exc:  # fmpy raises plain Exceptions for broken archives
        raise error(f"{label} is not a readable FMU: {exc}") from None
    if major(md) is None:
        raise error(f"{label} is FMI {md.fmiVersion}: the master runs FMI 2.0 and 3.0 FMUs")
    problem = unsupported(md)
    if problem:
        raise error(f"{label} is FMI {md.fmiVersion} but {problem}")
    if layered:
        raise error(f"{label} is FMI {md.fmiVersion} but {UNSUPPORTED_LAYERED[layered[0]]}")
    return md


def _count(stream, tokens: tuple[bytes, ...], chunk: int = 2**20) -> list[int]:
    """How often each of ``tokens`` occurs in ``stream``, read in chunks (before any
    parse)."""
    found, tail = [0] * len(tokens), b""
    keep = max(map(len, tokens)) - 1
    while block := stream.read(chunk):
        data = tail + block
        for i, token in enumerate(tokens):
            # a token ending in the kept tail was counted with the block before
            found[i] += data.count(token) - tail.count(token)
        tail = data[-keep:]  # too short to hold the longest token
    return found


def runs_exchanged(fmu: Path, wanted: str | None) -> bool:
    """Whether a component of ``fmu`` asking for the interface ``wanted`` (None: the
    default) runs as Model Exchange: asked to, or the FMU offers only that."""
    return chosen_interface(model_description(fmu), wanted) == MODEL_EXCHANGE
