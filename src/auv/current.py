"""Adaptive current compensation in the kinematic law (beyond the paper).

Over ground a sway-free vehicle moves at ``u (cos psi, sin psi) + V_c``: a horizontal
current ``V_c`` adds to its water-relative velocity. To follow a reference that moves over
ground at ``v_d = u_d (cos psi_d, sin psi_d)`` it must move through the water at
``a = v_d - V_c``: speed ``|a|``, heading ``atan2(a)`` (it crabs). Not knowing ``V_c``, the
law tracks the **water-relative reference** built from an estimate ``V_hat``, projected onto
``|V_hat| <= limit``, by one of two estimators:

* ``"observer"`` (the default), from the measured motion: ``dp_hat/dt = u (cos psi, sin psi)
  + V_hat + 2 omega (p - p_hat)``, ``dV_hat/dt = omega^2 (p - p_hat)``;
* ``"tracking"``, from the tracking error ``e_p = p_d - p``: ``dV_hat/dt = -gamma sat(e_p)``
  (``sat`` scales ``e_p`` back to the length ``error_limit``). With the paper's law (13) fed
  the water-relative reference, ``V = |e|^2/2 + 2 (1 - cos(e_psi/2))`` gains the term
  ``-e_p . (V_c - V_hat)``, which the update cancels in ``V + |V_c - V_hat|^2 / (2 gamma)``.

The arguments for both: docs/paper-notes.md, section 10.

The water-relative heading is taken relative to the reference's: ``psi_r = psi_d + delta``
with the crab angle ``delta = atan2(a_n, a_t)`` of ``a`` in the reference's path frame. It
is singular where ``a = 0`` (the current carries the vehicle along the path by itself: any
heading would do) and beyond it, where the current outruns the reference along its path
(the vehicle would have to face about). The law keeps the along-track water speed
``a_t >= min(min_speed, u_d) > 0`` for a moving reference: there ``delta`` stays within
(-pi/2, pi/2), continuous, and its rate finite. With ``V_hat = 0``, and for a reference at
rest, the water-relative reference is the paper's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import allocation, plant
from .parameters import (
    CURRENT_BANDWIDTH,
    CURRENT_ERROR_LIMIT,
    CURRENT_ESTIMATOR,
    CURRENT_GAIN,
    CURRENT_LIMIT,
    CURRENT_MIN_SPEED,
    ThrusterParameters,
    VehicleParameters,
)

Floats = Sequence[float]
Vector2 = tuple[float, float]


ESTIMATORS = ("observer", "tracking")


@dataclass(frozen=True)
class CurrentGains:
    """How the current is estimated and used.

    ``estimator``: ``"observer"`` (from the measured motion, bandwidth ``bandwidth``
    [rad/s]) or ``"tracking"`` (from the tracking error, rate ``gamma`` [1/s^2], the error it
    adapts from at most ``error_limit`` [m]); the estimate's bound ``limit`` [m/s]; the
    floor of the along-track water speed ``min_speed`` [m/s].
    """

    limit: float = CURRENT_LIMIT
    min_speed: float = CURRENT_MIN_SPEED
    estimator: str = CURRENT_ESTIMATOR
    bandwidth: float = CURRENT_BANDWIDTH
    gamma: float = CURRENT_GAIN
    error_limit: float = CURRENT_ERROR_LIMIT

    def __post_init__(self) -> None:
        if self.estimator not in ESTIMATORS:
            raise ValueError(
                f"current estimator {self.estimator!r}: it must be one of {', '.join(ESTIMATORS)}"
            )
        if not self.min_speed > 0.0:
            raise ValueError(f"current_min_speed {self.min_speed!r} must be positive")


@dataclass(frozen=True)
class Estimate:
    """The current estimate ``v_hat`` [m/s] and, for the observer, its position ``p_hat`` [m]
    (None until it has seen the vehicle)."""

    v_hat: Vector2 = (0.0, 0.0)
    p_hat: Vector2 | None = None


def project(v: Floats, limit: float) -> Vector2:
    """``v`` (a 2-vector) scaled back onto the disc ``|v| <= limit``."""
    norm = math.hypot(v[0], v[1])
    if norm <= limit:
        return (v[0], v[1])
    scale = limit / norm
    return (v[0] * scale, v[1] * scale)


def _innovation(est: Estimate, eta: Floats, e: Floats, g: CurrentGains) -> Vector2:
    """What the estimate moves by, per second and per unit gain: the observer's position
    error ``p - p_hat``, or the tracking error ``-e_p`` scaled back to ``error_limit``."""
    if g.estimator == "observer":
        if est.p_hat is None:
            return (0.0, 0.0)
        return (eta[0] - est.p_hat[0], eta[1] - est.p_hat[1])
    norm = math.hypot(e[0], e[1])
    scale = 1.0 if norm <= g.error_limit else g.error_limit / norm
    return (-scale * e[0], -scale * e[1])


def _gain(g: CurrentGains) -> float:
    """The estimate's gain: ``omega^2`` for the observer, ``gamma`` for the tracking law."""
    return g.bandwidth * g.bandwidth if g.estimator == "observer" else g.gamma


def estimate_rate(est: Estimate, eta: Floats, e: Floats, g: CurrentGains) -> Vector2:
    """``dV_hat/dt`` now, its outward part removed on the bound (projection)."""
    k = _gain(g)
    inc = _innovation(est, eta, e, g)
    rate = (k * inc[0], k * inc[1])
    v = est.v_hat
    norm = math.hypot(v[0], v[1])
    outward = v[0] * rate[0] + v[1] * rate[1]
    if norm == 0.0 and g.limit == 0.0:
        return (0.0, 0.0)
    if norm >= g.limit * (1.0 - 1e-12) and norm > 0.0 and outward > 0.0:  # on the bound
        c = outward / (norm * norm)
        return (rate[0] - c * v[0], rate[1] - c * v[1])
    return rate


