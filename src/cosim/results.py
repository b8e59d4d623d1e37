"""Writing results: CSV at full precision plus a JSON sidecar, both atomically."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from .errors import InputError
from .master import Result

_UMASK = os.umask(0)
os.umask(_UMASK)


def check_writable(path: Path) -> None:
    """Fail early, before a run, if ``path`` cannot become a file."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"output {path} is a folder, not a file")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise InputError(f"output {path}: {parent} is not a folder")
            break


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (temporary file in the same folder, then rename)."""
    check_writable(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; results are ordinary files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def csv_text(result: Result) -> str:
    """CSV with a header of exact variable names; numbers in shortest round-trip form."""
    lines = [",".join(result.columns)]
    lines += [",".join(map(repr, row)) for row in result.data.tolist()]
    return "\n".join(lines) + "\n"


def sidecar_path(csv_path: Path) -> Path:
    """``name.json`` beside ``name.csv``."""
    return csv_path.with_suffix(".json")


def write(result: Result, csv_path: Path) -> Path:
    """Write ``csv_path`` and its JSON sidecar (units, provenance); return the CSV path."""
    csv_path = Path(csv_path)
    meta = {**result.metadata, "complete": result.complete, "rows": len(result.data),
            "units": result.units}
    write_text(csv_path, csv_text(result))
    write_text(sidecar_path(csv_path), json.dumps(meta, indent=2) + "\n")
    return csv_path


def incomplete_path(csv_path: Path) -> Path:
    """``name.incomplete.csv`` beside the requested ``name.csv``."""
    csv_path = Path(csv_path)
    return csv_path.with_name(f"{csv_path.stem}.incomplete.csv")
