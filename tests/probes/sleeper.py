"""A probe FMU for the engine's tests: a clock that sleeps once, in one step."""

from __future__ import annotations

import time

from auv_fmu.slave import ModelSlave, Var


class Sleeper(ModelSlave):
    """Outputs its time; the step from ``sleep_at`` takes ``sleep_s`` seconds longer."""

    VARIABLES = (
        Var("s", "output", "s", "this FMU's time"),
        Var("sleep_at", "parameter", "s", "the time of the slow step", 1.0),
        Var("sleep_s", "parameter", "s", "how much longer it takes", 0.05),
    )

    def compute_outputs(self) -> None:
        self.s = self.time

    def advance(self, h: float) -> None:
        if abs(self.time - self.sleep_at) < 1e-9:
            time.sleep(self.sleep_s)
