"""Plant variants that honour the AUVPlant contract but differ from the controller's model.

* :class:`CurrentPlant`: the paper's plant in an ocean current (earth frame, optional slow
  sinusoidal variation of its speed), with first-order thruster dynamics and hard limits.
* :class:`CoupledPlant`: surge, sway, heave and yaw with Fossen's rigid structure
  ``M nu_dot + C(nu) nu + D(nu) nu = tau``: sway is unactuated and driven by the
  Coriolis/centripetal terms, which the controller does not model.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import cast

import numpy as np
from numpy.typing import NDArray

from . import allocation, plant
from .components import clip_unit
from .parameters import D22, D22Q, M22, ThrusterParameters, VehicleParameters

Vector = NDArray[np.float64]


def _rk4(f, state: Vector, h: float) -> Vector:
    return np.array(plant.rk4(f, cast(Sequence[float], state), h), dtype=np.float64)


@dataclass(frozen=True)
class Current:
    """Earth-frame horizontal current: speed [m/s], direction it flows towards [rad], and a
    slow variation ``speed * (1 + amplitude * sin(2 pi t / period))``."""

    speed: float = 0.0
    direction: float = 0.0
    amplitude: float = 0.0
    period: float = 100.0

    def velocity(self, t: float) -> tuple[float, float]:
        """``(V_x, V_y)`` [m/s] at time ``t`` [s]."""
        speed = self.speed * (1.0 + self.amplitude * math.sin(2.0 * math.pi * t / self.period))
        return speed * math.cos(self.direction), speed * math.sin(self.direction)


@dataclass
class CurrentPlant:
    """State ``[x, y, z, psi, u, w, r, F1..F4]``: u, w, r relative to the water; F the
    thrusters' delivered normalized thrust, lagging the command (clipped to [-1, 1] unless
    ``thrust_saturation`` is false) by ``tau_thruster``.

    For an irrotational current the relative-velocity dynamics are those of eqs (4)-(6)
    (Fossen 2011, section 10.3); the current only adds to the earth-frame kinematics.
    Plain floats, like :class:`auv.components.Plant` (on 3- and 11-vectors numpy costs
    more than the arithmetic).
    """

    vehicle: VehicleParameters = field(default_factory=VehicleParameters)
    thrusters: ThrusterParameters = field(default_factory=ThrusterParameters)
    current: Current = field(default_factory=Current)
    tau_thruster: float = 0.2
    thrust_saturation: bool = True
    state: tuple[float, ...] = (0.0,) * 11

    def reset(self, eta0, q0=None) -> None:
        """Pose, relative velocity (default at rest), thrusters idle."""
        q0 = (0.0, 0.0, 0.0) if q0 is None else q0
        self.state = tuple(float(v) for v in (*eta0, *q0, 0.0, 0.0, 0.0, 0.0))

    def outputs(self) -> tuple[float, ...]:
        """``[x, y, z, psi, u, w, r]``."""
        return self.state[:7]

    def advance(self, t: float, t_bar, tau_ext, h: float) -> None:
        """Integrate from ``t`` over ``h`` with the command held (RK4, current frozen)."""
        command = clip_unit(t_bar) if self.thrust_saturation else tuple(map(float, t_bar))
        vx, vy = self.current.velocity(t + 0.5 * h)
        ext = tuple(map(float, tau_ext))
        if self.tau_thruster < 0.5 * h:  # faster than the step: ideal, still limited
            tau = _force(command, ext, self.thrusters)
            new = plant.rk4_step(self.state[:7], tau, self.vehicle, h)
            self.state = (new[0] + vx * h, new[1] + vy * h, *new[2:], *command)
            return
        args = (command, 1.0 / self.tau_thruster, (vx, vy), ext, self.thrusters, self.vehicle)
        self.state = plant.rk4(lambda s: _lagged_rates(s, *args), self.state, h)


def _force(thrust, ext, thrusters: ThrusterParameters) -> tuple[float, float, float]:
    tau = allocation.generalized_force(thrust, thrusters)
    return (tau[0] + ext[0], tau[1] + ext[1], tau[2] + ext[2])


def _lagged_rates(
    s, command, rate: float, current, ext, thrusters: ThrusterParameters, vehicle: VehicleParameters
) -> tuple[float, ...]:
    """Rates of the state ``[x..r, F1..F4]``: eqs (1), (4)-(6) with the delivered thrust F,
    the current added to the kinematics, F following the command at ``rate`` [1/s]."""
    d = plant.derivatives(s[:7], _force(s[7:11], ext, thrusters), vehicle)
    return (
        d[0] + current[0],
        d[1] + current[1],
        *d[2:],
        *[(c - f) * rate for c, f in zip(command, s[7:11])],
    )


@dataclass(frozen=True)
class SwayParameters:
    """Sway inertia and drag of the coupled model (Table 1's v row: 133 kg, 12 kg/s)."""

    m_v: float = M22
    d_v: float = D22
    d_vq: float = D22Q


@dataclass
class CoupledPlant:
    """State ``[x, y, z, psi, u, v, w, r]``, Fossen's 4-DOF horizontal-plus-heave model.

    ``M = diag(m11, m_v, m22, m33)``; for a diagonal M, ``C(nu) nu = [-m_v v r, m11 u r, 0,
    (m_v - m11) u v]`` (skew-symmetric C: it does no work); ``D(nu)`` linear plus quadratic.
    """

    vehicle: VehicleParameters = field(default_factory=VehicleParameters)
    sway: SwayParameters = field(default_factory=SwayParameters)
    thrusters: ThrusterParameters = field(default_factory=ThrusterParameters)
    thrust_saturation: bool = False
    state: Vector = field(default_factory=lambda: np.zeros(8))

    def reset(self, eta0: Vector, q0: Vector | None = None) -> None:
        """Pose and ``[u, w, r]`` (default at rest); no sway."""
        u, w, r = (0.0, 0.0, 0.0) if q0 is None else q0
        self.state = np.array([*np.asarray(eta0, dtype=float), u, 0.0, w, r])

    def outputs(self) -> Vector:
        """``[x, y, z, psi, u, w, r]`` (sway is ``state[5]``)."""
        s = self.state
        return np.array([s[0], s[1], s[2], s[3], s[4], s[6], s[7]])

    def derivatives(self, s: Vector, tau: Vector) -> Vector:
        """Rates of ``[x, y, z, psi, u, v, w, r]`` for ``tau = [X, Z, N]``."""
        p, sw = self.vehicle, self.sway
        _, _, _, psi, u, v, w, r = s
        c, sn = math.cos(psi), math.sin(psi)
        u_dot = (tau[0] + sw.m_v * v * r - p.d11 * u - p.d11q * u * abs(u)) / p.m11
        v_dot = (-p.m11 * u * r - sw.d_v * v - sw.d_vq * v * abs(v)) / sw.m_v
        w_dot = (tau[1] - p.d22 * w - p.d22q * w * abs(w)) / p.m22
        r_dot = (tau[2] - (sw.m_v - p.m11) * u * v - p.d33 * r - p.d33q * r * abs(r)) / p.m33
        return np.array([u * c - v * sn, u * sn + v * c, w, r, u_dot, v_dot, w_dot, r_dot])

    def advance(self, t_bar: Vector, tau_ext: Vector, h: float) -> None:
        """Integrate over ``h`` with RK4, thrust held."""
        t_bar = np.asarray(t_bar, dtype=float)
        if self.thrust_saturation:
            t_bar = np.clip(t_bar, -1.0, 1.0)
        force = allocation.generalized_force(cast(Sequence[float], t_bar), self.thrusters)
        tau = np.asarray(force, dtype=np.float64) + tau_ext
        self.state = _rk4(lambda s: self.derivatives(s, tau), self.state, h)

    def kinetic_energy(self) -> float:
        """``0.5 nu^T M nu`` [J]."""
        p, sw = self.vehicle, self.sway
        _, _, _, _, u, v, w, r = self.state
        return 0.5 * (p.m11 * u * u + sw.m_v * v * v + p.m22 * w * w + p.m33 * r * r)
