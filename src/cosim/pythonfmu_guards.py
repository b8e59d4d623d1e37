"""Guards for pythonfmu FMUs, which all run in this one interpreter and ``sys.modules``.

pythonfmu 0.7 runs each instance's slave script afresh, but the modules and packages
bundled beside it are imported once, by name, and each instance appends its ``resources``
folder to ``sys.path``. So an FMU whose bundled module has the name of one already loaded
from elsewhere would silently run that other code (:func:`python_conflict` refuses it), and
``sys.path`` would grow by one entry per instance (:func:`dedupe_resources`,
:func:`forget_resources`).
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

#: Attribute set on a bundled module, once loaded through the master: the digest of the
#: code it was loaded from (its folder may be gone by the time another FMU asks).
DIGEST = "__cosim_digest__"


def bundled_modules(unzipdir: str) -> dict[str, Path]:
    """The importable names an extracted pythonfmu FMU bundles beside its slave script
    (empty for another kind of FMU; ``pythonfmu`` itself is not counted)."""
    resources = Path(unzipdir) / "resources"
    script_file = resources / "slavemodule.txt"
    if not script_file.is_file():
        return {}
    script = script_file.read_text(errors="replace").strip()
    found = {}
    for entry in sorted(resources.iterdir()):
        if entry.suffix == ".py":
            name = entry.stem
        elif (entry / "__init__.py").is_file():
            name = entry.name
        else:
            continue
        if name not in (script, "pythonfmu"):
            found[name] = entry
    return found


def python_conflict(unzipdir: str, warnings: list[str]) -> str | None:
    """Why this pythonfmu FMU would run code another FMU loaded, or None.

    A bundled name already in ``sys.modules`` with other content is a conflict; a module
    loaded from a folder since removed, whose digest was never recorded, gets a warning.
    """
    for name, entry in bundled_modules(unzipdir).items():
        loaded = sys.modules.get(name)
        origin = getattr(loaded, "__file__", None)
        if loaded is None or origin is None:
            continue
        origin_path = Path(origin)
        theirs = origin_path.parent if origin_path.name == "__init__.py" else origin_path
        known = getattr(loaded, DIGEST, None) or (_digest(theirs) if theirs.exists() else None)
        if known is None:
            warnings.append(
                f"warning: FMU module {name!r} was loaded from {theirs}, which is "
                "gone: not checked against this FMU's"
            )
            continue
        if known != _digest(entry):
            return f"its Python module {name!r} differs from the one already loaded from {theirs}"
    return None


def mark_loaded(unzipdir: str) -> None:
    """After an instance was made: record on each module it loaded the digest of its code."""
    for name, entry in bundled_modules(unzipdir).items():
        loaded = sys.modules.get(name)
        if loaded is not None and getattr(loaded, DIGEST, None) is None:
            setattr(loaded, DIGEST, _digest(entry))


def _digest(path: Path) -> str:
    files = [path] if path.is_file() else sorted(path.rglob("*.py"))
    digest = hashlib.sha256()
    for file in files:
        digest.update(str(file.relative_to(path.parent if path.is_file() else path)).encode())
        digest.update(file.read_bytes())
    return digest.hexdigest()


def _resources(unzipdir: str) -> str:
    return os.path.normpath(os.path.join(unzipdir, "resources"))


def dedupe_resources(unzipdir: str) -> None:
    """Keep one ``sys.path`` entry for the FMU's resources (pythonfmu adds one per instance)."""
    mine = _resources(unzipdir)
    hits = [i for i, p in enumerate(sys.path) if os.path.normpath(p) == mine]
    for i in reversed(hits[1:]):
        del sys.path[i]


def forget_resources(unzipdir: str) -> None:
    """Remove the FMU's resources folder from ``sys.path`` (its extraction goes away)."""
    mine = _resources(unzipdir)
    sys.path[:] = [p for p in sys.path if os.path.normpath(p) != mine]
