"""A Model Exchange component: an FMU the master integrates between communication points.

The step is FMPy's ``simulateME`` loop, call for call (so that a component without
connected inputs gives FMPy's numbers bit for bit): from ``t_k`` the solver integrates to
the next of ``t_{k+1}`` and the FMU's next time event; after each solver step the FMU gets
its time and, if it asks for it, ``completedIntegratorStep``; a time, state or step event
is handled in event mode (``newDiscreteStates``/``updateDiscreteStates`` until done) and
the solver restarts there. The solver is FMPy's own ``fmpy.sundials.CVodeSolver`` (BDF,
``maxStep = (stop - start) / 50``, 500 steps per call, the relative tolerance of the
scenario, FMPy's 1e-5 by default), or a fixed-step explicit method.

Connected inputs are held over a step, as a co-simulation FMU holds them. One that
changes at ``t_k`` is an event: the FMU enters event mode, takes the new values, updates
its discrete states, and the solver restarts at ``t_k``; a component with connected inputs
also gets ``t_{k+1}`` as CVode's stop time, so that it never evaluates the model past the
communication point with inputs that are about to change. Input tables are FMPy's own
``Input`` objects, applied as ``simulateME`` applies them: continuous values after every
solver step and in the root function, everything in event mode at the table's events.
"""

from __future__ import annotations

import ctypes
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.model_description import ModelDescription

from cosim.base import memory
from cosim.base.errors import InputError, SimulationError
from cosim.config.scenario import MAX_STEPS, Component, Scenario
from cosim.fmi.instance import Instance, TerminateRequested


def check_solver(component: Component, md: ModelDescription, sc: Scenario) -> None:
    """Refuse, before anything is made, a solver the run cannot afford: a fixed step that
    does not divide the macro step or makes more than the master's most steps, or a model
    whose states and event indicators need more memory than the budget (CVode's dense
    Jacobian is nx² numbers)."""
    where = f"component {component.name}"
    solver = component.solver
    if solver.step is not None:
        steps = solver.substeps(sc.step_size, where) * sc.n_steps
        if steps > MAX_STEPS:
            raise InputError(
                f"{where}: solver step {solver.step!r} makes {steps:.3g} fixed steps, more "
                f"than {MAX_STEPS:.0e}"
            )
    nx, nz = md.numberOfContinuousStates, md.numberOfEventIndicators or 0
    memory.require(
        8.0 * (max(nx, 1) ** 2 + 8 * max(nx, 1) + 4 * nz),
        f"{where}: its {nx} continuous states and {nz} event indicators",
        "run it as co-simulation, or with fewer states",
    )


class IntegrationFailed(FMICallException):
    """The solver could not integrate the FMU (or a call it made failed)."""

    def __init__(self, message: str, status: int = 3) -> None:
        super().__init__("", status)
        self.args = (message,)

    def __str__(self) -> str:
        return str(self.args[0])


class _Tables:
    """The ``input`` the FMPy solver calls in its root function: the instance's input
    tables (FMPy ``Input`` objects), applied at that time as ``simulateME`` does; connected
    inputs are held over a step, so without tables there is nothing to apply."""

    def __init__(self, tables: list[Any]) -> None:
        self.tables = tables

    def apply(self, time: float, **options: Any) -> None:
        for table in self.tables:
            table.apply(time, **options)

    def next_event(self, time: float) -> float:
        """The earliest input event of the tables after ``time`` (inf: none)."""
        return min((float(t.nextEvent(time)) for t in self.tables), default=math.inf)


#: The SUNDIALS logger without output that every solver uses (made once).
_SILENT: list[ctypes.c_void_p] = []


@dataclass(frozen=True)
class _Sundials:
    """The SUNDIALS functions our CVode calls besides FMPy's, with their ctypes signatures."""

    set_stop: Any  # CVodeSetStopTime
    set_logger: Any  # SUNContext_SetLogger
    destroy_vector: Any
    destroy_matrix: Any
    free_solver: Any
    free_context: Any


