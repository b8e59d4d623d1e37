"""The system of one run: its FMUs opened, wired, instantiated, initialized and freed.

A :class:`System` knows everything about the run before the first step: the instances in
stepping order, the one output buffer (``view``: every Real output, each instance's
contiguous), the recorded ``columns`` and their ``headers`` and ``units``, and the run's
``metadata``. The step loop (:mod:`cosim.run.algorithms`) and what watches it
(:mod:`cosim.run.observers`) only read it.

Outputs of the other recorded types (Integer, Boolean, Enumeration; FMI 3.0's Float32 and
sized integers) are not exchanged: they are read after each step, into one typed buffer per
C type (``typed_views``), and recorded after the Real columns (``typed_columns``), exactly.
String and Binary outputs are named in one warning and not recorded.
"""

from __future__ import annotations

import re
import shutil
import sys
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Real
from fmpy.model_description import ScalarVariable

from cosim.base.errors import InputError, ResourceError, SimulationError
from cosim.config.integration import MODEL_EXCHANGE, Solver
from cosim.config.names import renamed
from cosim.config.parameters import ParameterValue
from cosim.config.scenario import Component, Scenario
from cosim.fmi import pythonfmu_guards as guards
from cosim.fmi.instance import Instance, StepFailed, fmi_error, last_log
from cosim.fmi.model_exchange import ModelExchangeInstance, check_solver
from cosim.fmi.pool import Callbacks, InstancePool, extract, keep_forever
from cosim.fmi.versions import (
    api,
    call,
    chosen_interface,
    free_instance,
    interfaces,
    is_real,
    model_identifier,
    recordable,
    typed_getter,
)
from cosim.run.checks import connection_error, input_columns, record_error, typed_parameters
from cosim.run.input_feed import Feed, signals

MAX_INIT_PASSES = 20
#: The suffix of the libraries this master loads, by platform.
LIBRARY_SUFFIX = {"win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")


