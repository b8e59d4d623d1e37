"""One FMU instance of a run: its model description, its exchange buffers and its calls.

Each FMU gets one ``fmi2SetReal`` (all its inputs), one ``fmi2DoStep`` and one
``fmi2GetReal`` (all its outputs) per macro step (FMI 3.0: ``fmi3SetFloat64``,
``fmi3DoStep``, ``fmi3GetFloat64``), called through the typed ctypes function pointers
(each status checked) with preallocated arrays and arguments: an FMU's get writes straight
into its slice of the one output buffer, its inputs are gathered from that buffer with one
``numpy.take``. Nothing here allocates per step.

Outputs of the other types (FMI 2.0's Integer, Boolean and Enumeration; FMI 3.0's Float32,
integers, Boolean and Enumeration) are read for the record only, after the step, with one
typed get per type into their slices of the system's typed buffers (:meth:`get_typed`).
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Real, fmi2ValueReference
from fmpy.model_description import ModelDescription, ScalarVariable

from cosim.base.errors import SimulationError
from cosim.config.integration import CO_SIMULATION
from cosim.config.scenario import Component
from cosim.fmi.versions import Api, api


def _real_buffers(n: int, vrs: list[int]) -> tuple[Any, Any, np.ndarray]:
    vr = (fmi2ValueReference * n)(*vrs)
    values = (fmi2Real * n)()
    view = np.ctypeslib.as_array(values) if n else np.zeros(0)
    return vr, values, view


@dataclass
class Instance:
    """One FMU instance and its preallocated exchange buffers.

    ``outputs`` are the Real outputs the master exchanges and records; ``typed`` the
    outputs of the other recorded types (read after each step for the record only).
    """

    component: Component
    md: ModelDescription
    unzipdir: str
    variables: dict[str, ScalarVariable]
    outputs: list[ScalarVariable]
    slave: Any = None  # fmpy's FMU2Slave or FMU3Slave
    log: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)  # messages logged with status >= error
    fatal: bool = False  # the FMU returned fmi2Fatal: no further call on its instances
    #: position among the connected inputs -> what it is fed instead of its source's
    #: output: a function of that output (a constant, a bias, a delay line, ...)
    forced: dict[int, Callable[[float], float]] = field(default_factory=dict)
    #: connected input name -> its position among the connected inputs
    input_positions: dict[str, int] = field(default_factory=dict)
    typed: list[ScalarVariable] = field(default_factory=list)
    #: False once the FMU asked to end a run: not given back to a pool (a reset need not
    #: clear that request: the Reference FMUs' Stair keeps it)
    reusable: bool = True
    #: (raw getter, vrs, count, pointer into a typed buffer, value tail) per typed getter
    typed_reads: list[tuple[Any, Any, int, Any, tuple]] = field(default_factory=list)
    interface: str = CO_SIMULATION  # or MODEL_EXCHANGE (cosim.fmi.model_exchange)
    #: FMPy ``Input`` objects of the tables driving some of its inputs (cosim.run.input_feed)
    tables: list[Any] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.component.name

    @property
    def api(self) -> Api:
        """The calls of this FMU's FMI version."""
        return api(self.md)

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
        self.out_ptr = ctypes.cast(
            ctypes.byref(buffer, 8 * self.out_start), ctypes.POINTER(fmi2Real)
        )
        assert self.slave is not None
        calls, dll = self.api, self.slave.dll
        self.handle = self.slave.component
        self.names = (calls.set_real, calls.do_step, calls.get_real)
        self.c_set, self.c_get = getattr(dll, calls.set_real), getattr(dll, calls.get_real)
        self.set_tail, self.get_tail = calls.value_tail(self.n_in), calls.value_tail(self.n_out)
        self.attach_step(dll)

    def attach_step(self, dll: Any) -> None:
        """Take the raw step function, its arguments, and FMI 3.0's terminateSimulation
        flag and lastSuccessfulTime (set in a step)."""
        self.c_step = getattr(dll, self.api.do_step)
        self.step_tail, self.terminate_flag, self.reached = self.api.step_tail()

    def start_continuous(self, t0: float, stop: float) -> None:
        """After initialization: nothing for a co-simulation FMU (Model Exchange: see
        :mod:`cosim.fmi.model_exchange`)."""

    def between_steps(self, action: Callable[[], None]) -> None:
        """Do ``action`` (set a variable) between two steps: at once here; a Model
        Exchange FMU in continuous time takes it in event mode."""
        action()

    def attach_typed(self, groups: list[tuple[str, list[int], ctypes.Array, int]]) -> None:
        """Bind the typed reads: per getter, its value references and the typed buffer
        (with the offset) its values go to."""
        assert self.slave is not None
        dll, calls = self.slave.dll, self.api
        self.typed_reads = []
        for getter, vrs, buffer, start in groups:
            ctype = buffer._type_
            pointer = ctypes.cast(
                ctypes.byref(buffer, ctypes.sizeof(ctype) * start), ctypes.POINTER(ctype)
            )
            vr = (fmi2ValueReference * len(vrs))(*vrs)
            self.typed_reads.append(
                (getattr(dll, getter), vr, len(vrs), pointer, calls.value_tail(len(vrs)))
            )
        self.typed_names = [g[0] for g in groups]

    def get_typed(self) -> None:
        """Read the outputs of the other types into their typed buffers (one call per
        getter)."""
        for i, (c_get, vr, n, pointer, tail) in enumerate(self.typed_reads):
            status = c_get(self.handle, vr, n, pointer, *tail)
            if status > 1:
                raise FMICallException(self.typed_names[i], status)

    def gather(self, view: np.ndarray) -> None:
        """Gather the inputs from the output buffer ``view`` (forced ones as forced)."""
        np.take(view, self.in_src, out=self.in_view)
        if self.forced:
            for position, feed in self.forced.items():
                self.in_view[position] = feed(float(self.in_view[position]))

    def set_gathered(self) -> None:
        """Set the gathered inputs (one call)."""
        status = self.c_set(self.handle, self.in_vr, self.n_in, self.in_values, *self.set_tail)
        if status > 1:
            raise FMICallException(self.names[0], status)

    def set_inputs(self, view: np.ndarray) -> None:
        """Gather the inputs from the output buffer ``view`` and set them (one call)."""
        if self.n_in:
            self.gather(view)
            self.set_gathered()

    def get_outputs(self) -> None:
        """Read every output into its slice of the buffer (one call)."""
        if self.n_out:
            status = self.c_get(self.handle, self.out_vr, self.n_out, self.out_ptr, *self.get_tail)
            if status > 1:
                raise FMICallException(self.names[2], status)

    def step(self, t: float, h: float) -> None:
        """``fmi2DoStep``/``fmi3DoStep`` from ``t`` over ``h``."""
        status = self.c_step(self.handle, t, h, *self.step_tail)
        if status > 1 or (self.terminate_flag is not None and self.terminate_flag.value):
            self._asked_or_failed(status, t, h)

    def _asked_or_failed(self, status: int, t: float, h: float) -> None:
        """A step that did not simply succeed: :class:`TerminateRequested` if the FMU asked
        to end the run (saying whether it completed the step), else the failed call. A
        discard whose FMU logged an error as its last message is a failure even if it also
        says terminated (pythonfmu says so after every discard): the error says why."""
        calls = self.api
        said_error = bool(self.errors) and bool(self.log) and self.log[-1] is self.errors[-1]
        if not calls.asked_to_end(self.slave, status, self.terminate_flag) or (
            status > 1 and said_error  # it discarded because of the error it just logged
        ):
            raise FMICallException(self.names[1], status)
        end = t + h
        reached = end if status <= 1 else calls.last_successful_time(self.slave, self.reached, t)
        how = (
            "returned fmi2Discard with fmi2Terminated"
            if calls.version == "2.0"
            else "returned terminateSimulation = true" + (" with fmi3Discard" if status > 1 else "")
        )
        completed = reached >= end - 1e-9 * max(1.0, abs(end))
        self.reusable = False
        raise TerminateRequested(self.names[1], how, completed, reached)


