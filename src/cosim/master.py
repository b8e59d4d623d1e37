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
import hashlib
import math
import os
import shutil
import sys
import tempfile
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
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
from .errors import InputError, ResourceError, SimulationError
from .fmu_files import model_description
from .parameters import ParameterValue
from .scenario import Component, Scenario

Progress = Callable[[int, int], None]
MAX_INIT_PASSES = 20
PLATFORM = "linux64"  # the binaries this master loads (pythonfmu builds linux64, win64)
MAX_RECORD_BYTES = 4 * 2**30
#: Callbacks of FMUs abandoned after fmi2Fatal: never freed, they may still call the logger.
_ABANDONED: list = []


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


class RunFailed(SimulationError):
    """The run stopped early (an FMU failed); ``result`` holds the rows completed."""

    def __init__(self, message: str, result: Result) -> None:
        super().__init__(message)
        self.result = result


class Divergence(RunFailed):
    """A recorded signal became non-finite; ``result`` holds the rows up to that point."""


class Interrupted(RunFailed):
    """A signal asked the run to stop (:data:`INTERRUPT`); it stopped at a step boundary."""

    exit_code = 130


#: Signal numbers received; a handler appends to it, the step loop stops when it is not
#: empty (the FMUs share this interpreter: an exception raised inside their code would
#: become fmi2Fatal, so the handler only records).
INTERRUPT: list[int] = []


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
    errors: list[str] = field(default_factory=list)  # messages logged with status >= error
    fatal: bool = False  # the FMU returned fmi2Fatal: no further call on its instances

    @property
    def name(self) -> str:
        return self.component.name

    def bind(self, inputs: list[int], sources: list[int], out_start: int) -> None:
        """Preallocate the set/get arrays: ``inputs`` vrs fed from buffer ``sources``."""
        self.in_src = np.array(sources, dtype=np.intp)
        self.in_vr, self.in_values, self.in_view = _real_buffers(len(inputs), inputs)
        vrs = [v.valueReference for v in self.outputs]
        self.out_vr = (fmi2ValueReference * len(vrs))(*vrs)
        self.n_in, self.n_out = len(inputs), len(vrs)
        self.out_start = out_start

    def attach(self, buffer: ctypes.Array) -> None:
        """Point the outputs at their slice of ``buffer``; take the typed FMI functions."""
        self.out_ptr = ctypes.cast(ctypes.byref(buffer, 8 * self.out_start),
                                   ctypes.POINTER(fmi2Real))
        dll = self.slave.dll
        self.c_set, self.c_step, self.c_get = (
            dll.fmi2SetReal, dll.fmi2DoStep, dll.fmi2GetReal)

    def set_inputs(self, view: np.ndarray) -> None:
        """Gather the inputs from the output buffer ``view`` and set them (one call)."""
        if self.n_in:
            np.take(view, self.in_src, out=self.in_view)
            status = self.c_set(self.slave.component, self.in_vr, self.n_in, self.in_values)
            if status > 1:
                raise FMICallException("fmi2SetReal", status)

    def get_outputs(self) -> None:
        """Read every output into its slice of the buffer (one call)."""
        if self.n_out:
            status = self.c_get(self.slave.component, self.out_vr, self.n_out, self.out_ptr)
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
        raise ResourceError(f"FMU {path} of component {component.name!r} not found{hint}")
    return model_description(path)


def _extract(component: Component, root: Path | None) -> tuple[ModelDescription, str]:
    """The FMU's model description and a new folder below ``root`` it is extracted into."""
    md = _model_description(component)
    unzipdir = tempfile.mkdtemp(prefix=f"cosim-{component.name}-", dir=root)
    try:
        safe_extract(component.fmu, Path(unzipdir))  # refuses entries outside it first
    except BaseException:
        shutil.rmtree(unzipdir, ignore_errors=True)
        raise
    return md, unzipdir


def _open(component: Component, stack: ExitStack, pool: InstancePool | None) -> _Instance:
    path = component.fmu
    if pool is not None:
        md, unzipdir = pool.archive(component)
    else:
        md, unzipdir = _extract(component, None)
        stack.callback(shutil.rmtree, unzipdir, True)
        stack.callback(_forget_resources, unzipdir)
    binary = Path(unzipdir) / "binaries" / PLATFORM / f"{md.coSimulation.modelIdentifier}.so"
    if not binary.is_file():
        found = sorted(p.name for p in (Path(unzipdir) / "binaries").glob("*")) or ["none"]
        raise ResourceError(f"FMU {path} has no binary for {PLATFORM} (it has: "
                         f"{', '.join(found)})")
    variables = {v.name: v for v in md.modelVariables}
    outputs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    return _Instance(component, md, unzipdir, variables, outputs)


