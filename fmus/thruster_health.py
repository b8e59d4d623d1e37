"""FMU wrapper of the thrusters' health: the signal a fault detection would give."""

from __future__ import annotations

from operator import attrgetter

from auv_fmu.slave import ModelSlave, Var

LEVELS = ("level1", "level2", "level3", "level4")
OUTPUTS = ("h1", "h2", "h3", "h4")
levels = attrgetter(*LEVELS)


class ThrusterHealth(ModelSlave):
    """Health of the four thrusters (1 healthy, 0 lost, in between the fraction each
    delivers), from tunable parameters: an event sets them during a run."""

    VARIABLES = (
        *(
            Var(n, "parameter", "1", f"health of thruster {n[-1]}, clipped to [0, 1]", 1.0)
            for n in LEVELS
        ),
        *(
            Var(n, "output", "1", f"health of thruster {n[-1]}: 1 healthy, 0 lost", 1.0)
            for n in OUTPUTS
        ),
    )

    def compute_outputs(self) -> None:
        self.put(OUTPUTS, (min(max(float(v), 0.0), 1.0) for v in levels(self)))
