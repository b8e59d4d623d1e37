"""A generic fixed-step co-simulation master for FMI 2.0 co-simulation FMUs, on fmpy.

The master knows nothing about the models: it connects outputs to inputs by the scenario's
wiring, sets the scenario's parameters, and steps.

Coupling, stated once (a test pins it): the time grid is ``t_k = t0 + k h``. In
Gauss-Seidel (default) the components step in the scenario's order; at macro step k each
component's inputs are set from the newest outputs: those at ``t_{k+1}`` of components
earlier in the order, those at ``t_k`` of the others (feedback). In Jacobi every input at
step k sees outputs at ``t_k``. Each FMU gets one ``fmi2SetReal`` (all its inputs), one
``fmi2DoStep`` and one ``fmi2GetReal`` (all its outputs) per macro step, called through the
typed ctypes function pointers (each status checked) with preallocated arrays: an FMU's
``fmi2GetReal`` writes straight into its slice of the one output buffer, its inputs are
gathered from that buffer with one ``numpy.take``. The step loop allocates nothing.
"""

from __future__ import annotations

import ctypes
import math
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
        self.out_vr = (fmi2ValueReference * len(vrs))(*vrs)
        self.out_start = out_start
        self.out_stop = out_start + len(vrs)

    def attach(self, buffer: ctypes.Array) -> None:
        """Point the outputs at their slice of ``buffer``; take the typed FMI functions."""
        self.out_ptr = ctypes.cast(ctypes.byref(buffer, 8 * self.out_start),
                                   ctypes.POINTER(fmi2Real))
        dll = self.slave.dll
        self.c_set, self.c_step, self.c_get = (
            dll.fmi2SetReal, dll.fmi2DoStep, dll.fmi2GetReal)

    def set_inputs(self, view: np.ndarray) -> None:
        """Gather the inputs from the output buffer ``view`` and set them (one call)."""
        n = len(self.in_src)
        if n:
            np.take(view, self.in_src, out=self.in_view)
            status = self.c_set(self.slave.component, self.in_vr, n, self.in_values)
            if status > 1:
                raise FMICallException("fmi2SetReal", status)

    def get_outputs(self) -> None:
        """Read every output into its slice of the buffer (one call)."""
        n = self.out_stop - self.out_start
        if n:
            status = self.c_get(self.slave.component, self.out_vr, n, self.out_ptr)
            if status > 1:
                raise FMICallException("fmi2GetReal", status)

    def step(self, t: float, h: float) -> None:
        """``fmi2DoStep`` from ``t`` over ``h``."""
        status = self.c_step(self.slave.component, t, h, 1)
        if status > 1:
            raise FMICallException("fmi2DoStep", status)


def _model_description(component: Component) -> ModelDescription:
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
    return md


def _open(component: Component, stack: ExitStack, pool: InstancePool | None) -> _Instance:
    path = component.fmu
    if pool is not None:
        md, unzipdir = pool.archive(component)
    else:
        md = _model_description(component)
        unzipdir = tempfile.mkdtemp(prefix=f"cosim-{component.name}-")
        stack.callback(shutil.rmtree, unzipdir, True)
        safe_extract(path, Path(unzipdir))  # refuses entries outside the folder first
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
    """fmi2CallbackFunctions whose logger keeps each instance's messages.

    ``instances`` (instance name to :class:`_Instance`) may be replaced between runs: an
    FMU keeps the callback pointer it was instantiated with, so pooled instances share one.
    """

    def __init__(self, instances: dict[str, _Instance]) -> None:
        from fmpy import calloc, free
        from fmpy.logging import addLoggerProxy

        self.instances = instances

        def logger(env, name, status, category, message):
            inst = self.instances.get(name.decode(errors="replace") if name else "")
            if inst is not None:
                inst.log.append(message.decode(errors="replace") if message else "")

        self.functions = fmi2CallbackFunctions()
        self.functions.logger = fmi2CallbackLoggerTYPE(logger)
        self.functions.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.functions.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(self.functions))


