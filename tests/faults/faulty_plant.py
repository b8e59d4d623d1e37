"""A plant FMU that honours the AUVPlant contract and fails on request (fault injection).

``fault`` picks the failure and ``fault_time`` [s] the first step it hits:

* ``raise``: an exception escapes ``do_step`` (pythonfmu reports fmi2Fatal);
* ``discard``: ``do_step`` returns False with a logged reason (fmi2Discard);
* ``nan``: the outputs become NaN (a divergence);
* ``log_error``: an error is logged while the step succeeds;
* ``segfault``: the process dies of SIGSEGV (a crashing native FMU);
* ``hang``: ``do_step`` never returns (a hung FMU);
* ``exit0``: ``do_step`` ends the process with status 0 (``os._exit(0)``);
* ``chdir``: ``do_step`` changes the working folder (to the temporary folder), then steps.
"""

from __future__ import annotations

from pythonfmu.enums import Fmi2Status

from auv.components import Plant
from auv_fmu.plant import PLANT_VARIABLES, SATURATION, PlantSlave
from auv_fmu.slave import Var

FAULTS = ("none", "raise", "discard", "nan", "log_error", "segfault", "hang", "exit0", "chdir")


class FaultyPlant(PlantSlave):
    """The paper's plant, failing on request at fault_time (for the fault-injection tests)."""

    VARIABLES = (
        *PLANT_VARIABLES,
        SATURATION,
        Var("fault", "parameter", "", f"injected fault: {', '.join(FAULTS)}", "none"),
        Var("fault_time", "parameter", "s", "time of the first faulty step", 0.5),
    )

    def make_model(self) -> Plant:
        return Plant()

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.fault != "none" and current_time >= self.fault_time - 1e-12:
            if self.fault == "raise":
                raise RuntimeError(f"injected exception at t = {current_time!r}")
            if self.fault == "discard":
                return self._refuse(f"injected discard at t = {current_time!r}")
            if self.fault == "segfault":
                import ctypes

                ctypes.string_at(0)  # reads address 0: SIGSEGV
            if self.fault == "hang":
                import time

                while True:
                    time.sleep(1.0)
            if self.fault == "exit0":
                import os

                os._exit(0)
            if self.fault == "chdir":
                import os
                import tempfile

                os.chdir(tempfile.gettempdir())
            if self.fault == "log_error":
                self.log(f"injected error at t = {current_time!r}", Fmi2Status.error)
            if self.fault == "nan":
                done = super().do_step(current_time, step_size)
                self.x = float("nan")
                return done
        return super().do_step(current_time, step_size)
