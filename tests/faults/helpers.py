"""Helpers of the fault-injection tests."""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from conftest import helix_text
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy
from fmpy.model_description import ModelDescription

ROOT = Path(__file__).resolve().parents[2]
__all__ = ["helix_text"]
SCENARIOS = ROOT / "scenarios"


def cosim(
    *args: str, cwd: Path | None = None, timeout: float = 600, **popen
) -> subprocess.CompletedProcess:
    """``python -m cosim ARGS``, output captured."""
    return subprocess.run(
        [sys.executable, "-m", "cosim", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=os.environ.copy(),
        timeout=timeout,
        **popen,
    )


def scenario_with(tmp_path: Path, replace: dict[str, str], name: str = "faulty.toml") -> Path:
    """A copy of the helix scenario in ``tmp_path`` with text replaced (each must occur)."""
    text = helix_text()
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / name
    path.write_text(text)
    return path


@contextmanager
def logged_instance(
    path: Path, name: str, on_log: Callable[[int, str], None], folder: Path | None = None
) -> Iterator[tuple[FMU2Slave, ModelDescription]]:
    """An instantiated FMU (plain fmpy calls) whose log messages go to ``on_log(status,
    message)``; extracted below ``folder``, freed and removed at the end."""
    md = read_model_description(str(path))
    unzipdir = extract(str(path), tempfile.mkdtemp(prefix="faults-", dir=folder))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(
        lambda env, instance, status, category, message: on_log(status, message.decode())
    )
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(ctypes.byref(callbacks))
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzipdir,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=name,
    )
    slave.instantiate(callbacks=callbacks, loggingOn=True)
    try:
        yield slave, md
    finally:
        slave.fmi2FreeInstance(slave.component)
        shutil.rmtree(unzipdir, ignore_errors=True)


def mount_namespace() -> list[str] | None:
    """The command prefix that starts a process in a mount namespace of its own here (where
    it may mount a tmpfs), or None where that is not permitted."""
    if not shutil.which("unshare"):
        return None
    for prefix in (["unshare", "--mount"], ["unshare", "--user", "--map-root-user", "--mount"]):
        if subprocess.run([*prefix, "true"], capture_output=True).returncode == 0:
            return prefix
    return None


#: The address space a command fed a device (``/dev/zero``) may take: far more than any
#: command needs, far less than the machine has, so that a regression that reads the device
#: is a MemoryError in the test, never the machine's out-of-memory killer.
ADDRESS_SPACE = 3 * 2**30


def limited_address_space() -> None:
    """``preexec_fn`` of a command fed a device: its address space bounded."""
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))


def child_of(pid: int) -> int:
    """The guarded command's process (:mod:`cosim.cli.process_guard`), a child of ``pid``."""
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rpartition(")")[2].split()[1]) == pid:
                return int(entry.name)
    raise AssertionError(f"no child of {pid}")