class System:
    """The FMUs of ``scenario``, opened on :meth:`open` and freed when ``stack`` closes.

    With an :class:`InstancePool` the archives are extracted and the instances made once per
    process and reset between runs; without one every run extracts and frees its own.
    """

    def __init__(
        self, scenario: Scenario, pool: InstancePool | None, stack: ExitStack, warnings: list[str]
    ) -> None:
        self.scenario, self.pool, self.stack, self.warnings = scenario, pool, stack, warnings
        self.instances: list[Instance] = []
        self.ok = False  # set once the run ended well: pooled instances go back then

    # ------------------------------------------------------------------------- opening --
    def open(self) -> None:
        """Extract and read every FMU, check the wiring and parameters, bind the buffers."""
        self.instances = [self._open(c) for c in self.scenario.components]
        self.columns, self.record_index, self.index = self._wire()
        everything = self.columns + self.typed_columns
        names = [c[1] for c in everything]
        self.headers = ["time"] + [v if names.count(v) == 1 else f"{c}.{v}" for c, v in everything]
        by_name = self.by_name = {i.name: i for i in self.instances}
        self.units = {"time": "s"} | {
            header: by_name[comp].variables[var].unit or ""
            for header, (comp, var) in zip(self.headers[1:], everything)
        }
        self.types = {"time": "Real"} | {
            header: by_name[comp].variables[var].type
            for header, (comp, var) in zip(self.headers[1:], everything)
        }
        self._typed_layout()
        variables = {i.name: i.variables for i in self.instances}
        self.feeds = [
            Feed(by_name[comp], chosen, signals(table, chosen, by_name[comp].api.version))
            for table, comp, chosen in input_columns(self.scenario, variables)
        ]
        unrecorded = [
            f"{i.name}.{v.name} ({v.type})"
            for i in self.instances
            for v in i.md.modelVariables
            if v.causality == "output" and not is_real(v) and not recordable(v)
        ]
        if unrecorded:
            self.warnings.append(
                f"warning: String and Binary outputs are not recorded: {', '.join(unrecorded)}"
            )
        self.parameters = {
            i.name: typed_parameters(i.component, i.variables, self.warnings)
            for i in self.instances
        }
        self.metadata = self._metadata()
        self.buffer = (fmi2Real * max(len(self.index), 1))()
        self.view = np.ctypeslib.as_array(self.buffer)[: len(self.index)]

    def _open(self, component: Component) -> Instance:
        if self.pool is not None:
            md, unzipdir = self.pool.archive(component)
        else:
            md, unzipdir = extract(component, None)
            self.stack.callback(shutil.rmtree, unzipdir, True)
            self.stack.callback(guards.forget_resources, unzipdir)
        platform = api(md).platform
        interface = chosen_interface(md, component.interface)
        if interface is None:
            raise ResourceError(
                f"FMU {component.fmu} of component {component.name!r} offers no "
                f"{component.interface} interface (it offers: {', '.join(interfaces(md))})"
            )
        library = f"{model_identifier(md, interface)}{LIBRARY_SUFFIX}"
        binary = Path(unzipdir) / "binaries" / platform / library
        if not binary.is_file():
            found = sorted(p.name for p in (Path(unzipdir) / "binaries").glob("*")) or ["none"]
            raise ResourceError(
                f"FMU {component.fmu} (FMI {md.fmiVersion}) has no binary for {platform} "
                f"(it has: {', '.join(found)})"
            )
        md = renamed(md, component.names, f"component {component.name} (FMU {component.fmu})")
        variables = {v.name: v for v in md.modelVariables}
        outputs = [v for v in md.modelVariables if v.causality == "output" and is_real(v)]
        typed = [
            v
            for v in md.modelVariables
            if v.causality == "output" and not is_real(v) and recordable(v)
        ]
        kind = ModelExchangeInstance if interface == MODEL_EXCHANGE else Instance
        if interface == MODEL_EXCHANGE:
            check_solver(component, md, self.scenario)
        elif component.solver != Solver():
            self.warnings.append(
                f"warning: the solver of {component.name} is not used: it runs as "
                'co-simulation (interface = "model-exchange" asks for Model Exchange)'
            )
        return kind(component, md, unzipdir, variables, outputs, typed=typed, interface=interface)

    def _wire(self) -> tuple[list[tuple[str, str]], np.ndarray, dict[tuple[str, str], int]]:
        """Check the connections; bind each instance's buffers; return the recorded columns,
        their indices in the output buffer and the index of every output."""
        by_name = {i.name: i for i in self.instances}
        index: dict[tuple[str, str], int] = {}
        starts: dict[str, int] = {}  # each instance's outputs are contiguous in the buffer
        for inst in self.instances:
            starts[inst.name] = len(index)
            for var in inst.outputs:
                index[(inst.name, var.name)] = len(index)
        sources: dict[str, list[tuple[int, int]]] = {i.name: [] for i in self.instances}
        for conn in self.scenario.connections:
            src, dst = by_name[conn.source], by_name[conn.target]
            out, inp = src.variables.get(conn.source_var), dst.variables.get(conn.target_var)
            problem = connection_error(conn, src.component, dst.component, out, inp)
            if problem or out is None or inp is None:
                raise InputError(problem or str(conn))
            dst.input_positions[conn.target_var] = len(sources[dst.name])
            sources[dst.name].append((inp.valueReference, index[(src.name, out.name)]))
        for inst in self.instances:
            pairs = sources[inst.name]
            inst.bind([vr for vr, _ in pairs], [s for _, s in pairs], starts[inst.name])
        columns, self.typed_columns = self._columns(by_name, index)
        return columns, np.array([index[c] for c in columns], dtype=np.intp), index

    def _columns(
        self, by_name: dict[str, Instance], index: dict
    ) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
        """The recorded Real columns and, after them, those of the other types: each in
        the order ``record`` names them, then the rest in the components' order."""
        typed = [(i.name, v.name) for i in self.instances for v in i.typed]
        chosen: list[tuple[str, str]] = []
        for item in self.scenario.record:
            comp, _, var = item.partition(".")
            if var == "*":
                chosen += [(comp, v.name) for v in by_name[comp].outputs + by_name[comp].typed]
            elif (comp, var) in index or (comp, var) in typed:
                chosen.append((comp, var))
            else:
                inst = by_name[comp]
                raise InputError(record_error(item, inst.component, inst.variables) or item)
        seen: set[tuple[str, str]] = set()
        unique = [c for c in chosen if not (c in seen or seen.add(c))]  # type: ignore[func-returns-value]
        reals = [c for c in unique if c in index] + [key for key in index if key not in seen]
        others = [c for c in unique if c not in index] + [key for key in typed if key not in seen]
        return reals, others

    def _typed_layout(self) -> None:
        """One buffer per C type for the typed outputs, each instance's reads bound to its
        slices of them; ``typed_record``: per recorded typed column, (C type, index)."""
        groups: dict[str, list[tuple[Instance, str, ScalarVariable]]] = {}
        ctypes_of: dict[str, Any] = {}
        for inst in self.instances:
            for var in inst.typed:
                getter, ctype = typed_getter(inst.api.version, var.type)
                ctypes_of[ctype.__name__] = ctype
                groups.setdefault(ctype.__name__, []).append((inst, getter, var))
        self.typed_buffers = {
            key: (ctypes_of[key] * len(members))() for key, members in groups.items()
        }
        self.typed_views = {
            key: np.ctypeslib.as_array(buffer) for key, buffer in self.typed_buffers.items()
        }
        position: dict[tuple[str, str], tuple[str, int]] = {}
        self.typed_plan: dict[str, list[tuple[str, list[int], Any, int]]] = {}
        for key, members in groups.items():
            for n, (inst, _getter, var) in enumerate(members):
                position[(inst.name, var.name)] = (key, n)
            start = 0
            while start < len(members):  # runs of one instance and one getter
                inst, getter, _ = members[start]
                end = start
                while end < len(members) and members[end][0] is inst and members[end][1] == getter:
                    end += 1
                vrs = [m[2].valueReference for m in members[start:end]]
                plan = self.typed_plan.setdefault(inst.name, [])
                plan.append((getter, vrs, self.typed_buffers[key], start))
                start = end
        self.typed_record = [position[c] for c in self.typed_columns]
        self.typed_instances = [i for i in self.instances if i.name in self.typed_plan]

    def read_typed(self) -> None:
        """Read every typed output into its buffer (after a step, for the record)."""
        inst = self.instances[0]
        try:
            for inst in self.typed_instances:
                inst.get_typed()
        except FMICallException as exc:
            raise StepFailed(inst, exc) from None

    def _metadata(self) -> dict[str, Any]:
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
                    "modelIdentifier": model_identifier(i.md, i.interface),
                    "interface": i.interface,
                    "fmiVersion": i.md.fmiVersion,
                    "guid": i.md.guid,
                    "version": i.md.version,
                    "generationTool": i.md.generationTool,
                    "parameters": dict(i.component.parameters),
                    "set_by": {p: i.component.set_by(p) for p in i.component.parameters},
                }
                | (
                    {"solver": i.component.solver.describe()}
                    if i.interface == MODEL_EXCHANGE
                    else {}
                )
                | (
                    {"names": dict(i.component.names), "names_from": i.component.names_from}
                    if i.component.names
                    else {}
                )
                for i in self.instances
            },
        } | ({"inputs": [table.describe() for table in sc.inputs]} if sc.inputs else {})

    # ------------------------------------------------------------------- instantiation --
    def instantiate(self) -> None:
        """Instantiate (or take from the pool) every FMU, set up the experiment, set the
        parameters, and attach the instances to the output buffer."""
        by_instance = {i.name: i for i in self.instances}
        if self.pool is None:
            callbacks = self.callbacks = Callbacks(by_instance)  # alive until freed
        else:
            callbacks = self.callbacks = self.pool.callbacks
            callbacks.instances = by_instance
        for inst in self.instances:
            self._instantiate(inst, callbacks)
            for var, value in self.parameters[inst.name]:
                self.set(inst, var, value)
        for inst in self.instances:
            inst.attach(self.buffer)
            inst.attach_typed(self.typed_plan.get(inst.name, []))

    def _instantiate(self, inst: Instance, callbacks: Callbacks) -> None:
        slave = self.pool.take(inst) if self.pool is not None else None
        if slave is None:
            conflict = guards.python_conflict(inst.unzipdir, self.warnings)
            if conflict:
                raise ResourceError(
                    f"FMU {inst.component.fmu} ({inst.name}): {conflict}; pythonfmu FMUs share "
                    "one interpreter, so it would run that code: rebuild one of them with unique "
                    "module names (build.py does) or run them in separate processes"
                )
            calls = inst.api
            try:
                slave = calls.slave(inst.md, inst.unzipdir, inst.name, inst.interface)
            except (AttributeError, OSError) as exc:  # a function its interface needs lacks
                raise ResourceError(
                    f"FMU {inst.component.fmu} ({inst.name}): its library cannot serve its "
                    f"{inst.interface} interface: {_lacking(exc)}"
                ) from None
            try:
                calls.instantiate(slave, callbacks.functions, callbacks.logger(inst.name))
            except Exception as exc:
                name = call(
                    calls,
                    "fmi2Instantiate",
                    "fmi3InstantiateModelExchange"
                    if inst.interface == MODEL_EXCHANGE
                    else "fmi3InstantiateCoSimulation",
                )
                raise SimulationError(f"{inst.name}: {name} failed: {exc}") from None
            if self.pool is not None:
                self.pool.instantiated += 1
            guards.mark_loaded(inst.unzipdir)
            guards.dedupe_resources(inst.unzipdir)
        inst.slave = slave
        self.stack.callback(self._release, inst, slave)
        try:
            inst.api.setup(slave, self.scenario.start_time, self.scenario.stop_time)
        except FMICallException as exc:
            self.failed(inst, exc)
            raise fmi_error(inst, exc, self.scenario.start_time) from None

    def set(self, inst: Instance, var: ScalarVariable, value: ParameterValue) -> None:
        """Set one variable of one instance (any type); a failure names both."""
        assert inst.slave is not None
        setter = inst.api.setter(inst.slave, var)
        try:
            inst.between_steps(lambda: setter([var.valueReference], [value]))
        except FMICallException as exc:
            self.failed(inst, exc)
            raise SimulationError(
                f"{inst.name}: setting {var.name} = {value!r} failed: "
                f"{str(exc).rstrip('.')}{last_log(inst)}"
            ) from None

    def override(
        self, component: str, variable: str, value: float | Callable[[float], float] | None
    ) -> None:
        """Feed ``value`` to the connected input ``component.variable`` from the next step
        on, instead of its source's output: a number, or a function of that output (called
        once per step, when the input is set); None gives it its source's output again."""
        inst = self.by_name.get(component)
        position = inst.input_positions.get(variable) if inst is not None else None
        if inst is None or position is None:
            raise InputError(f"override {component}.{variable}: not a connected input")
        if value is None:
            inst.forced.pop(position, None)
        elif callable(value):
            inst.forced[position] = value
        else:
            constant = float(value)
            inst.forced[position] = lambda _source: constant

    def connected_input(self, component: str, variable: str) -> bool:
        """Whether ``component.variable`` is an input a connection feeds."""
        inst = self.by_name.get(component)
        return inst is not None and variable in inst.input_positions

    def initialize(self) -> None:
        """Enter initialization, propagate outputs to a fixed point in stepping order, exit.

        An error an FMU logs here (our FMUs log bad parameters instead of failing the call)
        stops the run, naming the call.
        """
        t, stop = self.scenario.start_time, self.scenario.stop_time
        view, instances = self.view, self.instances
        inst = instances[0]

        def each(names: tuple[str, str], action) -> None:
            nonlocal inst
            for inst in instances:
                action(inst)
                if inst.errors:
                    raise SimulationError(
                        f"{inst.name}: {call(inst.api, *names)} at t = {t!r} logged an error: "
                        f"{' '.join(inst.errors[0].split())}"
                    )

        enter = ("fmi2EnterInitializationMode", "fmi3EnterInitializationMode")
        get = ("fmi2GetReal", "fmi3GetFloat64")
        try:
            each(enter, lambda i: i.api.enter_initialization(i.slave, t, stop))
            for feed in self.feeds:  # as FMPy's simulateCS: in initialization mode, at t0
                inst = feed.inst
                feed.start()
                feed.apply(t, after_event=False)
            each(get, Instance.get_outputs)
            for _ in range(MAX_INIT_PASSES):
                before = view.copy()
                each(
                    ("fmi2SetReal/fmi2GetReal", "fmi3SetFloat64/fmi3GetFloat64"),
                    lambda i: (i.set_inputs(view), i.get_outputs()),
                )
                if np.array_equal(before, view, equal_nan=True):
                    break
            else:
                raise SimulationError(
                    f"initial outputs did not settle in {MAX_INIT_PASSES} passes (algebraic loop?)"
                )
            each(
                ("fmi2ExitInitializationMode", "fmi3ExitInitializationMode"),
                lambda i: (i.slave.exitInitializationMode(), i.start_continuous(t, stop)),
            )
            each(get, Instance.get_outputs)
        except FMICallException as exc:
            self.failed(inst, exc)
            raise fmi_error(inst, exc, t) from None

    def terminate(self, t: float) -> None:
        """``fmi2Terminate``/``fmi3Terminate`` every instance; the run ended well."""
        inst = self.instances[0]
        try:
            for inst in self.instances:
                assert inst.slave is not None
                inst.slave.terminate()
        except FMICallException as exc:
            self.failed(inst, exc)
            raise fmi_error(inst, exc, t) from None
        self.ok = True

    # --------------------------------------------------------------------- failures --
    def failed(self, inst: Instance, exc: FMICallException) -> None:
        """After fatal no function of that FMU may be called (FMI 2.0, 2.1.3; FMI 3.0,
        2.3.1): its instances and their log callbacks are kept, never freed."""
        if exc.status >= 4:
            for other in self.instances:  # inst among them
                if other.md.guid == inst.md.guid:
                    other.fatal = True
                    keep_forever(other.slave)
            if self.pool is not None:
                self.pool.abandon(inst.unzipdir)
            keep_forever(self.callbacks)

    def divergence(self, t: float) -> str:
        """Why the outputs at ``t`` are not finite: the first such column, and what the
        FMUs logged last."""
        row = self.view[self.record_index]  # in column order, as the CSV shows them
        bad = int(np.flatnonzero(~np.isfinite(row))[0])
        said = [f"{i.name} logged{last_log(i)}" for i in self.instances if i.log]
        return (
            f"simulation diverged at t = {t!r}: {self.headers[1 + bad]} = "
            f"{float(row[bad])!r}" + (f" ({'; '.join(said)})" if said else "")
        )

    def _release(self, inst: Instance, slave: Any) -> None:
        # Free only: unloading a pythonfmu library while the shared interpreter still holds
        # objects it made corrupted the heap at exit (about 1 run in 100).
        if inst.fatal:
            return  # abandoned: the standard allows no call, not even a free
        if self.pool is not None and self.ok and inst.reusable:
            self.pool.give_back(inst, slave)
        else:
            free_instance(slave)


def _lacking(exc: Exception) -> str:
    """What a library lacks, from the loader's message (without the extracted path)."""
    found = re.search(r"undefined symbol: (\w+)", str(exc))
    return f"it lacks {found.group(1)}" if found else " ".join(str(exc).split())
