"""FMU wrapper of the AUV plant (eqs 1, 4-11): thin, all math in :mod:`auv`."""

from __future__ import annotations

from auv.components import Plant
from auv_fmu.plant import PLANT_VARIABLES, SATURATION, PlantSlave


class AUVPlant(PlantSlave):
    """Underactuated AUV: decoupled surge/heave/yaw dynamics, four thrusters (Zhu et al. 2014)."""

    VARIABLES = (*PLANT_VARIABLES, SATURATION)

    def make_model(self) -> Plant:
        return Plant()
