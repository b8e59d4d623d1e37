"""FMU archives extracted once and instances kept across the runs of one process, and the
logger callbacks every instance calls.

An FMU keeps the callback pointer it was instantiated with, so the callbacks of an instance
must outlive it; after ``fmi2Fatal`` an instance is never called again, not even freed
(FMI 2.0, 2.1.3), and its callbacks are kept for the life of the process
(:func:`keep_forever`): the FMU may still call its logger.
"""

from __future__ import annotations

import atexit
import ctypes
import shutil
import tempfile
from pathlib import Path
from typing import Any

from fmpy import calloc, free
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy
from fmpy.model_description import ModelDescription

from cosim.base import scratch
from cosim.base.archives import safe_extract
from cosim.base.errors import ResourceError
from cosim.config import paths
from cosim.config.scenario import Component
from cosim.fmi.fmu_files import model_description
from cosim.fmi.instance import Instance
from cosim.fmi.pythonfmu_guards import forget_resources
from cosim.fmi.versions import Logger, free_instance

#: What abandoned FMUs may still call: kept alive until the process ends, on purpose.
_KEPT: list[Any] = []


def keep_forever(thing: Any) -> None:
    """Keep ``thing`` (callbacks, instances of an FMU that returned fmi2Fatal) alive."""
    _KEPT.append(thing)


class Callbacks:
    """fmi2CallbackFunctions whose logger keeps each instance's messages, and FMI 3.0's
    per-instance log callbacks (:meth:`logger`) that do the same.

    ``instances`` (instance name to :class:`Instance`) may be replaced between runs: an
    FMU keeps the callback pointer it was instantiated with, so pooled instances share one.
    """

    def __init__(self, instances: dict[str, Instance]) -> None:
        self.instances = instances

        def logger(env, name, status, category, message):
            text = message.decode(errors="replace") if message else ""
            self.keep(name.decode(errors="replace") if name else "", status, text)

        self.functions = fmi2CallbackFunctions()
        self.functions.logger = fmi2CallbackLoggerTYPE(logger)
        self.functions.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.functions.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(self.functions))

    def keep(self, name: str, status: int, text: str) -> None:
        """Keep a message of the instance ``name`` (of this run) on it."""
        inst = self.instances.get(name)
        if inst is not None:
            inst.log.append(text)
            if status >= 3:  # error, fatal
                inst.errors.append(text)

    def logger(self, name: str) -> Logger:
        """The log callback of the FMI 3.0 instance ``name`` (FMI 3.0 passes no name)."""
        return lambda status, text: self.keep(name, status, text)


def component_description(component: Component) -> ModelDescription:
    """The model description of the component's FMU; a missing FMU of the build folder is
    a :class:`ResourceError` that says to build it."""
    path = component.fmu
    if not path.is_file():
        built_here = path.parent.resolve() == paths.fmu_dir().resolve()
        hint = (
            ": build them (python -m cosim build; --fmi-version 3 for FMI 3.0 builds) or set "
            "COSIM_FMU_DIR to the folder that holds them"
            if built_here
            else ""
        )
        raise ResourceError(f"FMU {path} of component {component.name!r} not found{hint}")
    return model_description(path)


def extract(component: Component, root: Path | None) -> tuple[ModelDescription, str]:
    """The FMU's model description and a new folder below ``root`` it is extracted into."""
    md = component_description(component)
    unzipdir = tempfile.mkdtemp(prefix=f"cosim-{component.name}-", dir=root)
    try:
        safe_extract(component.fmu, Path(unzipdir))  # refuses entries outside it first
    except BaseException:
        shutil.rmtree(unzipdir, ignore_errors=True)
        raise
    return md, unzipdir


class InstancePool:
    """FMU archives extracted once and instances kept across the runs of one process.

    A run takes an idle instance of the same FMU file and instance name if there is one and
    calls ``fmi2Reset`` on it (pythonfmu builds a new Python slave object on reset, so no
    state survives: a test checks runs are identical to fresh ones); otherwise it
    instantiates. A run that fails frees its instances instead of returning them.
    :meth:`close` frees every idle instance and removes the extracted archives.
    """

    def __init__(self, root: Path | None = None, reuse: bool = True) -> None:
        self.root = Path(tempfile.mkdtemp(prefix="cosim-pool-", dir=root))
        self.reuse = reuse  # False: archives extracted once, instances made and freed per run
        self.callbacks = Callbacks({})
        self._archives: dict[tuple, tuple[ModelDescription, str]] = {}
        self._idle: dict[tuple, list[Any]] = {}  # fmpy slaves
        self.instantiated = 0
        self.reused = 0

    @staticmethod
    def _file_key(path: Path) -> tuple:
        stat = path.stat()
        return (str(path.resolve()), stat.st_mtime_ns, stat.st_size)

    def archive(self, component: Component) -> tuple[ModelDescription, str]:
        """The FMU's model description and its extraction folder (extracted once)."""
        try:
            key = self._file_key(component.fmu)
        except OSError:
            component_description(component)  # names what is wrong (not found: build)
            raise
        if key not in self._archives:
            self._archives[key] = extract(component, self.root)
        return self._archives[key]

    def take(self, inst: Instance) -> Any:
        """An idle instance for ``inst``, already reset, or None."""
        idle = self._idle.get(self._key(inst))
        if not idle:
            return None
        slave = idle.pop()
        try:
            slave.reset()
        except FMICallException as exc:
            if exc.status < 4:
                free_instance(slave)
            else:  # after fatal: no call at all, not even a free; it may still log
                keep_forever(slave)
                self.abandon(inst.unzipdir)
            return None
        self.reused += 1
        return slave

    def give_back(self, inst: Instance, slave: Any) -> None:
        """Keep ``slave`` (terminated) for the next run (free it if not reusing)."""
        if self.reuse:
            self._idle.setdefault(self._key(inst), []).append(slave)
        else:
            free_instance(slave)

    def _key(self, inst: Instance) -> tuple:
        return (inst.unzipdir, inst.name, inst.interface)

    def abandon(self, unzipdir: str) -> None:
        """Forget (never call again) the idle instances of an FMU that returned fmi2Fatal."""
        for key in [k for k in self._idle if k[0] == unzipdir]:
            keep_forever(self._idle.pop(key))

    def close(self) -> None:
        """Free every idle instance; remove the extracted archives."""
        for idle in self._idle.values():
            for slave in idle:
                free_instance(slave)
        self._idle.clear()
        for _, unzipdir in self._archives.values():
            forget_resources(unzipdir)
        self._archives.clear()
        shutil.rmtree(self.root, ignore_errors=True)


_SHARED: list[InstancePool] = []


def shared() -> InstancePool:
    """This process's archives, extracted once per FMU file (path, size and time: a rebuilt
    FMU is extracted anew) into a locked temporary folder, for the runs that bring no pool
    of their own (``cosim.run_scenario`` called again and again). Instances are made and
    freed per run. :func:`release_shared` removes it (the command line does when a command
    ends; else at exit, or the next process if this one is killed)."""
    if not _SHARED or not _SHARED[0].root.is_dir():
        scratch.remove_abandoned("cosim-")  # of killed processes, of every kind
        _SHARED[:] = [InstancePool(scratch.hold("cosim-fmus-"), reuse=False)]
    return _SHARED[0]


def release_shared() -> None:
    """Free the shared pool's instances and remove its extracted archives."""
    while _SHARED:
        pool = _SHARED.pop()
        pool.close()
        scratch.release(pool.root.parent)


atexit.register(release_shared)
