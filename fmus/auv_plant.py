"""FMU wrapper of the AUV plant (eqs 1, 4-11): thin, all math in :mod:`auv`."""

from __future__ import annotations

import numpy as np

from auv import parameters as P
from auv.components import Plant
from auv.fmi import ModelSlave, Var, inputs, nonnegative
from auv.parameters import ThrusterParameters, VehicleParameters

POSE = ("x0", "y0", "z0", "psi0")
OUTPUTS = ("x", "y", "z", "psi", "u", "w", "r")


class AUVPlant(ModelSlave):
    """Underactuated AUV: decoupled surge/heave/yaw dynamics, four thrusters (Zhu et al. 2014)."""

    VARIABLES = (
        *inputs("T1", "T2", "T3", "T4", unit="1",
                description="normalized command of thruster {name}, T/Tm"),
        Var("X_ext", "input", "N", "external surge force, body frame"),
        Var("Z_ext", "input", "N", "external heave force, body frame"),
        Var("N_ext", "input", "N.m", "external yaw moment, body frame"),
        Var("x", "output", "m", "earth-frame north position"),
        Var("y", "output", "m", "earth-frame east position"),
        Var("z", "output", "m", "earth-frame depth"),
        Var("psi", "output", "rad", "heading, continuous (never wrapped)"),
        Var("u", "output", "m/s", "body-frame surge speed"),
        Var("w", "output", "m/s", "body-frame heave speed"),
        Var("r", "output", "rad/s", "body-frame yaw rate"),
        Var("x0", "parameter", "m", "initial north position", 0.0, fixed=True),
        Var("y0", "parameter", "m", "initial east position", 0.0, fixed=True),
        Var("z0", "parameter", "m", "initial depth", 0.0, fixed=True),
        Var("psi0", "parameter", "rad", "initial heading", 0.0, fixed=True),
        Var("u0", "parameter", "m/s", "initial surge speed", 0.0, fixed=True),
        Var("w0", "parameter", "m/s", "initial heave speed", 0.0, fixed=True),
        Var("r0", "parameter", "rad/s", "initial yaw rate", 0.0, fixed=True),
        nonnegative("m11", "kg", "surge inertia incl. added mass (Table 1)", P.M11),
        nonnegative("m22", "kg", "heave inertia incl. added mass (Table 1, v row)", P.M22),
        nonnegative("m33", "kg.m2", "yaw inertia incl. added inertia (Table 1)", P.M33),
        nonnegative("d11", "kg/s", "linear surge drag magnitude (Table 1)", P.D11),
        nonnegative("d22", "kg/s", "linear heave drag magnitude (Table 1, v row)", P.D22),
        nonnegative("d33", "N.m.s", "linear yaw drag magnitude (Table 1)", P.D33),
        nonnegative("d11q", "kg/m", "quadratic surge drag magnitude", P.D11Q),
        nonnegative("d22q", "kg/m", "quadratic heave drag magnitude", P.D22Q),
        nonnegative("d33q", "kg.m2", "quadratic yaw drag magnitude", P.D33Q),
        nonnegative("K", "1", "thruster force factor K of eq 7", P.K_THRUST),
        nonnegative("R", "m", "yaw moment arm R of the horizontal thrusters, eq 7",
            P.R_ARM),
        nonnegative("Tm", "N", "maximum force of one thruster", P.T_MAX),
        Var("thrust_saturation", "parameter", "",
            "clip each thruster command to [-1, 1] before applying it", False),
    )

    def configure(self) -> None:
        vehicle = VehicleParameters(self.m11, self.m22, self.m33, self.d11, self.d22,
                                    self.d33, self.d11q, self.d22q, self.d33q)
        thrusters = ThrusterParameters(self.K, self.R, self.Tm)
        if not hasattr(self, "model"):
            self.model = Plant(vehicle, thrusters)
        self.model.vehicle = vehicle
        self.model.thrusters = thrusters
        self.model.thrust_saturation = bool(self.thrust_saturation)

    def reset_state(self) -> None:
        self.model.reset(np.array([getattr(self, n) for n in POSE]),
                         np.array([self.u0, self.w0, self.r0]))

    def compute_outputs(self) -> None:
        for name, value in zip(OUTPUTS, self.model.outputs()):
            setattr(self, name, float(value))

    def advance(self, h: float) -> None:
        self.model.advance(np.array([self.T1, self.T2, self.T3, self.T4]),
                           np.array([self.X_ext, self.Z_ext, self.N_ext]), h)

    def save_state(self) -> dict:
        return {"state": self.model.state.tolist()}

    def restore_state(self, state: dict) -> None:
        self.model.state = np.array(state["state"])
