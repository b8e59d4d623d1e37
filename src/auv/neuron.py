"""Grossberg shunting neuron, eq (16).

``V_dot = -A V + (B - V) f(e) - (D + V) g(e)`` with ``f(e) = max(e, 0)``,
``g(e) = max(-e, 0)``. The activity V stays in [-D, B] for any input. The equation is used
in normalized units: the error e enters as a number (metres or radians).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def shunting_rate(
    v: NDArray[np.float64], e: NDArray[np.float64], a: float, b: float, d: float
) -> NDArray[np.float64]:
    """Right-hand side of eq (16) for activities ``v`` driven by errors ``e``."""
    f = np.maximum(e, 0.0)
    g = np.maximum(-e, 0.0)
    return -a * v + (b - v) * f - (d + v) * g


def shunting_step(
    v: NDArray[np.float64], e: NDArray[np.float64], a: float, b: float, d: float, h: float
) -> NDArray[np.float64]:
    """Exact solution of eq (16) over ``h`` [s] with ``e`` held constant.

    With e constant eq (16) is linear in V: ``V_dot = -(A + f + g) (V - V_inf)`` with
    ``V_inf = (B f - D g) / (A + f + g)``, so ``V(h)`` lies between V and ``V_inf``; both are in
    [-D, B], hence the bound holds for every step size.
    """
    f = np.maximum(e, 0.0)
    g = np.maximum(-e, 0.0)
    rate = a + f + g
    v_inf = (b * f - d * g) / rate
    return v_inf + (v - v_inf) * np.exp(-rate * h)
