"""Guards for pythonfmu and pythonfmu3 FMUs, which all run in this one interpreter and
``sys.modules``.

pythonfmu 0.7 (FMI 2.0) runs each instance's slave script afresh, but the modules and
packages bundled beside it are imported once, by name, and each instance appends its
``resources`` folder to ``sys.path``; pythonfmu3 (FMI 3.0) imports the slave script itself
once, by name, too, and puts its folder first on ``sys.path``. So an FMU whose bundled
module (or, where pythonfmu3 is involved, slave script) has the name of one already loaded
from elsewhere would silently run that other code: an FMI 3.0 FMU would get an FMI 2.0
FMU's class (:func:`python_conflict` refuses it); and ``sys.path`` would grow by one entry
per instance (:func:`dedupe_resources`, :func:`forget_resources`).
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

#: Attribute set on a bundled module, once loaded through the master: the digest of the
#: code it was loaded from (its folder may be gone by the time another FMU asks).
DIGEST = "__cosim_digest__"
#: Attribute set on a slave script loaded by a pythonfmu3 FMU (imported once, by name).
IMPORTED_ONCE = "__cosim_imported_once__"
#: The exporters' own packages, bundled in every FMU they build (the same code by version).
EXPORTERS = ("pythonfmu", "pythonfmu3")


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
        if name != script and name not in EXPORTERS:
            found[name] = entry
    return found


def slave_script(unzipdir: str) -> tuple[str, Path] | None:
    """The module name and file of the FMU's slave script, if it is a pythonfmu or
    pythonfmu3 FMU."""
    resources = Path(unzipdir) / "resources"
    try:
        name = (resources / "slavemodule.txt").read_text(errors="replace").strip()
    except OSError:
        return None
    script = resources / f"{name}.py"
    return (name, script) if name and script.is_file() else None


def imports_script_once(unzipdir: str) -> bool:
    """Whether the FMU imports its slave script once, by name (pythonfmu3)."""
    return (Path(unzipdir) / "resources" / "pythonfmu3").is_dir()


def python_conflict(unzipdir: str, warnings: list[str]) -> str | None:
    """Why this pythonfmu or pythonfmu3 FMU would run code another FMU loaded, or None.

    A bundled name already in ``sys.modules`` with other content is a conflict, and so is
    a slave script's name where either FMU is pythonfmu3 (which imports it once); a module
    loaded from a folder since removed, whose digest was never recorded, gets a warning.
    """
    script = slave_script(unzipdir)
    if script is not None:
        name, entry = script
        loaded = sys.modules.get(name)
        once = imports_script_once(unzipdir) or getattr(loaded, IMPORTED_ONCE, False)
        if loaded is not None and once and _known_digest(loaded) != _digest(entry):
            return (
                f"its slave script {name!r} has the name of one already loaded, with other "
                "code (pythonfmu3 imports it once, by name)"
            )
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
    """After an instance was made: record on each module it loaded the digest of its code
    (and on a pythonfmu3 slave script that it was imported once)."""
    script = slave_script(unzipdir)
    modules = list(bundled_modules(unzipdir).items()) + ([script] if script else [])
    for name, entry in modules:
        loaded = sys.modules.get(name)
        if loaded is not None and getattr(loaded, DIGEST, None) is None:
            setattr(loaded, DIGEST, _digest(entry))
    if script is not None and imports_script_once(unzipdir) and script[0] in sys.modules:
        setattr(sys.modules[script[0]], IMPORTED_ONCE, True)


def _known_digest(module) -> str | None:
    """The digest recorded on a loaded script, else that of its file if it is still there."""
    known = getattr(module, DIGEST, None)
    origin = getattr(module, "__file__", None)
    if known is None and origin is not None and Path(origin).is_file():
        known = _digest(Path(origin))
    return known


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
    """Keep one ``sys.path`` entry for the FMU's resources, last: pythonfmu appends one
    per instance, and pythonfmu3 puts one first, where the FMU's bundled modules would
    shadow those the host imports later (its own modules are in ``sys.modules`` by now)."""
    mine = _resources(unzipdir)
    hits = [i for i, p in enumerate(sys.path) if os.path.normpath(p) == mine]
    if hits:
        entry = sys.path[hits[0]]
        for i in reversed(hits):
            del sys.path[i]
        sys.path.append(entry)


def forget_resources(unzipdir: str) -> None:
    """Remove the FMU's resources folder from ``sys.path`` (its extraction goes away)."""
    mine = _resources(unzipdir)
    sys.path[:] = [p for p in sys.path if os.path.normpath(p) != mine]