def coerce_value(var: ScalarVariable, value, where: str) -> ParameterValue:
    """``value`` as the variable's type, or an :class:`InputError` saying ``where``."""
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


def typed_parameters(component: Component, variables: dict[str, ScalarVariable],
                     warnings: list[str]) -> list[tuple[ScalarVariable, ParameterValue]]:
    """The component's parameter values as (variable, value of the variable's type).

    A name the FMU lacks, or a value of the wrong type, is an :class:`InputError` naming
    the layer that set it; only the scenario's own values for an FMU swapped in from the
    command line (``--plant``) may name parameters it lacks: those get one warning line.
    """
    values, unknown = [], []
    for pname, value in component.parameters.items():
        var = variables.get(pname)
        layer = component.set_by(pname)
        where = f"parameter {component.name}.{pname} (set by {layer})"
        if var is None or var.causality not in ("parameter", "input"):
            if component.replaced and layer.startswith(("scenario", "controller")):
                unknown.append(pname)
                continue
            raise InputError(f"{where}: {component.fmu.name} has no such parameter")
        values.append((var, coerce_value(var, value, where)))
    if unknown:
        warnings.append(
            f"warning: {component.fmu.name} ({component.name}) has no parameter "
            f"{', '.join(unknown)}: not set")
    return values


def model_variables(component: Component) -> dict[str, ScalarVariable]:
    """The variables of the component's FMU by name (an unreadable FMU is bad input)."""
    return {v.name: v for v in _model_description(component).modelVariables}


