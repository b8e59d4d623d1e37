"""The five blocks of Figure 4 as small stateful objects with one stepping convention.

Each block has ``outputs(...)`` (a function of its inputs and its state) and, if it has
state, ``advance(..., h)``, which moves the state from t_k to t_k + h with the inputs held
over the step. The FMU wrappers in ``fmus/`` and the tests both drive these objects, so the
math exists once. Vectors are sequences of plain floats (numpy arrays work too); outputs
and states are tuples of floats.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from . import allocation, kinematic, neuron, plant, smc
from . import current as currents
from .parameters import KinematicGains, ThrusterParameters, VehicleParameters

Floats = Sequence[float]
Vector = tuple[float, ...]


def clip_unit(values: Floats) -> Vector:
    """Each value clipped to [-1, 1] (NaN stays NaN)."""
    return tuple(
        [v if -1.0 <= v <= 1.0 else 1.0 if v > 1.0 else -1.0 if v < -1.0 else v for v in values]
    )


@dataclass
class Plant:
    """AUV plant, eqs (1), (4)-(11): thruster commands in, pose and velocity out."""

    vehicle: VehicleParameters = field(default_factory=VehicleParameters)
    thrusters: ThrusterParameters = field(default_factory=ThrusterParameters)
    thrust_saturation: bool = False
    state: Vector = (0.0,) * 7

    def reset(self, eta0: Floats, q0: Floats | None = None) -> None:
        """Set the pose ``[x, y, z, psi]`` and velocity ``[u, w, r]`` (default at rest)."""
        q0 = (0.0, 0.0, 0.0) if q0 is None else q0
        self.state = tuple(float(v) for v in (*eta0, *q0))

    def generalized_force(self, t_bar: Floats, tau_ext: Floats) -> Vector:
        """Thruster force (clipped to [-1, 1] when saturating) plus the disturbance [N, N, N m]."""
        if self.thrust_saturation:
            t_bar = clip_unit(t_bar)
        tau = allocation.generalized_force(t_bar, self.thrusters)
        return (tau[0] + tau_ext[0], tau[1] + tau_ext[1], tau[2] + tau_ext[2])

    def outputs(self) -> Vector:
        """``[x, y, z, psi, u, w, r]``: the plant has no direct feedthrough."""
        return self.state

    def advance(self, t_bar: Floats, tau_ext: Floats, h: float) -> None:
        """Integrate over ``h`` [s] with RK4, thrust held (zero-order hold)."""
        tau = self.generalized_force(t_bar, tau_ext)
        self.state = plant.rk4_step(self.state, tau, self.vehicle, h)


@dataclass
class VelocityController:
    """Velocity controller of Section 4.1: eq (13), or eq (17) with the neurons of eq (16)."""

    gains: KinematicGains = field(default_factory=KinematicGains)
    neurodynamics: bool = True
    activity: Vector = (0.0,) * 4
    #: the current compensation (auv.current; None: the paper's law) and its estimate
    current: currents.CurrentGains | None = None
    estimate: currents.Estimate = field(default_factory=currents.Estimate)

    def reset(self) -> None:
        """Neurons at rest (V = 0), no current estimated."""
        self.activity = (0.0,) * 4
        self.estimate = currents.Estimate()

    def reference(
        self, eta: Floats, eta_d: Floats, q_d: Floats
    ) -> tuple[Floats, Floats, tuple[float, float]]:
        """The pose and speeds the law tracks, and the rates of its surge and yaw rate: the
        reference's (rates 0, as eq 13's rate takes them), or with the current compensation
        the water-relative ones (:func:`auv.current.water_reference`)."""
        g = self.current
        if g is None:
            return eta_d, q_d, (0.0, 0.0)
        e = (eta_d[0] - eta[0], eta_d[1] - eta[1])
        rate = currents.estimate_rate(self.estimate, eta, e, g)
        psi_r, u_r, r_r, u_r_dot, r_r_dot = currents.water_reference(
            eta_d[3], q_d[0], q_d[2], self.estimate.v_hat, rate, g
        )
        return (eta_d[0], eta_d[1], eta_d[2], psi_r), (u_r, q_d[1], r_r), (u_r_dot, r_r_dot)

    def outputs(
        self, eta: Floats, q: Floats, eta_d: Floats, q_d: Floats
    ) -> tuple[Vector, Vector, Vector]:
        """``(q_c, q_c_dot, e)``: command [m/s, m/s, rad/s], its rate, and the error (the
        heading's against the water-relative reference with the current compensation)."""
        eta_d, q_d, accel = self.reference(eta, eta_d, q_d)
        e = kinematic.tracking_error(eta, eta_d)
        if self.neurodynamics:
            g = self.gains
            s = self.activity
            s_dot = neuron.shunting_rate(s, e, g.A, g.B, g.D)
        else:
            s = e
            s_dot = kinematic.tracking_error_rate(eta, q, eta_d, q_d)
        q_c = kinematic.velocity_command(s, eta[3], eta_d[3], q_d, self.gains)
        q_c_dot = kinematic.velocity_command_rate(
            s, s_dot, eta[3], eta_d[3], q, q_d, self.gains, (accel[0], 0.0, accel[1])
        )
        return q_c, q_c_dot, e

    def advance(
        self,
        eta: Floats,
        eta_d: Floats,
        h: float,
        q_d: Floats | None = None,
        q: Floats | None = None,
    ) -> None:
        """Move the neurons over ``h`` [s] (exact solution of eq 16 with the error held), and
        the current estimate (Euler, projected) with the current compensation, which needs
        the reference's speeds ``q_d`` and the vehicle's ``q``."""
        if self.current is None:
            tracked = eta_d
        elif q_d is None or q is None:
            raise ValueError("the current compensation advances with q_d and q given")
        else:
            tracked = self.reference(eta, eta_d, q_d)[0]
        if self.neurodynamics:
            g = self.gains
            e = kinematic.tracking_error(eta, tracked)
            self.activity = neuron.shunting_step(self.activity, e, g.A, g.B, g.D, h)
        if self.current is not None and q is not None:
            e_p = (eta_d[0] - eta[0], eta_d[1] - eta[1])
            self.estimate = currents.estimate_step(self.estimate, eta, q, e_p, self.current, h)


@dataclass
class AdaptiveSMC:
    """Sliding-mode controller of Section 4.2: adaptive (eq 28) or switching (eq 25).

    With ``differentiate_command`` it ignores its ``q_c_dot`` input and uses the backward
    difference of ``q_c`` over the last step (the first step uses the input).
    """

    params: smc.SMCParameters = field(default_factory=smc.SMCParameters.default)
    differentiate_command: bool = False
    integral: Vector = (0.0,) * 3
    tau_est: Vector = (0.0,) * 3
    previous_q_c: Vector | None = None
    q_c_rate: Vector | None = None

    def reset(self) -> None:
        """Zero integral and adaptive estimate, no command history."""
        self.integral = (0.0,) * 3
        self.tau_est = (0.0,) * 3
        self.previous_q_c = None
        self.q_c_rate = None

    def _rate(self, q_c_dot: Floats) -> Floats:
        if self.differentiate_command and self.q_c_rate is not None:
            return self.q_c_rate
        return q_c_dot

    def outputs(self, q_c: Floats, q_c_dot: Floats, q: Floats) -> tuple[Vector, Vector]:
        """``(tau, s)``: force/torque [N, N, N m] and the sliding variable."""
        return smc.control_law(
            q_c, self._rate(q_c_dot), q, self.integral, self.tau_est, self.params
        )

    def saturating(self, q_c: Floats, q_c_dot: Floats, q: Floats) -> bool:
        """Whether the present demand allocates to a thruster command beyond [-1, 1]."""
        tau, _ = self.outputs(q_c, q_c_dot, q)
        return max(abs(t) for t in allocation.allocate(tau, self.params.thrusters)) > 1.0

    def advance(self, q_c: Floats, q_c_dot: Floats, q: Floats, h: float) -> None:
        """Integrate the error and the adaptive estimate over ``h`` [s]."""
        frozen = self.params.anti_windup and self.saturating(q_c, q_c_dot, q)
        self.integral, self.tau_est = smc.advance(
            q_c, q, self.integral, self.tau_est, self.params, h, frozen
        )
        if self.differentiate_command:
            if self.previous_q_c is not None:
                self.q_c_rate = tuple([(a - b) / h for a, b in zip(q_c, self.previous_q_c)])
            self.previous_q_c = tuple(float(v) for v in q_c)


@dataclass
class ThrusterAllocation:
    """Allocation of eq (11): ``tau`` in, demanded normalized commands ``T_bar`` out."""

    thrusters: ThrusterParameters = field(default_factory=ThrusterParameters)

    def outputs(self, tau: Floats) -> Vector:
        """``[T1, T2, T3, T4]`` [1], never clipped."""
        return allocation.allocate(tau, self.thrusters)
