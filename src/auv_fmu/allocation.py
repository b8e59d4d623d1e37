"""The thruster allocation of Section 3 (eqs 7-11) as a part: its ``Var`` rows and glue,
for the FMU ``ThrusterAllocation`` and the one-FMU ``AUVController``."""

from __future__ import annotations

from operator import attrgetter
from typing import Any

from auv.allocation import HEALTHY, allocate_with_health, delivered, generalized_force
from auv.parameters import ThrusterParameters

from .parts import Part
from .rows import HEALTH, health, thruster_parameters
from .slave import Var

TAU = ("tau_X", "tau_Z", "tau_N")
COMMANDS = ("T1", "T2", "T3", "T4")
UNMET = ("tau_X_unmet", "tau_Z_unmet", "tau_N_unmet")
tau = attrgetter(*TAU)


class Allocation(Part):
    """Surge/heave force and yaw moment to four normalized thruster commands (eq 11), over
    the thrusters the health inputs say are left (auv.allocation.allocate_with_health)."""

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
        *HEALTH,
        Var(
            "reconfigure",
            "parameter",
            "",
            "spread the demand over the thrusters the health inputs leave (false: allocate "
            "as if all were healthy)",
            True,
        ),
        Var(
            "yaw_priority",
            "parameter",
            "1",
            "with one horizontal thruster left, the weight of yaw against surge: 1 yaw first, "
            "0 surge first",
            1.0,
            min=0.0,
            max=1.0,
        ),
        Var("tau_X_unmet", "output", "N", "surge force the healthy thrusters cannot give"),
        Var("tau_Z_unmet", "output", "N", "heave force the healthy thrusters cannot give"),
        Var("tau_N_unmet", "output", "N.m", "yaw moment the healthy thrusters cannot give"),
        *thruster_parameters(),
    )

    def configure(self, s: Any) -> None:
        self.params = ThrusterParameters(s.K, s.R, s.Tm)

    def compute_outputs(self, s: Any) -> None:
        demand, known = tau(s), health(s)
        if s.reconfigure:
            commands, unmet = allocate_with_health(demand, self.params, known, s.yaw_priority)
        else:  # blind to the faults: what the thrusters left cannot give is unmet
            commands, unmet = allocate_with_health(demand, self.params)
            if known != HEALTHY:
                done = generalized_force(delivered(commands, known), self.params)
                unmet = (demand[0] - done[0], demand[1] - done[1], demand[2] - done[2])
        s.put(COMMANDS, commands)
        s.put(UNMET, unmet)