def _sundials() -> _Sundials:
    """The functions of FMPy's SUNDIALS libraries our CVode needs, declared; the first call
    also makes the one logger that writes nowhere (one open file), for every solver."""
    from fmpy.sundials.libraries import sundials_core, sundials_cvode

    set_stop = sundials_cvode.CVodeSetStopTime
    set_stop.argtypes, set_stop.restype = [ctypes.c_void_p, ctypes.c_double], ctypes.c_int
    create, set_logger = sundials_core.SUNLogger_Create, sundials_core.SUNContext_SetLogger
    create.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(ctypes.c_void_p)]
    set_logger.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    if not _SILENT:
        logger = ctypes.c_void_p()
        if create(0, 0, ctypes.byref(logger)) == 0:
            for level in ("Error", "Warning"):
                setter = getattr(sundials_core, f"SUNLogger_Set{level}Filename")
                setter.argtypes = [ctypes.c_void_p, ctypes.c_char_p]
                setter(logger, os.devnull.encode())
            _SILENT.append(logger)
    free = [sundials_core.N_VDestroy, sundials_core.SUNMatDestroy, sundials_core.SUNLinSolFree]
    for function in free:
        function.argtypes = [ctypes.c_void_p]
    free_context = sundials_core.SUNContext_Free
    free_context.argtypes = [ctypes.POINTER(ctypes.c_void_p)]
    return _Sundials(set_stop, set_logger, free[0], free[1], free[2], free_context)


def _cvode_class() -> type:
    """FMPy's CVode solver, made to stop on a failed FMU call instead of printing it
    (ctypes ignores exceptions in callbacks), and able to stop at a given time."""
    from fmpy.sundials import CVodeSolver

    return type("Cvode", (_Guarded, CVodeSolver), {"library": _sundials()})


class _Guarded:
    """What our CVode adds to FMPy's ``CVodeSolver``, which :func:`_cvode_class` mixes it
    into (``super()`` is that solver): a failed FMU call kept and raised after CVode
    returns, a stop time, silence, and every SUNDIALS object freed."""

    failure: BaseException | None = None
    library: _Sundials
    cvode_mem: Any  # FMPy's, once started

    def __init__(self, **arguments):
        super().__init__(**arguments)
        # SUNDIALS prints its errors on stderr and its warnings on stdout (where the
        # command prints its result's path); the run says them in one line instead
        # (the error handler FMPy pushed keeps the message)
        if _SILENT:
            self.library.set_logger(self.sunctx, _SILENT[0])

    def f(self, t, y, ydot, user_data):
        try:
            return super().f(t, y, ydot, user_data)
        except BaseException as exc:  # noqa: BLE001 - kept, raised after CVode returns
            self.failure = self.failure or exc
            return -1  # unrecoverable: CVode returns at once

    def g(self, t, y, gout, user_data):
        try:
            return super().g(t, y, gout, user_data)
        except BaseException as exc:  # noqa: BLE001
            self.failure = self.failure or exc
            return -1

    def __del__(self):
        """FMPy frees CVode's memory only: the vectors, the matrix, the linear solver
        and the context too (a campaign makes one solver per run)."""
        library = self.library
        if hasattr(self, "cvode_mem"):  # a solver that failed to start has less
            super().__del__()
        for name, function in (
            ("x", library.destroy_vector),
            ("abstol", library.destroy_vector),
            ("LS", library.free_solver),
            ("A", library.destroy_matrix),
        ):
            if getattr(self, name, None):
                function(getattr(self, name))
        if getattr(self, "sunctx", None):
            library.free_context(ctypes.byref(ctypes.c_void_p(self.sunctx.value)))

    def stop_at(self, time: float) -> None:
        self.library.set_stop(self.cvode_mem, time)

    def step(self, t, t_next):
        self.failure = None
        try:
            result = super().step(t, t_next)
        except RuntimeError:
            if self.failure is None:
                code, _where, _file, message = self.error_info or (0, "", "", "")
                said = " ".join(str(message).split()) or "no message"
                raise IntegrationFailed(f"CVode failed (flag {code}): {said}") from None
        if self.failure is not None:
            if isinstance(self.failure, FMICallException):
                raise self.failure
            raise IntegrationFailed(f"CVode failed: {self.failure}")
        return result


