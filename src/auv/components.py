"""The five blocks of Figure 4 as small stateful objects with one stepping convention.

Each block has ``outputs(...)`` (a function of its inputs and its state) and, if it has
state, ``advance(..., h)``, which moves the state from t_k to t_k + h with the inputs held
over the step. The FMU wrappers in ``fmus/`` and the tests both drive these objects, so the
math exists once.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from . import allocation, kinematic, neuron, plant, smc
from .parameters import KinematicGains, ThrusterParameters, VehicleParameters

Vector = NDArray[np.float64]


@dataclass
class Plant:
    """AUV plant, eqs (1), (4)-(11): thruster commands in, pose and velocity out."""

    vehicle: VehicleParameters = field(default_factory=VehicleParameters)
    thrusters: ThrusterParameters = field(default_factory=ThrusterParameters)
    thrust_saturation: bool = False
    state: Vector = field(default_factory=lambda: np.zeros(7))

    def reset(self, eta0: Vector, q0: Vector | None = None) -> None:
        """Set the pose ``[x, y, z, psi]`` and velocity ``[u, w, r]`` (default at rest)."""
        q0 = np.zeros(3) if q0 is None else np.asarray(q0, dtype=float)
        self.state = np.concatenate((np.asarray(eta0, dtype=float), q0))

    def generalized_force(self, t_bar: Vector, tau_ext: Vector) -> Vector:
        """Thruster force (clipped to [-1, 1] when saturating) plus the disturbance [N, N, N m]."""
        t_bar = np.asarray(t_bar, dtype=float)
        if self.thrust_saturation:
            t_bar = np.clip(t_bar, -1.0, 1.0)
        return allocation.generalized_force(t_bar, self.thrusters) + tau_ext

    def outputs(self) -> Vector:
        """``[x, y, z, psi, u, w, r]``: the plant has no direct feedthrough."""
        return self.state.copy()

    def advance(self, t_bar: Vector, tau_ext: Vector, h: float) -> None:
        """Integrate over ``h`` [s] with RK4, thrust held (zero-order hold)."""
        tau = self.generalized_force(t_bar, tau_ext)
        self.state = plant.rk4_step(self.state, tau, self.vehicle, h)


@dataclass
class VelocityController:
    """Velocity controller of Section 4.1: eq (13), or eq (17) with the neurons of eq (16)."""

    gains: KinematicGains = field(default_factory=KinematicGains)
    neurodynamics: bool = True
    activity: Vector = field(default_factory=lambda: np.zeros(4))

    def reset(self) -> None:
        """Neurons at rest (V = 0)."""
        self.activity = np.zeros(4)

    def outputs(
        self, eta: Vector, q: Vector, eta_d: Vector, q_d: Vector
    ) -> tuple[Vector, Vector, Vector]:
        """``(q_c, q_c_dot, e)``: command [m/s, m/s, rad/s], its rate, and the error."""
        e = kinematic.tracking_error(eta, eta_d)
        if self.neurodynamics:
            g = self.gains
            s = self.activity
            s_dot = neuron.shunting_rate(s, e, g.A, g.B, g.D)
        else:
            s = e
            s_dot = kinematic.tracking_error_rate(eta, q, eta_d, q_d)
        q_c = kinematic.velocity_command(s, eta[3], eta_d[3], q_d, self.gains)
        q_c_dot = kinematic.velocity_command_rate(s, s_dot, eta[3], eta_d[3], q, q_d, self.gains)
        return q_c, q_c_dot, e

    def advance(self, eta: Vector, eta_d: Vector, h: float) -> None:
        """Move the neurons over ``h`` [s] (exact solution of eq 16 with the error held)."""
        if self.neurodynamics:
            g = self.gains
            e = kinematic.tracking_error(eta, eta_d)
            self.activity = neuron.shunting_step(self.activity, e, g.A, g.B, g.D, h)


@dataclass
class AdaptiveSMC:
    """Sliding-mode controller of Section 4.2: adaptive (eq 28) or switching (eq 25).

    With ``differentiate_command`` it ignores its ``q_c_dot`` input and uses the backward
    difference of ``q_c`` over the last step (the first step uses the input).
    """

    params: smc.SMCParameters = field(default_factory=smc.SMCParameters.default)
    differentiate_command: bool = False
    integral: Vector = field(default_factory=lambda: np.zeros(3))
    tau_est: Vector = field(default_factory=lambda: np.zeros(3))
    previous_q_c: Vector | None = None
    q_c_rate: Vector | None = None

    def reset(self) -> None:
        """Zero integral and adaptive estimate, no command history."""
        self.integral = np.zeros(3)
        self.tau_est = np.zeros(3)
        self.previous_q_c = None
        self.q_c_rate = None

    def _rate(self, q_c_dot: Vector) -> Vector:
        if self.differentiate_command and self.q_c_rate is not None:
            return self.q_c_rate
        return q_c_dot

    def outputs(self, q_c: Vector, q_c_dot: Vector, q: Vector) -> tuple[Vector, Vector]:
        """``(tau, s)``: force/torque [N, N, N m] and the sliding variable."""
        return smc.control_law(q_c, self._rate(q_c_dot), q, self.integral, self.tau_est,
                               self.params)

    def saturating(self, q_c: Vector, q_c_dot: Vector, q: Vector) -> bool:
        """Whether the present demand allocates to a thruster command beyond [-1, 1]."""
        tau, _ = self.outputs(q_c, q_c_dot, q)
        return bool(np.max(np.abs(allocation.allocate(tau, self.params.thrusters))) > 1.0)

    def advance(self, q_c: Vector, q_c_dot: Vector, q: Vector, h: float) -> None:
        """Integrate the error and the adaptive estimate over ``h`` [s]."""
        frozen = self.params.anti_windup and self.saturating(q_c, q_c_dot, q)
        self.integral, self.tau_est = smc.advance(
            q_c, q, self.integral, self.tau_est, self.params, h, frozen
        )
        if self.differentiate_command:
            if self.previous_q_c is not None:
                self.q_c_rate = (q_c - self.previous_q_c) / h
            self.previous_q_c = np.array(q_c, dtype=float)


@dataclass
class ThrusterAllocation:
    """Allocation of eq (11): ``tau`` in, demanded normalized commands ``T_bar`` out."""

    thrusters: ThrusterParameters = field(default_factory=ThrusterParameters)

    def outputs(self, tau: Vector) -> Vector:
        """``[T1, T2, T3, T4]`` [1], never clipped."""
        return allocation.allocate(tau, self.thrusters)