class InstancePool:
    """FMU archives extracted once and instances kept across the runs of one process.

    A run takes an idle instance of the same FMU file and instance name if there is one and
    calls ``fmi2Reset`` on it (pythonfmu builds a new Python slave object on reset, so no
    state survives: a test checks runs are identical to fresh ones); otherwise it
    instantiates. A run that fails frees its instances instead of returning them.
    :meth:`close` frees every idle instance and removes the extracted archives.
    """

    def __init__(self, root: Path | None = None) -> None:
        self.root = Path(tempfile.mkdtemp(prefix="cosim-pool-", dir=root))
        self.callbacks = _Callbacks({})
        self._archives: dict[tuple, tuple[ModelDescription, str]] = {}
        self._idle: dict[tuple, list[FMU2Slave]] = {}
        self.instantiated = 0
        self.reused = 0

    @staticmethod
    def _file_key(path: Path) -> tuple:
        stat = path.stat()
        return (str(path.resolve()), stat.st_mtime_ns, stat.st_size)

    def archive(self, component: Component) -> tuple[ModelDescription, str]:
        """The FMU's model description and its extraction folder (extracted once)."""
        key = self._file_key(component.fmu)
        if key not in self._archives:
            md = _model_description(component)
            unzipdir = tempfile.mkdtemp(prefix=f"{component.name}-", dir=self.root)
            try:
                safe_extract(component.fmu, Path(unzipdir))
            except BaseException:
                shutil.rmtree(unzipdir, ignore_errors=True)
                raise
            self._archives[key] = (md, unzipdir)
        return self._archives[key]

    def take(self, inst: _Instance) -> FMU2Slave | None:
        """An idle instance for ``inst``, already reset, or None."""
        idle = self._idle.get(self._key(inst))
        if not idle:
            return None
        slave = idle.pop()
        try:
            slave.reset()
        except Exception:
            slave.fmi2FreeInstance(slave.component)
            return None
        self.reused += 1
        return slave

    def give_back(self, inst: _Instance, slave: FMU2Slave) -> None:
        """Keep ``slave`` (terminated) for the next run."""
        self._idle.setdefault(self._key(inst), []).append(slave)

    def _key(self, inst: _Instance) -> tuple:
        return (inst.unzipdir, inst.name)

    def close(self) -> None:
        """Free every idle instance; remove the extracted archives."""
        for idle in self._idle.values():
            for slave in idle:
                slave.fmi2FreeInstance(slave.component)
        self._idle.clear()
        self._archives.clear()
        shutil.rmtree(self.root, ignore_errors=True)


