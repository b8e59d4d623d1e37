"""A generic fixed-step co-simulation master for FMI 2.0 co-simulation FMUs, on fmpy.

The master knows nothing about the models: it connects outputs to inputs by the scenario's
wiring, sets the scenario's parameters, and steps.

Coupling, stated once (a test pins it): the time grid is ``t_k = t0 + k h``. In
Gauss-Seidel (default) the components step in the scenario's order; at macro step k each
component's inputs are set from the newest outputs: those at ``t_{k+1}`` of components
earlier in the order, those at ``t_k`` of the others (feedback). In Jacobi every input at
step k sees outputs at ``t_k``. Each FMU gets one ``fmi2SetReal`` (all its inputs), one
``fmi2DoStep`` and one ``fmi2GetReal`` (all its outputs) per macro step, through
preallocated ctypes arrays.
"""

from __future__ import annotations

import ctypes
import shutil
import tempfile
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Real,
    fmi2ValueReference,
)
from fmpy.model_description import ModelDescription, ScalarVariable

from . import paths
from .archives import safe_extract
from .errors import InputError, SimulationError
from .scenario import Component, Scenario

Progress = Callable[[int, int], None]
MAX_INIT_PASSES = 20
PLATFORM = "linux64"  # the binaries this master loads (pythonfmu builds linux64, win64)
MAX_RECORD_BYTES = 4 * 2**30


@dataclass
class Result:
    """Recorded signals: ``data[:, 0]`` is time, ``columns`` names every column."""

    columns: list[str]
    data: np.ndarray
    units: dict[str, str]
    metadata: dict
    complete: bool = True
    signals: list[tuple[str, str]] = field(default_factory=list)  # (component, output)

    def to_dataframe(self):
        """The result as a pandas DataFrame (one column per signal, ``time`` first)."""
        import pandas as pd

        return pd.DataFrame(self.data, columns=self.columns)


class Divergence(SimulationError):
    """A recorded signal became non-finite; ``result`` holds the rows up to that point."""

    def __init__(self, message: str, result: Result) -> None:
        super().__init__(message)
        self.result = result


def _real_buffers(n: int, vrs: list[int]):
    vr = (fmi2ValueReference * n)(*vrs)
    values = (fmi2Real * n)()
    view = np.ctypeslib.as_array(values) if n else np.zeros(0)
    return vr, values, view


@dataclass
class _Instance:
    """One FMU instance and its preallocated exchange buffers."""

    component: Component
    md: ModelDescription
    unzipdir: str
    variables: dict[str, ScalarVariable]
    outputs: list[ScalarVariable]
    slave: FMU2Slave | None = None
    log: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.component.name

    def bind(self, inputs: list[int], sources: list[int], out_start: int) -> None:
        """Preallocate the set/get arrays: ``inputs`` vrs fed from buffer ``sources``."""
        self.in_src = np.array(sources, dtype=np.intp)
        self.in_vr, self.in_values, self.in_view = _real_buffers(len(inputs), inputs)
        vrs = [v.valueReference for v in self.outputs]
        self.out_vr, self.out_values, self.out_view = _real_buffers(len(vrs), vrs)
        self.out_start = out_start
        self.out_stop = out_start + len(vrs)


def _open(component: Component, stack: ExitStack) -> _Instance:
    path = component.fmu
    if not path.is_file():
        built_here = path.parent.resolve() == paths.fmu_dir().resolve()
        hint = ": run python build.py" if built_here else ""
        raise InputError(f"FMU {path} of component {component.name!r} not found{hint}")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises plain Exceptions for broken archives
        raise InputError(f"FMU {path} is not a readable FMU: {exc}") from None
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise InputError(f"FMU {path} is not an FMI 2.0 co-simulation FMU")
    unzipdir = tempfile.mkdtemp(prefix=f"cosim-{component.name}-")
    stack.callback(shutil.rmtree, unzipdir, True)
    safe_extract(path, Path(unzipdir))  # refuses entries outside the folder before writing
    binary = Path(unzipdir) / "binaries" / PLATFORM / f"{md.coSimulation.modelIdentifier}.so"
    if not binary.is_file():
        found = sorted(p.name for p in (Path(unzipdir) / "binaries").glob("*")) or ["none"]
        raise InputError(f"FMU {path} has no binary for {PLATFORM} (it has: "
                         f"{', '.join(found)})")
    variables = {v.name: v for v in md.modelVariables}
    outputs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    return _Instance(component, md, unzipdir, variables, outputs)