def check_parameters(sc: Scenario) -> list[str]:
    """Check every parameter value of ``sc`` against its FMU's model description before any
    run; return the warnings. Errors are :class:`InputError`."""
    warnings: list[str] = []
    for comp in sc.components:
        typed_parameters(comp, model_variables(comp), warnings)
    return warnings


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
                text = message.decode(errors="replace") if message else ""
                inst.log.append(text)
                if status >= 3:  # fmi2Error, fmi2Fatal
                    inst.errors.append(text)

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

    def __init__(self, root: Path | None = None, reuse: bool = True) -> None:
        self.root = Path(tempfile.mkdtemp(prefix="cosim-pool-", dir=root))
        self.reuse = reuse  # False: archives extracted once, instances made and freed per run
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
            self._archives[key] = _extract(component, self.root)
        return self._archives[key]

    def take(self, inst: _Instance) -> FMU2Slave | None:
        """An idle instance for ``inst``, already reset, or None."""
        idle = self._idle.get(self._key(inst))
        if not idle:
            return None
        slave = idle.pop()
        try:
            slave.reset()
        except FMICallException as exc:
            if exc.status < 4:  # after fmi2Fatal: no call at all, not even a free
                slave.fmi2FreeInstance(slave.component)
            return None
        self.reused += 1
        return slave

    def give_back(self, inst: _Instance, slave: FMU2Slave) -> None:
        """Keep ``slave`` (terminated) for the next run (free it if not reusing)."""
        if self.reuse:
            self._idle.setdefault(self._key(inst), []).append(slave)
        else:
            slave.fmi2FreeInstance(slave.component)

    def _key(self, inst: _Instance) -> tuple:
        return (inst.unzipdir, inst.name)

    def abandon(self, unzipdir: str) -> None:
        """Forget (never call again) the idle instances of an FMU that returned fmi2Fatal."""
        for key in [k for k in self._idle if k[0] == unzipdir]:
            _ABANDONED.extend(self._idle.pop(key))

    def close(self) -> None:
        """Free every idle instance; remove the extracted archives."""
        for idle in self._idle.values():
            for slave in idle:
                slave.fmi2FreeInstance(slave.component)
        self._idle.clear()
        for _, unzipdir in self._archives.values():
            _forget_resources(unzipdir)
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

    def _parameters(self, inst: _Instance) -> list[tuple[ScalarVariable, ParameterValue]]:
        return typed_parameters(inst.component, inst.variables, self.warnings)

    # ------------------------------------------------------------------------------ run --
    def run(self, progress: Progress | None = None,
            sink: Callable[[np.ndarray], None] | None = None, block: int = 4096) -> Result:
        """Run the scenario; raise :class:`RunFailed` (:class:`Divergence`,
        :class:`Interrupted`) or :class:`SimulationError` on failure.

        With ``sink`` the recorded rows are handed over in blocks of ``block`` rows as the run
        goes (and on failure, those done) and the result holds none: memory stays flat for
        any length. Without it the result holds every row.
        """
        sc = self.scenario
        self._ok = False
        with ExitStack() as stack:
            instances = [_open(c, stack, self.pool) for c in sc.components]
            columns, record_idx, index = self._resolve(instances)
            params = {i.name: self._parameters(i) for i in instances}
            names = [c[1] for c in columns]
            headers = self.headers = ["time"] + [
                v if names.count(v) == 1 else f"{c}.{v}" for c, v in columns]
            units = {"time": "s"}
            by_name = {i.name: i for i in instances}
            for header, (comp, var) in zip(headers[1:], columns):
                units[header] = by_name[comp].variables[var].unit or ""
            metadata = self._metadata(instances)

            by_instance = {i.name: i for i in instances}
            if self.pool is None:
                callbacks = self._callbacks = _Callbacks(by_instance)  # alive until freed
            else:
                callbacks = self.pool.callbacks
                callbacks.instances = by_instance
            for inst in instances:
                self._instantiate(inst, callbacks, stack)
                for var, value in params[inst.name]:
                    self._set(instances, inst, var, value)

            buffer = (fmi2Real * max(len(index), 1))()
            view = np.ctypeslib.as_array(buffer)[: len(index)]
            for inst in instances:
                inst.attach(buffer)
            n = sc.n_steps
            size = (n + 1) * len(headers) * 8
            if sink is None and size > MAX_RECORD_BYTES:
                raise InputError(f"recording {n} steps of {len(headers)} columns needs "
                                 f"{size / 2**30:.1f} GiB: use a larger step or an earlier stop")
            # streaming: a block of rows handed to the sink when full; else every row in memory
            data = np.empty((min(n + 1, block) if sink is not None else n + 1, len(headers)))
            t0, h = sc.start_time, sc.step_size
            filled = 0

            def stopped(message: str, kind: type[RunFailed] = RunFailed) -> RunFailed:
                """The run ends early: hand over the rows done, as an incomplete result."""
                done = data[:filled]
                if sink is not None:
                    sink(done)
                    done = data[:0]
                return kind(message, Result(headers, done.copy(), units, metadata,
                                            complete=False, signals=columns))

            self._initialize(instances, view)
            data[0, 0] = t0
            np.take(view, record_idx, out=data[0, 1:])
            filled = 1
            if not np.isfinite(data[0]).all():
                raise stopped(self._divergence(data[0], headers, instances), Divergence)

            every = max(1, n // 100)
            jacobi = sc.algorithm == "jacobi"
            inst = instances[0]
            isfinite, take, cap = math.isfinite, np.take, len(data)
            # the check below sums each row: quiet when that overflows or meets inf - inf
            stack.enter_context(np.errstate(over="ignore", invalid="ignore"))
            for k in range(n):
                t = t0 + k * h  # t_k = t0 + k h, as numpy's t0 + arange(n + 1) * h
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
                    self._failed(instances, inst, exc)
                    raise stopped(str(_fmi_error(inst, exc, t))) from None
                if filled == cap:  # only when streaming
                    sink(data)
                    filled = 0
                row = data[filled]
                row[0] = t0 + (k + 1) * h
                take(view, record_idx, out=row[1:])
                filled += 1
                # one sum finds inf or NaN (inf - inf is NaN); finite values can overflow it
                if not isfinite(row.sum()) and not np.isfinite(row).all():
                    raise stopped(self._divergence(row, headers, instances), Divergence)
                if INTERRUPT:  # set by a signal handler: stop at this step boundary
                    raise stopped(f"interrupted at t = {row[0]!r}", Interrupted)
                if progress is not None and (k + 1) % every == 0:
                    progress(k + 1, n)
            try:
                for inst in instances:
                    inst.slave.terminate()
            except FMICallException as exc:
                self._failed(instances, inst, exc)
                raise stopped(str(_fmi_error(inst, exc, t0 + n * h))) from None
            self._ok = True
        if sink is not None:
            sink(data[:filled])
            data = data[:0].copy()
        return Result(headers, data, units, metadata, signals=columns)

    def _instantiate(self, inst: _Instance, callbacks: _Callbacks, stack: ExitStack) -> None:
        slave = self.pool.take(inst) if self.pool is not None else None
        if slave is None:
            conflict = _python_conflict(inst.unzipdir, self.warnings)
            if conflict:
                raise ResourceError(
                    f"FMU {inst.component.fmu} ({inst.name}): {conflict}; pythonfmu FMUs share "
                    "one interpreter, so it would run that code: rebuild one of them with unique "
                    "module names (build.py does) or run them in separate processes")
            cs = inst.md.coSimulation
            slave = FMU2Slave(guid=inst.md.guid, unzipDirectory=inst.unzipdir,
                              modelIdentifier=cs.modelIdentifier, instanceName=inst.name)
            try:
                slave.instantiate(callbacks=callbacks.functions, loggingOn=True)
            except Exception as exc:
                raise SimulationError(f"{inst.name}: fmi2Instantiate failed: {exc}") from None
            if self.pool is not None:
                self.pool.instantiated += 1
            _dedupe_resources(inst.unzipdir)
        inst.slave = slave
        stack.callback(self._release, inst, slave)
        try:
            slave.setupExperiment(startTime=self.scenario.start_time,
                                  stopTime=self.scenario.stop_time)
        except FMICallException as exc:
            self._failed([inst], inst, exc)
            raise _fmi_error(inst, exc, self.scenario.start_time) from None

    def _failed(self, instances: list[_Instance], inst: _Instance,
                exc: FMICallException) -> None:
        """After fmi2Fatal no function of that FMU may be called (FMI 2.0, 2.1.3)."""
        if exc.status >= 4:
            for other in instances:  # inst among them
                if other.md.guid == inst.md.guid:
                    other.fatal = True
            if self.pool is not None:
                self.pool.abandon(inst.unzipdir)
            _ABANDONED.append(self.pool.callbacks if self.pool else self._callbacks)

    def _release(self, inst: _Instance, slave: FMU2Slave) -> None:
        # fmi2FreeInstance only: unloading a pythonfmu library while the shared interpreter
        # still holds objects it made corrupted the heap at exit (about 1 run in 100).
        if inst.fatal:
            return  # abandoned: the standard allows no call, not even fmi2FreeInstance
        if self.pool is not None and self._ok:
            self.pool.give_back(inst, slave)
        else:
            slave.fmi2FreeInstance(slave.component)

    def _set(self, instances: list[_Instance], inst: _Instance, var: ScalarVariable,
             value) -> None:
        setter = {"Real": inst.slave.setReal, "Boolean": inst.slave.setBoolean,
                  "String": inst.slave.setString}.get(var.type, inst.slave.setInteger)
        try:
            setter([var.valueReference], [value])
        except FMICallException as exc:
            self._failed(instances, inst, exc)
            raise SimulationError(f"{inst.name}: setting {var.name} = {value!r} failed: "
                                  f"{str(exc).rstrip('.')}{_last_log(inst)}") from None

    def _initialize(self, instances: list[_Instance], view: np.ndarray) -> None:
        """Enter initialization, propagate outputs to a fixed point in stepping order, exit.

        An error an FMU logs here (our FMUs log bad parameters instead of failing the call)
        stops the run, naming the call.
        """
        t = self.scenario.start_time
        inst = instances[0]

        def each(call: str, action) -> None:
            nonlocal inst
            for inst in instances:
                action(inst)
                if inst.errors:
                    raise SimulationError(f"{inst.name}: {call} at t = {t!r} logged an error: "
                                          f"{' '.join(inst.errors[0].split())}")

        try:
            each("fmi2EnterInitializationMode", lambda i: i.slave.enterInitializationMode())
            each("fmi2GetReal", _Instance.get_outputs)
            for _ in range(MAX_INIT_PASSES):
                before = view.copy()
                each("fmi2SetReal/fmi2GetReal",
                     lambda i: (i.set_inputs(view), i.get_outputs()))
                if np.array_equal(before, view, equal_nan=True):
                    break
            else:
                raise SimulationError(
                    f"initial outputs did not settle in {MAX_INIT_PASSES} passes "
                    "(algebraic loop?)")
            each("fmi2ExitInitializationMode", lambda i: i.slave.exitInitializationMode())
            each("fmi2GetReal", _Instance.get_outputs)
        except FMICallException as exc:
            self._failed(instances, inst, exc)
            raise _fmi_error(inst, exc, t) from None

    @staticmethod
    def _divergence(row: np.ndarray, headers: list[str], instances: list[_Instance]) -> str:
        col = int(np.flatnonzero(~np.isfinite(row))[0])
        said = [f"{i.name} logged{_last_log(i)}" for i in instances if i.log]
        return (f"simulation diverged at t = {float(row[0])!r}: {headers[col]} = "
                f"{float(row[col])!r}" + (f" ({'; '.join(said)})" if said else ""))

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
                    "set_by": {p: i.component.set_by(p) for p in i.component.parameters},
                }
                for i in instances
            },
        }


