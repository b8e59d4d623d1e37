"""Grossberg shunting neuron, eq (16).

``V_dot = -A V + (B - V) f(e) - (D + V) g(e)`` with ``f(e) = max(e, 0)``,
``g(e) = max(-e, 0)``. The activity V stays in [-D, B] for any input. The equation is used
in normalized units: the error e enters as a number (metres or radians).

Vectors are sequences of plain floats (one neuron per element); results are tuples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence


def shunting_rate(
    v: Sequence[float], e: Sequence[float], a: float, b: float, d: float
) -> tuple[float, ...]:
    """Right-hand side of eq (16) for activities ``v`` driven by errors ``e``."""
    # f = max(e, 0), g = max(-e, 0), NaN passing through as numpy.maximum would pass it
    return tuple(
        [
            -a * vi + (b - vi) * (0.0 if ei < 0.0 else ei) - (d + vi) * (0.0 if ei > 0.0 else -ei)
            for vi, ei in zip(v, e)
        ]
    )


def shunting_step(
    v: Sequence[float], e: Sequence[float], a: float, b: float, d: float, h: float
) -> tuple[float, ...]:
    """Exact solution of eq (16) over ``h`` [s] with ``e`` held constant.

    With e constant eq (16) is linear in V: ``V_dot = -(A + f + g) (V - V_inf)`` with
    ``V_inf = (B f - D g) / (A + f + g)``, so ``V(h)`` lies between V and ``V_inf``; both are in
    [-D, B], hence the bound holds for every step size.
    """
    out = []
    for vi, ei in zip(v, e):
        f = 0.0 if ei < 0.0 else ei  # f(e) = max(e, 0), NaN passing through
        g = 0.0 if ei > 0.0 else -ei  # g(e) = max(-e, 0)
        rate = a + f + g
        v_inf = (b * f - d * g) / rate
        out.append(v_inf + (vi - v_inf) * math.exp(-rate * h))
    return tuple(out)