class TerminateRequested(FMICallException):
    """A step asked the master to end the simulation: FMI 2.0's ``fmi2Discard`` with
    ``fmi2Terminated`` true, FMI 3.0's ``terminateSimulation``. Not a failure: the run ends
    normally after the communication step it came in. ``completed``: the FMU reached the
    step's end (its last successful time, ``reached``); pythonfmu's ``do_step`` returning
    False asks to end without taking the step."""

    def __init__(self, function: str, how: str, completed: bool = True, reached: float = 0.0):
        super().__init__(function, 0)
        self.function, self.how, self.completed, self.reached = function, how, completed, reached
        self.args = (f"{function} {how}",)


class StepFailed(Exception):
    """An FMI call of ``instance`` failed during a step."""

    def __init__(self, instance: Instance, error: FMICallException) -> None:
        super().__init__(str(error))
        self.instance, self.error = instance, error


def last_log(inst: Instance) -> str:
    """The instance's last log message, on one line."""
    if not inst.log:
        return ""
    return ": " + " ".join(inst.log[-1].split())


def fmi_error(inst: Instance, exc: FMICallException, t: float) -> SimulationError:
    """The one-line error of a failed FMI call: instance, call, time, its last message."""
    call = str(exc).rstrip(".")
    return SimulationError(f"{inst.name}: {call} at t = {t!r}{last_log(inst)}")