def _python_conflict(unzipdir: str, warnings: list[str]) -> str | None:
    """Why a pythonfmu FMU would run code another FMU loaded, or None.

    pythonfmu FMUs share this interpreter and ``sys.modules``: pythonfmu 0.7 runs each
    instance's slave script afresh, but the modules and packages bundled beside it are
    imported once, by name. If a name is already loaded from somewhere else with other
    content, this FMU would silently run that code. (``pythonfmu`` itself is not checked.)
    """
    resources = Path(unzipdir) / "resources"
    script_file = resources / "slavemodule.txt"
    if not script_file.is_file():
        return None  # not a pythonfmu FMU
    script = script_file.read_text(errors="replace").strip()
    for entry in sorted(resources.iterdir()):
        if entry.suffix == ".py":
            name = entry.stem
        elif (entry / "__init__.py").is_file():
            name = entry.name
        else:
            continue
        if name in (script, "pythonfmu"):
            continue
        mine = _py_digest(entry)
        loaded = sys.modules.get(name)
        origin = getattr(loaded, "__file__", None)
        if origin is None:
            _LOADED.setdefault(name, mine)  # what this FMU's instance is about to import
            continue
        origin = Path(origin)
        theirs = origin.parent if origin.name == "__init__.py" else origin
        known = _LOADED.get(name) or (_py_digest(theirs) if theirs.exists() else None)
        if known is None:  # loaded by someone else from a folder since removed
            _LOADED[name] = mine
            warnings.append(f"warning: FMU module {name!r} was loaded from {theirs}, which is "
                            "gone: not checked against this FMU's")
            continue
        if known != mine:
            return f"its Python module {name!r} differs from the one already loaded from {theirs}"
    return None


