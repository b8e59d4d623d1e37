"""The AUVPlant contract as FMU variables, and the base of every plant FMU wrapper.

Any plant FMU built on :class:`PlantSlave` honours the contract of docs/contract.md: inputs
``T1..T4`` and ``X_ext Z_ext N_ext``, outputs ``x y z psi u w r``, the initial pose and the
Table 1 / thruster parameters under the same names. Subclasses add their own variables and
build their model in :meth:`PlantSlave.make_model`; the model has ``reset``, ``outputs``
and a ``state`` array.
"""

from __future__ import annotations

from dataclasses import replace
from operator import attrgetter

import numpy as np

from auv.allocation import HEALTHY, delivered
from auv.components import clip_unit
from auv.parameters import ThrusterParameters, VehicleParameters
from auv.variants import Current, CurrentPlant

from .rows import HEALTH, VEHICLE, health, thruster_parameters, vehicle_parameters
from .slave import ModelSlave, Var, inputs, nonnegative

POSE = ("x0", "y0", "z0", "psi0")
VELOCITY = ("u0", "w0", "r0")
OUTPUTS = ("x", "y", "z", "psi", "u", "w", "r")
thruster_commands = attrgetter("T1", "T2", "T3", "T4")
disturbance = attrgetter("X_ext", "Z_ext", "N_ext")

PLANT_VARIABLES = (
    *inputs(
        "T1", "T2", "T3", "T4", unit="1", description="normalized command of thruster {name}, T/Tm"
    ),
    *HEALTH,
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
    *vehicle_parameters(),
    *thruster_parameters(),
)


class PlantSlave(ModelSlave):
    """Common part of the plant FMUs: contract variables, reset, outputs, FMU state."""

    def make_model(self):
        """A new model object (called once)."""
        raise NotImplementedError

    def configure_model(self, model) -> None:
        """Copy the parameters into ``model``."""
        model.vehicle = self.vehicle()
        model.thrusters = ThrusterParameters(self.K, self.R, self.Tm)
        if hasattr(self, "thrust_saturation"):
            model.thrust_saturation = bool(self.thrust_saturation)

    def advance(self, h: float) -> None:
        self.model.advance(*self.commands(), h)

    def vehicle(self) -> VehicleParameters:
        """Table 1 parameters from the variables."""
        return VehicleParameters(*(getattr(self, n) for n in VEHICLE))

    def configure(self) -> None:
        if not hasattr(self, "model"):
            self.model = self.make_model()
        self.configure_model(self.model)

    def reset_state(self) -> None:
        self.model.reset([getattr(self, n) for n in POSE], [getattr(self, n) for n in VELOCITY])

    def compute_outputs(self) -> None:
        self.put(OUTPUTS, self.model.outputs())

    def commands(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """``(T_bar, tau_ext)`` from the inputs: each command as its thruster delivers it
        (saturated first if the plant saturates, then scaled by its health: a lost
        thruster delivers nothing, whatever it is commanded)."""
        t_bar: tuple[float, ...] = thruster_commands(self)
        h = health(self)
        if h != HEALTHY:
            if getattr(self, "thrust_saturation", False):
                t_bar = clip_unit(t_bar)
            t_bar = delivered(t_bar, h)
        return t_bar, disturbance(self)

    def save_state(self) -> dict:
        return {"state": [float(v) for v in self.model.state]}

    def restore_state(self, state: dict) -> None:
        saved = state["state"]  # the paper's plant keeps a tuple, the variants an array
        numeric = isinstance(self.model.state, np.ndarray)
        self.model.state = np.array(saved) if numeric else tuple(saved)


SATURATION = Var(
    "thrust_saturation",
    "parameter",
    "",
    "clip each thruster command to [-1, 1] before applying it",
    False,
)


#: The realistic plant: +30 % mass and inertia, +50 % drag (linear and quadratic).
REALISTIC_FACTORS = {
    **{n: 1.3 for n in ("m11", "m22", "m33")},
    **{n: 1.5 for n in ("d11", "d22", "d33", "d11q", "d22q", "d33q")},
}
REALISTIC_WHY = "realistic plant: mass x1.3, drag x1.5"


def current_variables(speed: float) -> tuple[Var, ...]:
    """The variables of a plant in a current with first-order thrusters (``speed`` [m/s])."""
    return (
        nonnegative("current_speed", "m/s", "current speed over ground", speed),
        Var(
            "current_direction",
            "parameter",
            "rad",
            "direction the current flows towards, earth frame",
            1.5707963267948966,
        ),
        nonnegative(
            "current_variation",
            "1",
            "relative amplitude of the sinusoidal variation of the current speed",
            0.0,
        ),
        nonnegative("current_period", "s", "period of that variation", 100.0),
        nonnegative(
            "tau_thruster",
            "s",
            "time constant of the thrusters' first-order response (0: ideal)",
            0.2,
        ),
    )


def scaled(variables: tuple[Var, ...], factors: dict[str, float], why: str) -> tuple[Var, ...]:
    """``variables`` with the start values of ``factors`` multiplied, ``why`` in the text."""
    return tuple(
        replace(v, start=float(v.start) * factors[v.name], description=f"{v.description}, {why}")
        if v.name in factors
        else v
        for v in variables
    )


class CurrentSlave(PlantSlave):
    """Plant FMUs on :class:`auv.variants.CurrentPlant`: current, thruster lag, limits."""

    def make_model(self) -> CurrentPlant:
        return CurrentPlant()

    def configure_model(self, model: CurrentPlant) -> None:
        super().configure_model(model)
        model.current = Current(
            self.current_speed,
            self.current_direction,
            self.current_variation,
            max(self.current_period, 1e-9),
        )
        model.tau_thruster = float(self.tau_thruster)

    def advance(self, h: float) -> None:
        self.model.advance(self.time, *self.commands(), h)
