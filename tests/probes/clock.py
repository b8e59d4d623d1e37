"""A probe FMU for the engine's tests: its output ``s`` is its time."""

from __future__ import annotations

from auv_fmu.slave import ModelSlave, Var


class Clock(ModelSlave):
    """Outputs its time: s(t_k) = t_k."""

    VARIABLES = (Var("s", "output", "s", "this FMU's time"),)

    def compute_outputs(self) -> None:
        self.s = self.time
