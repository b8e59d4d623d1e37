"""Fingerprints of what a run depends on, so that a resumed campaign or tune never mixes
results of other inputs.

A run depends on its scenario's files (the ``base`` chain and the parameter sets a
controller names: :attr:`~cosim.config.scenario.Scenario.sha256`), on the FMUs it runs, on its
input tables (:mod:`cosim.config.inputs`), on the parameter sets given on the command line (they
are in the run's id) and on this engine's version. An FMU is fingerprinted by its content:
every entry of the archive, with the model description's ``guid`` and
``generationDateAndTime`` left out, because every build writes new ones; an FMU rebuilt from
the same code has the same fingerprint.
"""

from __future__ import annotations

import hashlib
import json
import re
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path

from cosim import __version__
from cosim.base import files
from cosim.base.archives import MAX_BYTES, MAX_ENTRIES
from cosim.base.errors import ResourceError
from cosim.config.integration import Solver
from cosim.config.scenario import Component, Scenario

#: The attributes of ``fmiModelDescription`` a rebuild changes without changing the FMU.
_VOLATILE = re.compile(rb'\s(guid|generationDateAndTime)="[^"]*"')
_CACHE: dict[tuple[str, int, int], str] = {}  # (path, mtime_ns, size) -> digest


def fmu_digest(path: Path) -> str:
    """The content fingerprint of the FMU at ``path`` (cached while the file is unchanged)."""
    path = Path(path)
    try:
        stat = path.stat()
        key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
        if key in _CACHE:
            return _CACHE[key]
        digest = hashlib.sha256()
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
            if len(infos) > MAX_ENTRIES or sum(i.file_size for i in infos) > MAX_BYTES:
                raise ResourceError(
                    f"FMU {path} is larger than an FMU may be "
                    f"({MAX_BYTES / 2**30:.0f} GiB, {MAX_ENTRIES} entries)"
                )
            for info in sorted(infos, key=lambda i: i.filename):
                if info.is_dir():
                    continue
                digest.update(info.filename.encode() + b"\0")
                if info.filename == "modelDescription.xml":
                    data = _VOLATILE.sub(b"", archive.read(info))
                    digest.update(hashlib.sha256(data).digest())
                    continue
                entry = hashlib.sha256()
                with archive.open(info) as src:
                    for chunk in iter(lambda: src.read(2**20), b""):
                        entry.update(chunk)
                digest.update(entry.digest())
    except (
        OSError,
        zipfile.BadZipFile,
        zlib.error,
        EOFError,
        RuntimeError,
        NotImplementedError,
    ) as exc:  # RuntimeError: encrypted; NotImplemented: compression
        raise ResourceError(f"FMU {path} cannot be fingerprinted: {exc}") from None
    _CACHE[key] = digest.hexdigest()
    return _CACHE[key]


def parts(scenarios: list[Scenario]) -> dict[str, str]:
    """What the runs of these prepared scenarios depend on, by name: each scenario file's
    content, each component's FMU (and how it runs, if not as by default), and the
    engine's version."""
    found = {"engine": __version__}
    for sc in scenarios:
        found[f"scenario {sc.path.name}"] = sc.sha256
        for comp in sc.components:
            found[f"FMU {_where(comp.fmu, sc)} ({comp.name})"] = fmu_digest(comp.fmu)
            how = _how(comp)
            if how:  # how it is run: its interface, its solver, the names it is seen by
                found[f"how {comp.name} runs"] = how
            for name, file in named_files(comp.parameters):  # a table, say
                found[f"file {comp.parameters[name]} ({comp.name}.{name})"] = files.digest(file)
        for table in sc.inputs:  # read when the scenario was: the content it runs with
            found[f"input table {table.source} ({', '.join(table.to)})"] = table.sha256
    return found


def _how(comp: Component) -> str:
    """A digest of the component's interface, solver and names map ("" when all are the
    defaults, so that campaigns of earlier versions still resume)."""
    how: dict[str, object] = {}
    if comp.interface is not None:
        how["interface"] = comp.interface
    if comp.solver != Solver():
        how["solver"] = comp.solver.describe()
    if comp.names:
        how["names"] = comp.names
    if not how:
        return ""
    return hashlib.sha256(json.dumps(how, sort_keys=True).encode()).hexdigest()


def _where(fmu: Path, sc: Scenario) -> str:
    """The FMU's path as a name that stays the same across runs: inside an SSP archive
    (extracted anew for every run), relative to the archive."""
    if sc.extracted is not None and fmu.is_relative_to(sc.extracted):
        return f"{sc.path.name}:{fmu.relative_to(sc.extracted)}"
    return str(fmu)


def named_files(parameters: Mapping[str, object]) -> list[tuple[str, Path]]:
    """The parameters whose value is a string naming a regular file here, with the file:
    what a run reads besides its FMUs (fingerprinted, sent to Dask, carried by SSP)."""
    return [
        (name, Path(value))
        for name, value in parameters.items()
        if isinstance(value, str) and value and is_file(Path(value))
    ]


def is_file(path: Path) -> bool:
    """Whether ``path`` names a regular file here (never raises)."""
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


def combined(found: Mapping[str, str]) -> str:
    """One short fingerprint of all the parts."""
    text = json.dumps(sorted(found.items()))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def changes(before: Mapping[str, str], now: Mapping[str, str]) -> list[str]:
    """What differs between two sets of parts, in words (``scenario helix.toml changed``)."""
    out = []
    for name in sorted(set(before) | set(now)):
        if name not in now:
            out.append(f"{name} is gone")
        elif name not in before:
            out.append(f"{name} is new")
        elif before[name] != now[name]:
            out.append(
                f"{name} changed"
                if name != "engine"
                else f"the engine changed ({before[name]} -> {now[name]})"
            )
    return out
