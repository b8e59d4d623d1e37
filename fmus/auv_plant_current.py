"""FMU wrapper of the plant variant in an ocean current, with thruster lag and hard limits."""

from __future__ import annotations

from dataclasses import replace

from auv.fmi import Var, nonnegative
from auv.plant_fmu import PLANT_VARIABLES, SATURATION, PlantSlave
from auv.variants import Current, CurrentPlant


class AUVPlantCurrent(PlantSlave):
    """AUV in an earth-frame current, first-order thrusters, hard limits by default."""

    VARIABLES = (
        *PLANT_VARIABLES,
        replace(SATURATION, start=True),
        nonnegative("current_speed", "m/s", "current speed over ground", 0.2),
        Var("current_direction", "parameter", "rad",
            "direction the current flows towards, earth frame", 1.5707963267948966),
        nonnegative("current_variation", "1",
                    "relative amplitude of the sinusoidal variation of the current speed", 0.0),
        nonnegative("current_period", "s", "period of that variation", 100.0),
        nonnegative("tau_thruster", "s",
                    "time constant of the thrusters' first-order response (0: ideal)", 0.2),
    )

    def make_model(self) -> CurrentPlant:
        return CurrentPlant()

    def configure_model(self, model: CurrentPlant) -> None:
        super().configure_model(model)
        model.current = Current(self.current_speed, self.current_direction,
                                self.current_variation, max(self.current_period, 1e-9))
        model.tau_thruster = float(self.tau_thruster)

    def advance(self, h: float) -> None:
        self.model.advance(self.time, *self.commands(), h)