class Master:
    """Loads a scenario's FMUs, wires them and runs the fixed-step loop.

    With a :class:`InstancePool` the FMUs are extracted and instantiated once per process
    and reset between runs (campaign workers); without one every run extracts and frees.
    """

    def __init__(self, scenario: Scenario, pool: InstancePool | None = None) -> None:
        self.scenario = scenario
        self.pool = pool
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
        self._ok = False
        with ExitStack() as stack:
            instances = [_open(c, stack, self.pool) for c in sc.components]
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

            by_instance = {i.name: i for i in instances}
            if self.pool is None:
                callbacks = _Callbacks(by_instance)  # alive until freed
            else:
                callbacks = self.pool.callbacks
                callbacks.instances = by_instance
            for inst in instances:
                self._instantiate(inst, callbacks, stack)
                for var, value in params[inst.name]:
                    self._set(inst, var, value)

            buffer = (fmi2Real * max(len(index), 1))()
            view = np.ctypeslib.as_array(buffer)[: len(index)]
            for inst in instances:
                inst.attach(buffer)
            n = sc.n_steps
            size = (n + 1) * len(headers) * 8
            if size > MAX_RECORD_BYTES:
                raise InputError(f"recording {n} steps of {len(headers)} columns needs "
                                 f"{size / 2**30:.1f} GiB: use a larger step or an earlier stop")
            data = np.empty((n + 1, len(headers)))
            data[:, 0] = sc.start_time + np.arange(n + 1) * sc.step_size
            self._initialize(instances, view)
            np.take(view, record_idx, out=data[0, 1:])
            self._check_finite(data, 0, headers, units, metadata, columns, instances)

            h = sc.step_size
            every = max(1, n // 100)
            jacobi = sc.algorithm == "jacobi"
            times = data[:, 0].tolist()
            inst = instances[0]
            isfinite, take = math.isfinite, np.take
            for k in range(n):
                t = times[k]
                try:
                    if jacobi:
                        for inst in instances:
                            inst.set_inputs(view)
                        for inst in instances:
                            inst.step(t, h)
                        for inst in instances:
                            inst.get_outputs()
                    else:
                        for inst in instances:
                            inst.set_inputs(view)
                            inst.step(t, h)
                            inst.get_outputs()
                except FMICallException as exc:
                    raise _fmi_error(inst, exc, t) from None
                row = data[k + 1, 1:]
                take(view, record_idx, out=row)
                if not isfinite(row.sum()):  # inf or NaN somewhere (inf - inf is NaN too)
                    self._check_finite(data, k + 1, headers, units, metadata, columns,
                                      instances)
                if progress is not None and (k + 1) % every == 0:
                    progress(k + 1, n)
            for inst in instances:
                inst.slave.terminate()
            self._ok = True
        return Result(headers, data, units, metadata, signals=columns)

    def _instantiate(self, inst: _Instance, callbacks: _Callbacks, stack: ExitStack) -> None:
        slave = self.pool.take(inst) if self.pool is not None else None
        if slave is None:
            cs = inst.md.coSimulation
            slave = FMU2Slave(guid=inst.md.guid, unzipDirectory=inst.unzipdir,
                              modelIdentifier=cs.modelIdentifier, instanceName=inst.name)
            try:
                slave.instantiate(callbacks=callbacks.functions, loggingOn=True)
            except Exception as exc:
                raise SimulationError(f"{inst.name}: fmi2Instantiate failed: {exc}") from None
            if self.pool is not None:
                self.pool.instantiated += 1
        inst.slave = slave
        stack.callback(self._release, inst, slave)
        slave.setupExperiment(startTime=self.scenario.start_time, stopTime=self.scenario.stop_time)

    def _release(self, inst: _Instance, slave: FMU2Slave) -> None:
        # fmi2FreeInstance only: unloading a pythonfmu library while the shared interpreter
        # still holds objects it made corrupted the heap at exit (about 1 run in 100).
        if self.pool is not None and self._ok:
            self.pool.give_back(inst, slave)
        else:
            slave.fmi2FreeInstance(slave.component)

    @staticmethod
    def _set(inst: _Instance, var: ScalarVariable, value) -> None:
        setter = {"Real": inst.slave.setReal, "Boolean": inst.slave.setBoolean,
                  "String": inst.slave.setString}.get(var.type, inst.slave.setInteger)
        try:
            setter([var.valueReference], [value])
        except FMICallException as exc:
            raise SimulationError(f"{inst.name}: setting {var.name} = {value!r} failed: "
                                  f"{str(exc).rstrip('.')}{_last_log(inst)}") from None

    def _initialize(self, instances: list[_Instance], view: np.ndarray) -> None:
        """Enter initialization, propagate outputs to a fixed point in stepping order, exit."""
        t = self.scenario.start_time
        inst = instances[0]
        try:
            for inst in instances:
                inst.slave.enterInitializationMode()
            for inst in instances:
                inst.get_outputs()
            for _ in range(MAX_INIT_PASSES):
                before = view.copy()
                for inst in instances:
                    inst.set_inputs(view)
                    inst.get_outputs()
                if np.array_equal(before, view, equal_nan=True):
                    break
            else:
                raise SimulationError(
                    f"initial outputs did not settle in {MAX_INIT_PASSES} passes "
                    "(algebraic loop?)")
            for inst in instances:
                inst.slave.exitInitializationMode()
            for inst in instances:
                inst.get_outputs()
        except FMICallException as exc:
            raise _fmi_error(inst, exc, t) from None

    @staticmethod
    def _check_finite(data, row: int, headers, units, metadata, columns,
                      instances: list[_Instance]) -> None:
        values = data[row]
        if np.isfinite(values).all():
            return
        col = int(np.flatnonzero(~np.isfinite(values))[0])
        partial = Result(headers, data[: row + 1].copy(), units, metadata, complete=False,
                         signals=columns)
        said = [f"{i.name} logged{_last_log(i)}" for i in instances if i.log]
        raise Divergence(
            f"simulation diverged at t = {float(values[0])!r}: {headers[col]} = "
            f"{float(values[col])!r}" + (f" ({'; '.join(said)})" if said else ""), partial)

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
