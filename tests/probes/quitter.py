"""A probe FMU for the engine's tests: a clock that asks the master to end the simulation
from ``quit_at`` on: built for FMI 3.0 with ``terminateSimulation`` (the step completed),
for FMI 2.0 by returning False from ``do_step`` without logging an error (pythonfmu:
fmi2Discard with fmi2Terminated, the last successful time the step's start)."""

from __future__ import annotations

from auv_fmu import slave
from auv_fmu.slave import ModelSlave, Var


class Quitter(ModelSlave):
    """Outputs its time; its steps to t >= quit_at ask to end the simulation."""

    VARIABLES = (
        Var("quit_at", "parameter", "s", "time from which the steps ask to end", 0.05),
        Var("s", "output", "s", "this FMU's time"),
    )

    def compute_outputs(self) -> None:
        self.s = self.time

    def do_step(self, current_time: float, step_size: float):
        result = super().do_step(current_time, step_size)
        if slave.FMI_VERSION == 3 and self.time >= self.quit_at - 1e-12:
            from pythonfmu3 import Fmi3StepResult

            return Fmi3StepResult(terminateSimulation=True)
        if slave.FMI_VERSION == 2 and self.time >= self.quit_at - 1e-12:
            return False
        return result
