"""A generic fixed-step co-simulation master for FMI 2.0 and 3.0 co-simulation FMUs, on fmpy.

The master knows nothing about the models: a :class:`~cosim.run.system.System` opens, wires,
instantiates and initializes the scenario's FMUs; an algorithm of
:mod:`cosim.run.algorithms` steps them (Gauss-Seidel or Jacobi, the coupling stated there);
observers (:mod:`cosim.run.observers`) record, check, report and stop. The loop below is all
the master does itself.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from contextlib import ExitStack

import numpy as np

from cosim.base.errors import SimulationError
from cosim.base.stop import StopToken
from cosim.config.scenario import Scenario
from cosim.fmi.instance import StepFailed, fmi_error
from cosim.fmi.pool import InstancePool, shared
from cosim.run.algorithms import ALGORITHMS, EndRequested
from cosim.run.event_runner import Events
from cosim.run.observers import (
    DivergenceCheck,
    InputTables,
    Observer,
    Progress,
    ProgressReport,
    Recorder,
    Sink,
    Stop,
    StopCheck,
    hooks,
)
from cosim.run.results import Result, RunFailed
from cosim.run.system import System


class Master:
    """Runs a scenario's FMUs in a fixed-step loop.

    With a :class:`InstancePool` the FMUs are extracted and instantiated once per process
    and reset between runs (campaign workers); without one the process's shared pool
    (:func:`cosim.fmi.pool.shared`) extracts each FMU once and every run instantiates and frees.
    """

    def __init__(self, scenario: Scenario, pool: InstancePool | None = None) -> None:
        self.scenario = scenario
        self.pool = pool
        self.warnings: list[str] = []

    def run(
        self,
        progress: Progress | None = None,
        sink: Sink | None = None,
        block: int = 4096,
        stop_token: StopToken | None = None,
        observers: Sequence[Observer] = (),
    ) -> Result:
        """Run the scenario; raise :class:`~cosim.run.results.RunFailed` (``Divergence``,
        ``Interrupted``) or :class:`~cosim.base.errors.SimulationError` on failure.

        With ``sink`` the recorded rows are handed over (headers, rows) in blocks of
        ``block`` rows as the run goes (and on failure, those done) and the result holds
        none: memory stays flat for any length. Without it the result holds every row.
        ``stop_token`` ends the run at the next step boundary once set; ``observers`` watch (and
        may act on) every step after the master's own.
        """
        sc = self.scenario
        recorder = Recorder(sink, block)
        watching: list[Observer] = [recorder, DivergenceCheck()]
        watching += [StopCheck(stop_token)] if stop_token is not None else []
        watching += [ProgressReport(progress)] if progress is not None else []
        watching += [InputTables()] if sc.inputs else []
        watching += [Events(sc.events)] if sc.events else []
        watching += list(observers)
        n, t0, h = sc.n_steps, sc.start_time, sc.step_size
        with ExitStack() as stack:
            stack.callback(self._restore_folder, _working_folder())  # after the FMUs are freed
            pool = self.pool if self.pool is not None else shared()  # extracted once
            system = System(sc, pool, stack, self.warnings)
            system.open()
            system.instantiate()
            system.initialize()
            step = ALGORITHMS[sc.algorithm](system.instances, system.view).step
            before, after = hooks(watching, "before_step"), hooks(watching, "after_step")
            # the divergence check sums the outputs: quiet when that overflows
            stack.enter_context(np.errstate(over="ignore", invalid="ignore"))
            t, ended = t0, None
            try:
                for observer in watching:
                    observer.start(system, n)
                for k in range(n):
                    t = t0 + k * h  # t_k = t0 + k h, as numpy's t0 + arange(n + 1) * h
                    for hook in before:
                        hook(k, t)
                    try:
                        step(t, h)
                    except EndRequested as asked:  # every component stepped: the last step
                        ended = asked
                        if not asked.request.completed:  # the asking FMU did not reach t_k+1
                            self._ended(system, ended, t)
                            break
                    t = t0 + (k + 1) * h
                    for hook in after:
                        hook(k + 1, t)
                    if ended is not None:
                        if k + 1 < n:  # an FMU that asks at the stop time ends nothing early
                            self._ended(system, ended, t)
                        break
            except Stop as stopped:
                raise stopped.kind(str(stopped), self._end(watching, recorder)) from None
            except StepFailed as failed:
                system.failed(failed.instance, failed.error)
                message = str(fmi_error(failed.instance, failed.error, t))
                raise RunFailed(message, self._end(watching, recorder)) from None
            try:
                system.terminate(t)
            except SimulationError as exc:
                raise RunFailed(str(exc), self._end(watching, recorder)) from None
        return self._end(watching, recorder, complete=True)

    def _restore_folder(self, here: str | None) -> None:
        """Back to the working folder ``here`` if an FMU changed it (relative paths of the
        command stay what they were), with a warning."""
        now = _working_folder()
        if here is None or now == here:
            return
        try:
            os.chdir(here)
        except OSError:
            self.warnings.append(f"warning: an FMU changed the working folder to {now}")
            return
        self.warnings.append(
            f"warning: an FMU changed the working folder to {now}; changed back to {here}"
        )

    def _ended(self, system: System, asked: EndRequested, t: float) -> None:
        """Note in the sidecar and in one warning which component ended the run, when."""
        name, request = asked.instance.name, asked.request
        system.metadata["ended_early"] = {
            "component": name,
            "time": t,
            "call": request.function,
            "how": request.how,
            "step_completed": request.completed,
        }
        step = "in its step to" if request.completed else "without completing its step from"
        self.warnings.append(
            f"{name} asked to end the run {step} t = {t!r} ({request.function} "
            f"{request.how}): the run ended there, normally"
        )

    @staticmethod
    def _end(watching: list[Observer], recorder: Recorder, complete: bool = False) -> Result:
        for observer in watching:
            observer.finish(complete)
        return recorder.result(complete)


def _working_folder() -> str | None:
    try:
        return os.getcwd()
    except OSError:  # removed under us
        return None
