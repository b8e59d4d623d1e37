"""Thruster configuration and force allocation, eqs (7)-(11).

Thrusters 1 and 2 are horizontal (surge and, differentially, yaw), 3 and 4 vertical
(heave). ``T_bar = T / Tm`` are the normalized thruster commands; a value outside
[-1, 1] is a demand the thruster cannot deliver.

The products with ``B_bar`` and its pseudo-inverse are written out in plain floats (a numpy
product on 3- and 4-vectors costs more than the arithmetic); :data:`B_BAR` and
:data:`B_BAR_PINV` document them and the tests check the two agree.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .parameters import ThrusterParameters

#: Normalized configuration matrix B_bar of eq (11): tau_bar = B_bar @ T_bar.
B_BAR = np.array([[0.5, 0.5, 0.0, 0.0], [0.0, 0.0, 0.5, 0.5], [0.5, -0.5, 0.0, 0.0]])

#: Minimum-norm right inverse of B_bar (its Moore-Penrose pseudo-inverse, = 2 B_bar^T).
B_BAR_PINV = np.linalg.pinv(B_BAR)


def max_generalized_force(p: ThrusterParameters) -> tuple[float, float, float]:
    """``tau_m = [2 K Tm, 2 K Tm, 2 K R Tm]`` of eqs (8)-(10) [N, N, N m]."""
    return (2.0 * p.K * p.Tm, 2.0 * p.K * p.Tm, 2.0 * p.K * p.R * p.Tm)


def allocate(tau: Sequence[float], p: ThrusterParameters) -> tuple[float, float, float, float]:
    """Normalized thruster commands ``T_bar`` [1] for ``tau = [tau_X, tau_Z, tau_N]``.

    Eq (11) inverted with the pseudo-inverse: ``T_bar = B_bar^+ (tau / tau_m)`` with
    ``B_bar^+ = 2 B_bar^T``. The result is the demanded command and is never clipped.
    """
    m_x, m_z, m_n = max_generalized_force(p)
    x, z, n = tau[0] / m_x, tau[1] / m_z, tau[2] / m_n
    return (x + n, x - n, z, z)


def generalized_force(t_bar: Sequence[float], p: ThrusterParameters) -> tuple[float, float, float]:
    """Force/torque ``tau`` [N, N, N m] produced by normalized commands ``T_bar``, eq (7)."""
    m_x, m_z, m_n = max_generalized_force(p)
    t1, t2, t3, t4 = t_bar
    return (m_x * (0.5 * (t1 + t2)), m_z * (0.5 * (t3 + t4)), m_n * (0.5 * (t1 - t2)))


#: Thruster health: 1 healthy, 0 lost, in between a thruster that delivers that fraction.
HEALTHY = (1.0, 1.0, 1.0, 1.0)
#: A health at or below this is a lost thruster (it is commanded exactly 0).
LOST = 1e-9


def allocate_with_health(
    tau: Sequence[float],
    p: ThrusterParameters,
    health: Sequence[float] = HEALTHY,
    yaw_priority: float = 1.0,
) -> tuple[tuple[float, float, float, float], tuple[float, float, float]]:
    """Normalized commands ``T_bar`` [1] for ``tau`` on thrusters of the given ``health``,
    and the part of ``tau`` they cannot produce, ``tau_unmet`` [N, N, N m].

    Thruster i delivers ``health_i * T_i`` (clipped to [0, 1]). The demand is spread with
    the weighted pseudo-inverse that minimizes ``sum(T_i**2 / health_i)`` under
    ``B_bar diag(health) T_bar = tau / tau_m``, per pair:

    * heave (3, 4): ``T_i = 2 z h_i**2 / (h3**3 + h4**3)``; one lost, the other doubles
      (pitch is not modelled, so nothing else is lost);
    * surge and yaw (1, 2), both alive: the one solution ``T1 = (x + n) / h1``,
      ``T2 = (x - n) / h2``. One lost, surge and yaw share one thruster (thruster 1 gives
      ``(a, a)``, thruster 2 ``(a, -a)`` in normalized surge and yaw) and the problem is
      rank-deficient: ``a`` minimizes ``w (n - n_done)**2 + (1 - w) (x - x_done)**2`` with
      ``w = yaw_priority`` (clipped to [0, 1]). ``w = 1`` (the default) is yaw first: the
      yaw moment is met, the surge that follows from it is all there is; ``w = 0`` is
      surge first. The rest is unmet.

    A lost thruster is commanded exactly 0. All healthy, ``T_bar`` is :func:`allocate`'s,
    bit for bit, and nothing is unmet.
    """
    if tuple(health) == HEALTHY:
        return allocate(tau, p), (0.0, 0.0, 0.0)
    h1, h2, h3, h4 = (min(max(float(h), 0.0), 1.0) for h in health)
    m_x, m_z, m_n = max_generalized_force(p)
    x, z, n = tau[0] / m_x, tau[1] / m_z, tau[2] / m_n
    t1 = t2 = t3 = t4 = 0.0
    if h1 > LOST and h2 > LOST:
        t1, t2 = (x + n) / h1, (x - n) / h2
        x_done, n_done = x, n
    elif h1 > LOST or h2 > LOST:  # one thruster for surge and yaw: the priority decides
        w = min(max(float(yaw_priority), 0.0), 1.0)
        if h1 > LOST:
            a = w * n + (1.0 - w) * x
            t1, x_done, n_done = 2.0 * a / h1, a, a
        else:
            a = (1.0 - w) * x - w * n
            t2, x_done, n_done = 2.0 * a / h2, a, -a
    else:
        x_done = n_done = 0.0
    vertical = (h3 if h3 > LOST else 0.0) ** 3 + (h4 if h4 > LOST else 0.0) ** 3
    if vertical > 0.0:
        t3 = 2.0 * z * h3**2 / vertical if h3 > LOST else 0.0
        t4 = 2.0 * z * h4**2 / vertical if h4 > LOST else 0.0
        z_done = z
    else:
        z_done = 0.0
    unmet = (m_x * (x - x_done), m_z * (z - z_done), m_n * (n - n_done))
    return (t1, t2, t3, t4), unmet


def delivered(
    t_bar: Sequence[float], health: Sequence[float] = HEALTHY
) -> tuple[float, float, float, float]:
    """What thrusters of the given ``health`` deliver of the commands ``t_bar`` [1]: a lost
    one nothing, a degraded one its fraction (health clipped to [0, 1])."""
    if tuple(health) == HEALTHY:
        return (t_bar[0], t_bar[1], t_bar[2], t_bar[3])
    h = [min(max(float(v), 0.0), 1.0) for v in health]
    return (t_bar[0] * h[0], t_bar[1] * h[1], t_bar[2] * h[2], t_bar[3] * h[3])
