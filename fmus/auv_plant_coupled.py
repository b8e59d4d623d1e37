"""FMU wrapper of the coupled plant variant: sway driven by Coriolis/centripetal terms."""

from __future__ import annotations

from auv.parameters import D22, D22Q, M22
from auv.variants import CoupledPlant, SwayParameters
from auv_fmu.plant import PLANT_VARIABLES, SATURATION, PlantSlave
from auv_fmu.slave import Var, nonnegative


class AUVPlantCoupled(PlantSlave):
    """AUV with unactuated sway, M v_dot + C(v) v + D(v) v = tau (Fossen), AUVPlant contract."""

    VARIABLES = (
        *PLANT_VARIABLES,
        SATURATION,
        Var("v", "output", "m/s", "body-frame sway speed (not in the contract)"),
        nonnegative("m_v", "kg", "sway inertia incl. added mass (Table 1, v row)", M22),
        nonnegative("d_v", "kg/s", "linear sway drag magnitude (Table 1, v row)", D22),
        nonnegative("d_vq", "kg/m", "quadratic sway drag magnitude", D22Q),
    )

    def make_model(self) -> CoupledPlant:
        return CoupledPlant()

    def configure_model(self, model: CoupledPlant) -> None:
        super().configure_model(model)
        model.sway = SwayParameters(self.m_v, self.d_v, self.d_vq)

    def compute_outputs(self) -> None:
        super().compute_outputs()
        self.v = float(self.model.state[5])
