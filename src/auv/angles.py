"""Angles: one wrapping convention for the whole project, (-pi, pi].

Headings stay continuous (never wrapped) in the plant, the references and the results;
differences of headings are wrapped with :func:`wrap_angle` (the controller's convention, so
a heading error of exactly half a turn is +pi), or with :func:`wrap_angles` for arrays.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray


def wrap_angle(angle: float) -> float:
    """Wrap an angle difference [rad] to (-pi, pi]."""
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def wrap_angles(angles: Iterable[float]) -> NDArray[np.float64]:
    """:func:`wrap_angle` of each value, bit for bit (IEEE remainder, then -pi to pi)."""
    return np.fromiter((wrap_angle(float(a)) for a in angles), dtype=np.float64)
