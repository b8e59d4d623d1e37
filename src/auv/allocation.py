"""Thruster configuration and force allocation, eqs (7)-(11).

Thrusters 1 and 2 are horizontal (surge and, differentially, yaw), 3 and 4 vertical
(heave). ``T_bar = T / Tm`` are the normalized thruster commands; a value outside
[-1, 1] is a demand the thruster cannot deliver.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .parameters import ThrusterParameters

#: Normalized configuration matrix B_bar of eq (11): tau_bar = B_bar @ T_bar.
B_BAR = np.array(
    [
        [0.5, 0.5, 0.0, 0.0],
        [0.0, 0.0, 0.5, 0.5],
        [0.5, -0.5, 0.0, 0.0],
    ]
)

#: Minimum-norm right inverse of B_bar (its Moore-Penrose pseudo-inverse, = 2 B_bar^T).
B_BAR_PINV = np.linalg.pinv(B_BAR)


def max_generalized_force(p: ThrusterParameters) -> NDArray[np.float64]:
    """``tau_m = [2 K Tm, 2 K Tm, 2 K R Tm]`` of eqs (8)-(10) [N, N, N m]."""
    return np.array([2.0 * p.K * p.Tm, 2.0 * p.K * p.Tm, 2.0 * p.K * p.R * p.Tm])


def allocate(tau: NDArray[np.float64], p: ThrusterParameters) -> NDArray[np.float64]:
    """Normalized thruster commands ``T_bar`` [1] for ``tau = [tau_X, tau_Z, tau_N]``.

    Eq (11) inverted with the pseudo-inverse: ``T_bar = B_bar^+ (tau / tau_m)``. The result is
    the demanded command and is never clipped.
    """
    return B_BAR_PINV @ (np.asarray(tau, dtype=float) / max_generalized_force(p))


def generalized_force(t_bar: NDArray[np.float64], p: ThrusterParameters) -> NDArray[np.float64]:
    """Force/torque ``tau`` [N, N, N m] produced by normalized commands ``T_bar``, eq (7)."""
    return max_generalized_force(p) * (B_BAR @ np.asarray(t_bar, dtype=float))
