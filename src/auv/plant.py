"""Underactuated AUV plant: kinematics (1) and decoupled surge/heave/yaw dynamics (4)-(6).

State vector ``x = [x, y, z, psi, u, w, r]``: earth-frame position [m] and heading [rad]
(continuous, never wrapped), body-frame surge and heave speed [m/s] and yaw rate [rad/s].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .parameters import VehicleParameters

STATE_NAMES = ("x", "y", "z", "psi", "u", "w", "r")


def kinematics(psi: float, u: float, w: float, r: float) -> NDArray[np.float64]:
    """Earth-frame rates ``eta_dot = J(eta) q`` of eq (1) with sway v = 0.

    Returns ``[x_dot, y_dot, z_dot, psi_dot]`` in [m/s, m/s, m/s, rad/s].
    """
    return np.array([u * np.cos(psi), u * np.sin(psi), w, r])


def damping(q: NDArray[np.float64], p: VehicleParameters) -> NDArray[np.float64]:
    """Linear plus quadratic drag ``D(q) q`` of eqs (4)-(6) [N, N, N m] for ``q = [u, w, r]``."""
    u, w, r = q
    return np.array(
        [
            p.d11 * u + p.d11q * u * abs(u),
            p.d22 * w + p.d22q * w * abs(w),
            p.d33 * r + p.d33q * r * abs(r),
        ]
    )


def inertia(p: VehicleParameters) -> NDArray[np.float64]:
    """Diagonal of the inertia matrix M incl. added mass [kg, kg, kg m^2]."""
    return np.array([p.m11, p.m22, p.m33])


def derivatives(
    state: NDArray[np.float64], tau: NDArray[np.float64], p: VehicleParameters
) -> NDArray[np.float64]:
    """Time derivative of the plant state for body-frame force/torque ``tau`` [N, N, N m].

    ``tau`` is the total generalized force: thrusters plus external disturbance.
    Eqs (1) and (4)-(6): ``M q_dot + D(q) q = tau``.
    """
    q = state[4:7]
    q_dot = (tau - damping(q, p)) / inertia(p)
    return np.concatenate((kinematics(state[3], *q), q_dot))


def rk4_step(
    state: NDArray[np.float64], tau: NDArray[np.float64], p: VehicleParameters, h: float
) -> NDArray[np.float64]:
    """Advance the state by ``h`` [s] with classical Runge-Kutta, ``tau`` held constant."""
    k1 = derivatives(state, tau, p)
    k2 = derivatives(state + 0.5 * h * k1, tau, p)
    k3 = derivatives(state + 0.5 * h * k2, tau, p)
    k4 = derivatives(state + h * k3, tau, p)
    return state + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def kinetic_energy(state: NDArray[np.float64], p: VehicleParameters) -> float:
    """Kinetic energy ``0.5 q^T M q`` [J] of the body-frame motion."""
    q = state[4:7]
    return 0.5 * float(np.dot(inertia(p), q * q))
