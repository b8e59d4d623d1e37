"""A probe FMU for the engine's tests: its outputs are what it was fed."""

from __future__ import annotations

from auv_fmu.slave import ModelSlave, Var


class Echo(ModelSlave):
    """After each step, y1 and y2 are the inputs set before it, yp and yq its parameters."""

    VARIABLES = (
        Var("u1", "input", "1", "first input"),
        Var("u2", "input", "1", "second input"),
        Var("p", "parameter", "1", "a tunable parameter"),
        Var("q", "parameter", "1", "a fixed parameter", fixed=True),
        Var("y1", "output", "1", "u1 as set before the step"),
        Var("y2", "output", "1", "u2 as set before the step"),
        Var("yp", "output", "1", "p during the step"),
        Var("yq", "output", "1", "q"),
    )

    def compute_outputs(self) -> None:
        self.y1, self.y2, self.yp, self.yq = self.u1, self.u2, self.p, self.q
