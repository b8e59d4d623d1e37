"""Runs on Dask workers that share no filesystem with the client.

The client prepares each job (:meth:`~cosim.campaigns.jobs.Job.prepare`: the scenario file, its
``base`` chain, the controller's parameter sets, every layer applied) and sends the result
as data: a :class:`Parcel`. The files the run reads, its FMUs and the files its string
parameters name, travel as bytes, addressed by their SHA-256: each is sent to the cluster
once (``client.scatter``) and written once into each worker's instance-pool folder, where
every later run finds it. A worker therefore needs only this package installed, never the
client's paths.

The task a worker runs is :func:`entry`, sent by value: it imports nothing of this package
before it has checked that the package is there, so that a worker without it, or with
another version, gives one error row (``error_kind = "environment"``) instead of a worker
that cannot read its task (Dask then loses the worker and the campaign waits for ever).
"""

from __future__ import annotations

import hashlib
import os
import pickle
import tempfile
import types
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from dataclasses import replace as dataclass_replace
from pathlib import Path
from typing import Any

from cosim import __version__, api
from cosim.base import files, plugins
from cosim.base.errors import ResourceError
from cosim.campaigns.criteria import Criterion
from cosim.campaigns.jobs import Job, check_expected, evaluate_prepared, failure_row, process_pool
from cosim.config.scenario import Scenario
from cosim.fmi import fingerprint


def versions() -> dict[str, str]:
    """What a worker must share with the client for its rows to mean the same: the
    engine's version and the metrics (with units) its plugins compute."""
    units = plugins.registry().metric_units()
    return {
        "engine": __version__,
        "metrics": hashlib.sha256(repr(sorted(units.items())).encode()).hexdigest()[:12],
    }


@dataclass(frozen=True)
class Parcel:
    """A prepared job as data: ``payload`` is the pickled scenario whose files are named
    by digest (``fmus``: component -> digest; ``files``: (component, parameter) ->
    digest and suffix)."""

    run_id: str
    payload: bytes
    fmus: Mapping[str, str]
    files: Mapping[tuple[str, str], str]
    criteria: tuple[Criterion, ...] = ()

    @property
    def digests(self) -> set[str]:
        """The content this run reads (``<digest><suffix>`` names)."""
        return {*self.fmus.values(), *self.files.values()}


class Packer:
    """Turns jobs into parcels on the client, reading each file once while it is unchanged
    (``send`` is called once per new content, with its name and bytes)."""

    def __init__(self, send: Callable[[str, bytes], None]) -> None:
        self.send = send
        self._named: dict[tuple[str, int, int], str] = {}  # (path, mtime, size) -> name

    def _blob(self, path: Path) -> str:
        """The content name of the file at ``path`` (``<sha256><suffix>``), sent if new."""
        try:
            stat = path.stat()
            key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
            if key not in self._named:
                data = files.read_bounded(path, "result", "file", pipes=False)
                name = hashlib.sha256(data).hexdigest() + path.suffix
                self.send(name, data)
                self._named[key] = name
        except OSError as exc:
            raise ResourceError(f"{path} cannot be read: {exc.strerror or exc}") from None
        return self._named[key]

    def pack(self, job: Job) -> Parcel | dict:
        """The parcel of ``job``, or its error row when it cannot be prepared here."""
        sc = None
        try:
            sc = job.prepare()
            check_expected(job, sc)  # here: the worker runs exactly the bytes read now
            fmus, named, comps = {}, {}, []
            for comp in sc.components:
                fmus[comp.name] = self._blob(comp.fmu)
                for name, file in fingerprint.named_files(comp.parameters):
                    named[comp.name, name] = self._blob(file)
                comps.append(dataclass_replace(comp, fmu=Path(fmus[comp.name])))
            shipped = dataclass_replace(sc, components=tuple(comps), extracted=None)
            return Parcel(job.run_id, pickle.dumps(shipped), fmus, named, job.criteria)
        except Exception as exc:
            return failure_row(job.run_id, exc)
        finally:
            if sc is not None:
                api.cleanup(sc)


def unpack(parcel: Parcel, blobs: Mapping[str, bytes], folder: Path) -> Scenario:
    """The parcel's scenario with its files written below ``folder`` (each once)."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in parcel.digests:
        target = folder / name
        if not target.is_file():
            fd, temporary = tempfile.mkstemp(dir=folder, prefix=f".{name}.", suffix=".tmp")
            with os.fdopen(fd, "wb") as handle:
                handle.write(blobs[name])
            os.replace(temporary, target)  # atomic: another thread may read it at once
    sc: Scenario = pickle.loads(parcel.payload)
    comps = []
    for comp in sc.components:
        values = {
            name: str(folder / parcel.files[comp.name, name])
            for name in comp.parameters
            if (comp.name, name) in parcel.files
        }
        comps.append(
            dataclass_replace(
                comp, fmu=folder / parcel.fmus[comp.name], parameters={**comp.parameters, **values}
            )
        )
    return dataclass_replace(sc, components=tuple(comps))


def run(
    run_id: str, wanted: Mapping[str, str], parcel: bytes, blobs: Mapping[str, bytes], root: str
) -> dict:
    """A worker's half of :func:`entry`: check the versions, unpack and run the parcel."""
    have = versions()
    if dict(wanted) != have:
        differ = [f"{k} {have.get(k)} (client {v})" for k, v in wanted.items() if have.get(k) != v]
        return {
            "run_id": run_id,
            "error": "this Dask worker runs another auv-cosim than the client: "
            f"{', '.join(differ)}; install the client's version on the workers",
            "error_kind": "environment",
            "wall_time": 0.0,
        }
    unpacked: Parcel = pickle.loads(parcel)
    return evaluate_prepared(
        run_id,
        lambda: unpack(unpacked, blobs, process_pool(root).root / "files"),
        root,
        criteria=unpacked.criteria,
    )


def _entry(run_id, wanted, parcel, blobs, root):  # pragma: no cover - runs on a worker
    """The task sent to Dask by value: everything it needs is imported inside."""
    try:
        from cosim.campaigns import remote
    except Exception as exc:
        return {
            "run_id": run_id,
            "error": f"this Dask worker cannot import the engine: {type(exc).__name__}: "
            f"{exc}; install auv-cosim on the workers",
            "error_kind": "environment",
            "wall_time": 0.0,
        }
    return remote.run(run_id, wanted, parcel, blobs, root)


def entry() -> Any:
    """:func:`_entry` as a function Dask pickles by value (its module is not imported on
    the worker to unpickle it)."""
    function = types.FunctionType(_entry.__code__, {"__builtins__": __builtins__}, "_entry")
    function.__module__ = "__main__"
    function.__qualname__ = "cosim_remote_entry"
    return function