class FixedStep:
    """Explicit Euler or classical Runge-Kutta on the FMU's states, in steps of at most
    ``step``; a state event is found at the end of the step in which an event indicator
    changed sign (no root finding)."""

    def __init__(
        self, method: str, step: float, nx: int, nz: int, fmu: Any, derivatives, completed: bool
    ) -> None:
        self.method, self.step_size, self.fmu, self.get_dx = method, step, fmu, derivatives
        self.completed = completed  # call completedIntegratorStep after each inner step
        #: (enterEventMode, terminateSimulation) of the call that ended a step early
        self.called: tuple[bool, bool] | None = None
        self.x, self.k = np.zeros(nx), np.zeros((4, nx))
        self.z, self.z_before = np.zeros(nz), np.zeros(nz)
        as_pointer = lambda a: a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))  # noqa: E731
        self.px, self.pz = as_pointer(self.x), as_pointer(self.z)
        self.pk = [as_pointer(row) for row in self.k]
        self.state = np.zeros(nx)
        self.pstate = as_pointer(self.state)
        if nz:
            fmu.getEventIndicators(self.pz, nz)

    def _rates(self, t: float, x: np.ndarray, into: int) -> None:
        self.fmu.setTime(t)
        self.state[:] = x
        self.fmu.setContinuousStates(self.pstate, self.state.size)
        self.get_dx(self.pk[into], self.state.size)

    def step(self, t: float, t_next: float) -> tuple[bool, np.ndarray, float]:
        nx = self.x.size
        n = max(1, math.ceil((t_next - t) / self.step_size * (1 - 1e-9)))
        dt = (t_next - t) / n
        for i in range(n):
            start, end = t + i * dt, (t_next if i == n - 1 else t + (i + 1) * dt)
            dt_i = end - start
            if nx:
                self.fmu.getContinuousStates(self.px, nx)
                x, k = self.x.copy(), self.k
                self._rates(start, x, 0)
                if self.method == "euler":
                    new = x + dt_i * k[0]
                else:
                    self._rates(start + 0.5 * dt_i, x + 0.5 * dt_i * k[0], 1)
                    self._rates(start + 0.5 * dt_i, x + 0.5 * dt_i * k[1], 2)
                    self._rates(end, x + dt_i * k[2], 3)
                    new = x + dt_i / 6.0 * (k[0] + 2.0 * k[1] + 2.0 * k[2] + k[3])
                self.state[:] = new
                self.fmu.setTime(end)
                self.fmu.setContinuousStates(self.pstate, nx)
            else:
                self.fmu.setTime(end)
            if self.z.size:
                self.z_before[:] = self.z
                self.fmu.getEventIndicators(self.pz, self.z.size)
                crossed = (self.z_before < 0) != (self.z < 0)
                if crossed.any():
                    return True, crossed.astype(np.int32), end
            if self.completed and i < n - 1:  # the last one: the caller's, as for CVode
                step_event, terminate = self.fmu.completedIntegratorStep()
                if step_event or terminate:  # the caller handles it, at this step's end
                    self.called = (bool(step_event), bool(terminate))
                    return False, np.zeros(self.z.size, dtype=np.int32), end
        return False, np.zeros(self.z.size, dtype=np.int32), t_next

    def reset(self, time: float) -> None:
        if self.z.size:
            self.fmu.getEventIndicators(self.pz, self.z.size)


