"""Adaptive sliding-mode velocity controller, eqs (18)-(28), one decoupled axis per DOF.

Interpretation (``docs/paper-notes.md``): the plant is first order in the velocity, so the
sliding variable is ``s = e + Lambda * integral(e)`` with ``e = q_c - q`` (eq 18 with its order
reduced by one, so that the control appears in s_dot and the e_ddot of eqs 23-24 never
needs to be computed). The control law is eq (28):

    tau = M_hat (q_c_dot + Lambda e) + D_hat(q) q + tau_est + K_s s,   tau_est_dot = Gamma s.

With ``K_s = 2 M_hat Lambda`` and ``Gamma = M_hat Lambda^2`` the nominal error dynamics are
``(d/dt + Lambda)^3 integral(e) = 0`` (the paper's surface (18) times one more pole), and
``W = s^T M s / 2 + tilde^T Gamma^-1 tilde / 2`` gives ``W_dot = -s^T K_s s``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .parameters import LAMBDA, SMCGains, VehicleParameters
from .plant import damping, inertia


def pole_placement(m_hat: float, lam: float = LAMBDA) -> SMCGains:
    """Gains that put the three nominal closed-loop poles of one axis at ``-lam``."""
    return SMCGains(lam=lam, k_s=2.0 * m_hat * lam, gamma=m_hat * lam**2)


@dataclass(frozen=True)
class SMCParameters:
    """Per-axis gains (arrays of 3, order u, w, r) and the model estimates."""

    lam: NDArray[np.float64]
    k_s: NDArray[np.float64]
    gamma: NDArray[np.float64]
    model: VehicleParameters

    @classmethod
    def default(cls, model: VehicleParameters | None = None) -> SMCParameters:
        """Pole placement at ``-LAMBDA`` on each axis for the given model estimates."""
        model = model or VehicleParameters()
        gains = [pole_placement(m) for m in inertia(model)]
        return cls(
            lam=np.array([g.lam for g in gains]),
            k_s=np.array([g.k_s for g in gains]),
            gamma=np.array([g.gamma for g in gains]),
            model=model,
        )


def sliding_variable(
    e: NDArray[np.float64], integral: NDArray[np.float64], lam: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``s = e + Lambda * integral(e)`` [m/s, m/s, rad/s]."""
    return e + lam * integral


def control_law(
    q_c: NDArray[np.float64], q_c_dot: NDArray[np.float64], q: NDArray[np.float64],
    integral: NDArray[np.float64], tau_est: NDArray[np.float64], p: SMCParameters,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Force/torque ``tau = [tau_X, tau_Z, tau_N]`` [N, N, N m] of eq (28), and ``s``.

    ``tau_eq = M_hat (q_c_dot + Lambda e) + D_hat(q) q`` is the equivalent control (eq 23 for the
    reduced surface; Coriolis and restoring terms vanish in the decoupled model).
    """
    e = q_c - q
    s = sliding_variable(e, integral, p.lam)
    tau_eq = inertia(p.model) * (q_c_dot + p.lam * e) + damping(q, p.model)
    return tau_eq + tau_est + p.k_s * s, s


def advance(
    q_c: NDArray[np.float64], q: NDArray[np.float64], integral: NDArray[np.float64],
    tau_est: NDArray[np.float64], p: SMCParameters, h: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Integrate ``integral(e)`` and the adaptive estimate (eq 27) over ``h`` [s].

    Explicit Euler with the inputs held over the step (the controller is sampled at the
    communication points). Returns the new ``(integral, tau_est)``.
    """
    e = q_c - q
    s = sliding_variable(e, integral, p.lam)
    return integral + h * e, tau_est + h * p.gamma * s