def _coerce(var: ScalarVariable, value, where: str):
    if var.type == "Real":
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(f"{where} is Real: give a number, not {value!r}")
        return float(value)
    if var.type == "Boolean":
        if not isinstance(value, bool):
            raise InputError(f"{where} is Boolean: give true or false, not {value!r}")
        return value
    if var.type == "String":
        if not isinstance(value, str):
            raise InputError(f"{where} is a String: give text, not {value!r}")
        return value
    if var.type in ("Integer", "Enumeration"):
        if not isinstance(value, int | float) or isinstance(value, bool) or \
                not float(value).is_integer():
            raise InputError(f"{where} is an {var.type}: give a whole number, not {value!r}")
        return int(value)
    raise InputError(f"{where} has unsupported type {var.type}")


class _Callbacks:
    """fmi2CallbackFunctions whose logger keeps each instance's messages."""

    def __init__(self, instances: dict[str, _Instance]) -> None:
        from fmpy import calloc, free
        from fmpy.logging import addLoggerProxy

        def logger(env, name, status, category, message):
            inst = instances.get(name.decode(errors="replace") if name else "")
            if inst is not None:
                inst.log.append(message.decode(errors="replace") if message else "")

        self.functions = fmi2CallbackFunctions()
        self.functions.logger = fmi2CallbackLoggerTYPE(logger)
        self.functions.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.functions.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(self.functions))