def estimate_step(
    est: Estimate, eta: Floats, q: Floats, e: Floats, g: CurrentGains, h: float
) -> Estimate:
    """The estimate after ``h`` [s] with the inputs held (Euler, then onto the disc). The
    observer starts at the vehicle's position the first time it sees it."""
    if g.estimator == "observer" and est.p_hat is None:
        est = Estimate(est.v_hat, (float(eta[0]), float(eta[1])))
    k = _gain(g)
    inc = _innovation(est, eta, e, g)
    v_hat = project((est.v_hat[0] + h * k * inc[0], est.v_hat[1] + h * k * inc[1]), g.limit)
    if g.estimator != "observer" or est.p_hat is None:
        return Estimate(v_hat, est.p_hat)
    l1 = 2.0 * g.bandwidth  # critically damped: poles at -omega, -omega
    u, psi = q[0], eta[3]
    p_hat = (
        est.p_hat[0] + h * (u * math.cos(psi) + est.v_hat[0] + l1 * inc[0]),
        est.p_hat[1] + h * (u * math.sin(psi) + est.v_hat[1] + l1 * inc[1]),
    )
    return Estimate(v_hat, p_hat)


def water_reference(
    psi_d: float, u_d: float, r_d: float, v_hat: Floats, v_hat_rate: Floats, g: CurrentGains
) -> tuple[float, float, float, float, float]:
    """``(psi_r, u_r, r_r, u_r_dot, r_r_dot)``: heading [rad], surge speed [m/s] and yaw rate
    [rad/s] that move the vehicle through the water so that it moves over ground like the
    reference in the estimated current, and the rates of the speeds (the reference's speeds
    taken constant, as in eq 13's rate, and the estimate's rate too for the second
    derivatives)."""
    c, s = math.cos(psi_d), math.sin(psi_d)
    vt = v_hat[0] * c + v_hat[1] * s  # the estimate along the path
    vn = -v_hat[0] * s + v_hat[1] * c  # and across it
    rt = v_hat_rate[0] * c + v_hat_rate[1] * s
    rn = -v_hat_rate[0] * s + v_hat_rate[1] * c
    # a = v_d - V_hat in the path frame (t, n), dt/dt = r_d n, dn/dt = -r_d t
    a_t, a_n = u_d - vt, -vn
    a_t_dot = -rt - vn * r_d
    a_n_dot = -rn + vt * r_d
    a_t_ddot = -2.0 * r_d * rn + r_d * r_d * vt
    a_n_ddot = 2.0 * r_d * rt + r_d * r_d * vn
    if u_d <= 0.0:  # a reference at rest: no sway to crab with, the paper's reference
        return psi_d, u_d, r_d, 0.0, 0.0
    floor = min(g.min_speed, u_d)  # never above the reference's own speed, always > 0
    if a_t < floor:  # the floor: no singular crab angle
        a_t, a_t_dot, a_t_ddot = floor, 0.0, 0.0
    speed2 = a_t * a_t + a_n * a_n
    speed = math.sqrt(speed2)
    cross = a_t * a_n_dot - a_n * a_t_dot
    along = a_t * a_t_dot + a_n * a_n_dot
    delta_dot = cross / speed2
    delta_ddot = (a_t * a_n_ddot - a_n * a_t_ddot) / speed2 - 2.0 * cross * along / (
        speed2 * speed2
    )
    return psi_d + math.atan2(a_n, a_t), speed, r_d + delta_dot, along / speed, delta_ddot


def feedforward_demand(
    reference: NDArray[np.float64],
    dt: float,
    current: Floats,
    vehicle: VehicleParameters,
    thrusters: ThrusterParameters,
) -> NDArray[np.float64]:
    """The largest normalized thruster demand ``max_i |T_i|`` at each row of ``reference``
    (samples ``[x_d, y_d, z_d, psi_d, u_d, w_d, r_d]`` every ``dt`` [s]) that moving exactly
    along it in the constant horizontal ``current`` [m/s] needs: the water-relative surge
    ``|a|`` and heading ``atan2(a)`` of ``a = v_d - V_c``, their rates by finite differences,
    the forces of eqs (4)-(6) and the allocation of eq (11); heave is the reference's.
    Infinite where the current outruns the reference along its path (``a`` has no forward
    component: the vehicle would have to face about)."""
    psi_d, u_d, w_d = reference[:, 3], reference[:, 4], reference[:, 5]
    c, s = np.cos(psi_d), np.sin(psi_d)
    ax, ay = u_d * c - current[0], u_d * s - current[1]
    u = np.hypot(ax, ay)
    psi = np.unwrap(np.arctan2(ay, ax))
    r = np.gradient(psi, dt)
    m = plant.inertia(vehicle)
    speeds: Any = (u, w_d, r)  # the plain-float laws work element by element on arrays
    drag = plant.damping(speeds, vehicle)
    tau: Any = (
        m[0] * np.gradient(u, dt) + drag[0],
        m[1] * np.gradient(w_d, dt) + drag[1],
        m[2] * np.gradient(r, dt) + drag[2],
    )
    commands: Any = allocation.allocate(tau, thrusters)
    demand = np.max(np.abs(np.array(commands)), axis=0)
    return np.where(ax * c + ay * s > 0.0, demand, np.inf)
