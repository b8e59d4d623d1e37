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
