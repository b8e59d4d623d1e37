"""Underactuated AUV plant: kinematics (1) and decoupled surge/heave/yaw dynamics (4)-(6).

State vector ``x = [x, y, z, psi, u, w, r]``: earth-frame position [m] and heading [rad]
(continuous, never wrapped), body-frame surge and heave speed [m/s] and yaw rate [rad/s].
Vectors are sequences of plain floats; results are tuples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from .parameters import VehicleParameters


def kinematics(psi: float, u: float, w: float, r: float) -> tuple[float, float, float, float]:
    """Earth-frame rates ``eta_dot = J(eta) q`` of eq (1) with sway v = 0.

    Returns ``[x_dot, y_dot, z_dot, psi_dot]`` in [m/s, m/s, m/s, rad/s].
    """
    return (u * math.cos(psi), u * math.sin(psi), w, r)


def damping(q: Sequence[float], p: VehicleParameters) -> tuple[float, float, float]:
    """Linear plus quadratic drag ``D(q) q`` of eqs (4)-(6) [N, N, N m] for ``q = [u, w, r]``."""
    u, w, r = q
    return (
        p.d11 * u + p.d11q * u * abs(u),
        p.d22 * w + p.d22q * w * abs(w),
        p.d33 * r + p.d33q * r * abs(r),
    )


def inertia(p: VehicleParameters) -> tuple[float, float, float]:
    """Diagonal of the inertia matrix M incl. added mass [kg, kg, kg m^2]."""
    return (p.m11, p.m22, p.m33)


def derivatives(
    state: Sequence[float], tau: Sequence[float], p: VehicleParameters
) -> tuple[float, ...]:
    """Time derivative of the plant state for body-frame force/torque ``tau`` [N, N, N m].

    ``tau`` is the total generalized force: thrusters plus external disturbance.
    Eqs (1) and (4)-(6): ``M q_dot + D(q) q = tau``.
    """
    return _rates(state[3], state[4], state[5], state[6], tau, p)


def _rates(
    psi: float, u: float, w: float, r: float, tau: Sequence[float], p: VehicleParameters
) -> tuple[float, ...]:
    # the rates depend on heading and velocity only, not on the position
    d_u, d_w, d_r = damping((u, w, r), p)
    return (
        u * math.cos(psi),
        u * math.sin(psi),
        w,
        r,
        (tau[0] - d_u) / p.m11,
        (tau[1] - d_w) / p.m22,
        (tau[2] - d_r) / p.m33,
    )


def rk4(f, state: Sequence[float], h: float) -> tuple[float, ...]:
    """One classical Runge-Kutta step of ``x_dot = f(x)`` over ``h`` [s]."""
    half = 0.5 * h
    k1 = f(state)
    k2 = f([s + half * k for s, k in zip(state, k1)])
    k3 = f([s + half * k for s, k in zip(state, k2)])
    k4 = f([s + h * k for s, k in zip(state, k3)])
    return _combine(state, k1, k2, k3, k4, h)


def _combine(state, k1, k2, k3, k4, h: float) -> tuple[float, ...]:
    sixth = h / 6.0
    return tuple(
        [s + sixth * (a + 2.0 * b + 2.0 * c + d) for s, a, b, c, d in zip(state, k1, k2, k3, k4)]
    )


def rk4_step(
    state: Sequence[float], tau: Sequence[float], p: VehicleParameters, h: float
) -> tuple[float, ...]:
    """Advance the state by ``h`` [s] with classical Runge-Kutta, ``tau`` held constant.

    :func:`rk4` on :func:`derivatives`, with the stages formed only for the heading and the
    velocities (the rates do not depend on the position): the same numbers, fewer steps.
    """
    _, _, _, psi, u, w, r = state
    half = 0.5 * h
    k1 = _rates(psi, u, w, r, tau, p)
    k2 = _rates(psi + half * k1[3], u + half * k1[4], w + half * k1[5], r + half * k1[6], tau, p)
    k3 = _rates(psi + half * k2[3], u + half * k2[4], w + half * k2[5], r + half * k2[6], tau, p)
    k4 = _rates(psi + h * k3[3], u + h * k3[4], w + h * k3[5], r + h * k3[6], tau, p)
    return _combine(state, k1, k2, k3, k4, h)


def kinetic_energy(state: Sequence[float], p: VehicleParameters) -> float:
    """Kinetic energy ``0.5 q^T M q`` [J] of the body-frame motion."""
    u, w, r = state[4], state[5], state[6]
    return 0.5 * (p.m11 * u * u + p.m22 * w * w + p.m33 * r * r)
