"""FMU wrapper of the plant variant in an ocean current, with thruster lag and hard limits."""

from __future__ import annotations

from dataclasses import replace

from auv_fmu.plant import PLANT_VARIABLES, SATURATION, CurrentSlave, current_variables


class AUVPlantCurrent(CurrentSlave):
    """AUV in an earth-frame current, first-order thrusters, hard limits by default."""

    VARIABLES = (*PLANT_VARIABLES, replace(SATURATION, start=True), *current_variables(0.2))