class Master:
    """Loads a scenario's FMUs, wires them and runs the fixed-step loop."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.warnings: list[str] = []

    # ---------------------------------------------------------------------------- setup --
    def _resolve(
        self, instances: list[_Instance]
    ) -> tuple[list[tuple[str, str]], np.ndarray, dict[tuple[str, str], int]]:
        """Check the wiring and parameters; bind buffers; return columns and indices."""
        by_name = {i.name: i for i in instances}
        index: dict[tuple[str, str], int] = {}
        starts: dict[str, int] = {}  # each instance's outputs are contiguous in the buffer
        for inst in instances:
            starts[inst.name] = len(index)
            for var in inst.outputs:
                index[(inst.name, var.name)] = len(index)
        sources: dict[str, list[tuple[int, int]]] = {i.name: [] for i in instances}
        for conn in self.scenario.connections:
            src, dst = by_name[conn.source], by_name[conn.target]
            out = src.variables.get(conn.source_var)
            if out is None or out.causality != "output" or out.type != "Real":
                raise InputError(f"connection {conn}: {conn.source} ({src.component.fmu.name}) "
                                 f"has no Real output {conn.source_var!r}")
            inp = dst.variables.get(conn.target_var)
            if inp is None or inp.causality != "input" or inp.type != "Real":
                raise InputError(f"connection {conn}: {conn.target} ({dst.component.fmu.name}) "
                                 f"has no Real input {conn.target_var!r}")
            sources[dst.name].append((inp.valueReference, index[(src.name, out.name)]))
        for inst in instances:
            pairs = sources[inst.name]
            inst.bind([vr for vr, _ in pairs], [s for _, s in pairs], starts[inst.name])
        columns = self._columns(instances, index)
        return columns, np.array([index[c] for c in columns], dtype=np.intp), index

    def _columns(self, instances: list[_Instance], index: dict) -> list[tuple[str, str]]:
        by_name = {i.name: i for i in instances}
        chosen: list[tuple[str, str]] = []
        for item in self.scenario.record:
            comp, _, var = item.partition(".")
            if var == "*":
                chosen += [(comp, v.name) for v in by_name[comp].outputs]
            elif (comp, var) in index:
                chosen.append((comp, var))
            else:
                raise InputError(f"record entry {item!r}: {comp} "
                                 f"({by_name[comp].component.fmu.name}) has no Real output {var!r}")
        seen = set()
        unique = [c for c in chosen if not (c in seen or seen.add(c))]
        return unique + [key for key in index if key not in seen]

    def _parameters(self, inst: _Instance) -> list[tuple[ScalarVariable, object]]:
        values, unknown = [], []
        for pname, value in inst.component.parameters.items():
            var = inst.variables.get(pname)
            where = f"parameter {inst.name}.{pname}"
            if var is None or var.causality not in ("parameter", "input"):
                unknown.append(pname)
                continue
            values.append((var, _coerce(var, value, where)))
        if unknown and inst.component.replaced:
            self.warnings.append(
                f"warning: {inst.component.fmu.name} ({inst.name}) has no parameter "
                f"{', '.join(unknown)}: not set")
        elif unknown:
            raise InputError(f"parameter {inst.name}.{unknown[0]}: "
                             f"{inst.component.fmu.name} has no such parameter")
        return values

    # ------------------------------------------------------------------------------ run --
    def run(self, progress: Progress | None = None) -> Result:
        """Run the scenario; raise :class:`Divergence` or :class:`SimulationError` on failure."""
        sc = self.scenario
        with ExitStack() as stack:
            instances = [_open(c, stack) for c in sc.components]
            columns, record_idx, index = self._resolve(instances)
            params = {i.name: self._parameters(i) for i in instances}
            names = [c[1] for c in columns]
            headers = ["time"] + [
                v if names.count(v) == 1 else f"{c}.{v}" for c, v in columns]
            units = {"time": "s"}
            by_name = {i.name: i for i in instances}
            for header, (comp, var) in zip(headers[1:], columns):
                units[header] = by_name[comp].variables[var].unit or ""
            metadata = self._metadata(instances)

            callbacks = _Callbacks({i.name: i for i in instances})  # alive until freed
            for inst in instances:
                self._instantiate(inst, callbacks, stack)
                for var, value in params[inst.name]:
                    self._set(inst, var, value)

            buffer = np.zeros(len(index))
            n = sc.n_steps
            size = (n + 1) * len(headers) * 8
            if size > MAX_RECORD_BYTES:
                raise InputError(f"recording {n} steps of {len(headers)} columns needs "
                                 f"{size / 2**30:.1f} GiB: use a larger step or an earlier stop")
            data = np.empty((n + 1, len(headers)))
            data[:, 0] = sc.start_time + np.arange(n + 1) * sc.step_size
            self._initialize(instances, buffer)
            data[0, 1:] = buffer[record_idx]
            self._check_finite(data, 0, headers, units, metadata, columns)

            h = sc.step_size
            every = max(1, n // 100)
            jacobi = sc.algorithm == "jacobi"
            inst = instances[0]
            for k in range(n):
                t = data[k, 0]
                try:
                    if jacobi:
                        for inst in instances:
                            self._set_inputs(inst, buffer)
                        for inst in instances:
                            inst.slave.fmi2DoStep(inst.slave.component, t, h, 1)
                        for inst in instances:
                            self._get_outputs(inst, buffer)
                    else:
                        for inst in instances:
                            self._set_inputs(inst, buffer)
                            inst.slave.fmi2DoStep(inst.slave.component, t, h, 1)
                            self._get_outputs(inst, buffer)
                except FMICallException as exc:
                    raise _fmi_error(inst, exc, t) from None
                data[k + 1, 1:] = buffer[record_idx]
                self._check_finite(data, k + 1, headers, units, metadata, columns)
                if progress is not None and (k + 1) % every == 0:
                    progress(k + 1, n)
            for inst in instances:
                inst.slave.terminate()
        return Result(headers, data, units, metadata, signals=columns)

    def _instantiate(self, inst: _Instance, callbacks: _Callbacks, stack: ExitStack) -> None:
        cs = inst.md.coSimulation
        slave = FMU2Slave(guid=inst.md.guid, unzipDirectory=inst.unzipdir,
                          modelIdentifier=cs.modelIdentifier, instanceName=inst.name)
        try:
            slave.instantiate(callbacks=callbacks.functions, loggingOn=True)
        except Exception as exc:
            raise SimulationError(f"{inst.name}: fmi2Instantiate failed: {exc}") from None
        inst.slave = slave
        # fmi2FreeInstance only: unloading a pythonfmu library while the shared interpreter
        # still holds objects it made corrupted the heap at exit (about 1 run in 100).
        stack.callback(slave.fmi2FreeInstance, slave.component)
        slave.setupExperiment(startTime=self.scenario.start_time, stopTime=self.scenario.stop_time)

    @staticmethod
    def _set(inst: _Instance, var: ScalarVariable, value) -> None:
        setter = {"Real": inst.slave.setReal, "Boolean": inst.slave.setBoolean,
                  "String": inst.slave.setString}.get(var.type, inst.slave.setInteger)
        try:
            setter([var.valueReference], [value])
        except FMICallException as exc:
            raise SimulationError(f"{inst.name}: setting {var.name} = {value!r} failed: "
                                  f"{str(exc).rstrip('.')}{_last_log(inst)}") from None

    @staticmethod
    def _set_inputs(inst: _Instance, buffer: np.ndarray) -> None:
        if len(inst.in_src):
            inst.in_view[:] = buffer[inst.in_src]
            inst.slave.fmi2SetReal(inst.slave.component, inst.in_vr, len(inst.in_src),
                                   inst.in_values)

    @staticmethod
    def _get_outputs(inst: _Instance, buffer: np.ndarray) -> None:
        n = inst.out_stop - inst.out_start
        if n:
            inst.slave.fmi2GetReal(inst.slave.component, inst.out_vr, n, inst.out_values)
            buffer[inst.out_start:inst.out_stop] = inst.out_view

    def _initialize(self, instances: list[_Instance], buffer: np.ndarray) -> None:
        """Enter initialization, propagate outputs to a fixed point in stepping order, exit."""
        t = self.scenario.start_time
        inst = instances[0]
        try:
            for inst in instances:
                inst.slave.enterInitializationMode()
            for inst in instances:
                self._get_outputs(inst, buffer)
            for _ in range(MAX_INIT_PASSES):
                before = buffer.copy()
                for inst in instances:
                    self._set_inputs(inst, buffer)
                    self._get_outputs(inst, buffer)
                if np.array_equal(before, buffer):
                    break
            else:
                raise SimulationError(
                    f"initial outputs did not settle in {MAX_INIT_PASSES} passes "
                    "(algebraic loop?)")
            for inst in instances:
                inst.slave.exitInitializationMode()
            for inst in instances:
                self._get_outputs(inst, buffer)
        except FMICallException as exc:
            raise _fmi_error(inst, exc, t) from None

    @staticmethod
    def _check_finite(data, row: int, headers, units, metadata, columns) -> None:
        values = data[row]
        if np.isfinite(values).all():
            return
        col = int(np.flatnonzero(~np.isfinite(values))[0])
        partial = Result(headers, data[: row + 1].copy(), units, metadata, complete=False,
                         signals=columns)
        raise Divergence(
            f"simulation diverged at t = {float(values[0])!r}: {headers[col]} = "
            f"{float(values[col])!r}", partial)

    def _metadata(self, instances: list[_Instance]) -> dict:
        sc = self.scenario
        return {
            "scenario": sc.name,
            "scenario_file": str(sc.path),
            "scenario_sha256": sc.sha256,
            "controller": sc.controller,
            "algorithm": sc.algorithm,
            "start_time": sc.start_time,
            "stop_time": sc.stop_time,
            "step_size": sc.step_size,
            "fmus": {
                i.name: {
                    "file": str(i.component.fmu),
                    "modelIdentifier": i.md.coSimulation.modelIdentifier,
                    "guid": i.md.guid,
                    "version": i.md.version,
                    "generationTool": i.md.generationTool,
                    "parameters": dict(i.component.parameters),
                }
                for i in instances
            },
        }


def _last_log(inst: _Instance) -> str:
    """The instance's last log message, on one line."""
    if not inst.log:
        return ""
    return ": " + " ".join(inst.log[-1].split())


def _fmi_error(inst: _Instance, exc: FMICallException, t: float) -> SimulationError:
    call = str(exc).rstrip(".")
    return SimulationError(f"{inst.name}: {call} at t = {t!r}{_last_log(inst)}")
