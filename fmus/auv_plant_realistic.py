"""FMU wrapper of the realistic plant: the paper's vehicle as real thrusters and water meet it.

Hard thrust limits (on by default), thrusters lagging their command by 0.2 s, 30 % more mass
and inertia and 50 % more drag than Table 1 (and the quadratic drag), and a 0.1 m/s current
(docs/real-thrusters.md).
"""

from __future__ import annotations

from dataclasses import replace

from auv_fmu.plant import (
    PLANT_VARIABLES,
    REALISTIC_FACTORS,
    REALISTIC_WHY,
    SATURATION,
    CurrentSlave,
    current_variables,
    scaled,
)


class AUVPlantRealistic(CurrentSlave):
    """AUV with hard thrust limits, 0.2 s thruster lag, heavier and draggier, in a current."""

    VARIABLES = (
        *scaled(PLANT_VARIABLES, REALISTIC_FACTORS, REALISTIC_WHY),
        replace(SATURATION, start=True),
        *current_variables(0.1),
    )