@dataclass
class ModelExchangeInstance(Instance):
    """An instance of a Model Exchange FMU (FMU2Model/FMU3Model) that steps like a
    co-simulation one: :meth:`step` integrates it from ``t`` over ``h``."""

    continuous: bool = False  # in continuous-time mode (initialization is over)
    pending: bool = False  # connected inputs changed: set them at the next step
    asked: TerminateRequested | None = None  # a request to end, raised at the next step

    def attach_step(self, dll: Any) -> None:
        self.c_step = None
        self.names = (self.names[0], "integration", self.names[2])
        self.step_tail, self.terminate_flag, self.reached = (), None, None

    # ------------------------------------------------------------------ initialization --
    def start_continuous(self, t0: float, stop: float) -> None:
        """After initialization mode: the discrete states updated (as FMPy), continuous
        time mode, and the solver made."""
        fmu, md, solver = self.slave, self.md, self.component.solver
        self.inputs = _Tables(self.tables)
        self.t0, self.time = t0, t0
        self.next_event: float | None = None
        self._update_discrete_states(t0, initial=True)
        self.needs_completed = bool(md.modelExchange.needsCompletedIntegratorStep)
        nx, nz = md.numberOfContinuousStates, md.numberOfEventIndicators
        version3 = self.api.version != "2.0"
        derivatives = fmu.getContinuousStateDerivatives if version3 else fmu.getDerivatives
        if solver.method == "cvode":
            try:
                self.integrator = _cvode_class()(
                    nx=nx,
                    nz=nz,
                    get_x=fmu.getContinuousStates,
                    set_x=fmu.setContinuousStates,
                    get_dx=derivatives,
                    get_z=fmu.getEventIndicators,
                    get_nominals=fmu.getNominalsOfContinuousStates,
                    set_time=fmu.setTime,
                    input=self.inputs,
                    startTime=t0,
                    maxStep=(stop - t0) / 50.0,
                    relativeTolerance=solver.relative_tolerance,
                )
            except FMICallException:
                raise
            except Exception as exc:
                raise SimulationError(f"{self.name}: CVode could not start: {exc}") from None
        else:
            step = solver.step if solver.step is not None else math.inf
            self.integrator = FixedStep(
                solver.method, step, nx, nz, fmu, derivatives, self.needs_completed
            )
        self.capped = self.n_in > 0 and solver.method == "cvode"
        self.applied = self.in_view.copy()
        self.continuous = True

    def _update_discrete_states(self, t: float, initial: bool = False) -> None:
        """Event mode's iteration: the FMU updates its discrete states until it needs no
        more; then continuous-time mode. An FMU that asks to end the run here ends it."""
        fmu = self.slave
        update = fmu.newDiscreteStates if self.api.version == "2.0" else fmu.updateDiscreteStates
        needed, terminate = True, False
        while needed and not terminate:
            needed, terminate, _nominals, _values, defined, next_time = update()
        self.next_event = float(next_time) if defined else None
        if terminate:
            if initial:
                raise SimulationError(
                    f"{self.name}: the FMU asked to end the run in its initial event update"
                )
            self.reusable = False
            raise TerminateRequested(
                "fmi2NewDiscreteStates"
                if self.api.version == "2.0"
                else "fmi3UpdateDiscreteStates",
                "returned terminateSimulation = true",
                completed=False,
                reached=t,
            )
        fmu.enterContinuousTimeMode()

    # ------------------------------------------------------------------------ stepping --
    def set_inputs(self, view: np.ndarray) -> None:
        """Gather the inputs; in continuous time a change is set at the next step, as an
        input event."""
        if not self.continuous:
            super().set_inputs(view)
            return
        if self.n_in:
            self.gather(view)
            self.pending = not np.array_equal(self.in_view, self.applied, equal_nan=True)

    def step(self, t: float, h: float) -> None:
        """Integrate from ``t`` to ``t + h`` (the master's grid point ``t0 + (k+1) h``)."""
        end = self.t0 + (round((t - self.t0) / h) + 1) * h
        if self.asked is not None:
            raise self.asked
        if self.pending:
            self.pending = False
            self._event(self.set_gathered)
            self.applied[:] = self.in_view
        integrator, fmu, inputs = self.integrator, self.slave, self.inputs
        time = self.time
        while not (time > end or math.isclose(time, end)):
            target = end
            input_at = inputs.next_event(time) if self.tables else math.inf
            if target > input_at and not math.isclose(target, input_at):
                target = input_at
            event_at = self.next_event
            if event_at is not None and target > event_at and not math.isclose(target, event_at):
                target = event_at
            input_event = math.isclose(target, input_at)
            time_event = event_at is not None and math.isclose(target, event_at)
            if self.capped:
                integrator.stop_at(target)
            state_event, _roots, time = integrator.step(time, target)
            fmu.setTime(time)
            if self.tables:
                inputs.apply(time, discrete=False)
            step_event, terminate = False, False
            called = getattr(integrator, "called", None)
            if called is not None:  # a fixed step's own call ended it early
                integrator.called = None
                step_event, terminate = called
            elif self.needs_completed:
                step_event, terminate = fmu.completedIntegratorStep()
            if terminate:
                self.time = time
                self.reusable = False
                raise TerminateRequested(
                    "completedIntegratorStep",
                    "returned terminateSimulation = true",
                    completed=math.isclose(time, end),
                    reached=time,
                )
            if input_event or time_event or state_event or step_event:
                fmu.enterEventMode()
                if input_event:
                    inputs.apply(time, after_event=True)
                self.time = time
                self._update_discrete_states(time)
                integrator.reset(time)
        self.time = time

    def between_steps(self, action: Callable[[], None]) -> None:
        """A variable set between steps (an event's): in continuous time, an event; a
        request to end the run that follows ends it at the next step."""
        if not self.continuous:
            action()
            return
        try:
            self._event(action)
        except TerminateRequested as request:
            self.asked = request

    def _event(self, action: Callable[[], None]) -> None:
        """``action`` in event mode at the current time, the discrete states updated, and
        the solver restarted there."""
        self.slave.enterEventMode()
        action()
        self._update_discrete_states(self.time)
        self.integrator.reset(self.time)
