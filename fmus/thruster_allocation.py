"""FMU wrapper of the thruster allocation of Section 3 (eqs 7-11)."""

from __future__ import annotations

from operator import attrgetter

from auv.components import ThrusterAllocation as AllocationModel
from auv.parameters import ThrusterParameters
from auv_fmu.rows import thruster_parameters
from auv_fmu.slave import ModelSlave, Var

TAU = ("tau_X", "tau_Z", "tau_N")
COMMANDS = ("T1", "T2", "T3", "T4")
tau = attrgetter(*TAU)


class ThrusterAllocation(ModelSlave):
    """Surge/heave force and yaw moment to four normalized thruster commands (eq 11)."""

    VARIABLES = (
        Var("tau_X", "input", "N", "surge force demand"),
        Var("tau_Z", "input", "N", "heave force demand"),
        Var("tau_N", "input", "N.m", "yaw moment demand"),
        *(
            Var(
                n,
                "output",
                "1",
                f"demanded normalized command of thruster {n[1]}, T/Tm, never clipped",
            )
            for n in COMMANDS
        ),
        *thruster_parameters(),
    )

    def configure(self) -> None:
        self.model = AllocationModel(ThrusterParameters(self.K, self.R, self.Tm))

    def compute_outputs(self) -> None:
        self.put(COMMANDS, self.model.outputs(tau(self)))