#: Digest of each bundled module name as first loaded through this master.
_LOADED: dict[str, str] = {}


def _py_digest(path: Path) -> str:
    files = [path] if path.is_file() else sorted(path.rglob("*.py"))
    digest = hashlib.sha256()
    for file in files:
        digest.update(str(file.relative_to(path.parent if path.is_file() else path)).encode())
        digest.update(file.read_bytes())
    return digest.hexdigest()


def _resources(unzipdir: str) -> str:
    return os.path.normpath(os.path.join(unzipdir, "resources"))


def _dedupe_resources(unzipdir: str) -> None:
    """Keep one ``sys.path`` entry for the FMU's resources (pythonfmu adds one per instance)."""
    mine = _resources(unzipdir)
    hits = [i for i, p in enumerate(sys.path) if os.path.normpath(p) == mine]
    for i in reversed(hits[1:]):
        del sys.path[i]


def _forget_resources(unzipdir: str) -> None:
    """Remove the FMU's resources folder from ``sys.path`` (its extraction goes away)."""
    mine = _resources(unzipdir)
    sys.path[:] = [p for p in sys.path if os.path.normpath(p) != mine]


def _last_log(inst: _Instance) -> str:
    """The instance's last log message, on one line."""
    if not inst.log:
        return ""
    return ": " + " ".join(inst.log[-1].split())


def _fmi_error(inst: _Instance, exc: FMICallException, t: float) -> SimulationError:
    call = str(exc).rstrip(".")
    return SimulationError(f"{inst.name}: {call} at t = {t!r}{_last_log(inst)}")
