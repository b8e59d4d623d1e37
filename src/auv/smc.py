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

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .parameters import LAMBDA, SWITCHING_GAIN, SMCGains, ThrusterParameters, VehicleParameters
from .plant import damping, inertia


def pole_placement(m_hat: float, lam: float = LAMBDA) -> SMCGains:
    """Gains that put the three nominal closed-loop poles of one axis at ``-lam``."""
    return SMCGains(lam=lam, k_s=2.0 * m_hat * lam, gamma=m_hat * lam**2)


@dataclass(frozen=True)
class SMCParameters:
    """Per-axis gains (arrays of 3, order u, w, r), the model estimates, and the variants.

    ``switching_law`` selects the conventional law (25), ``tau_eq + k_sw sgn(s)``, instead of
    the adaptive term (26)-(27); ``surface_integral = False`` drops the integral from the
    surface (s = e); ``anti_windup`` stops integrating ``integral(e)`` and ``tau_est`` while
    the demanded thrust (allocated with ``thrusters``) exceeds 1.
    """

    lam: NDArray[np.float64]
    k_s: NDArray[np.float64]
    gamma: NDArray[np.float64]
    model: VehicleParameters
    k_sw: NDArray[np.float64] = field(default_factory=lambda: SWITCHING_GAIN.copy())
    switching_law: bool = False
    surface_integral: bool = True
    anti_windup: bool = False
    thrusters: ThrusterParameters = field(default_factory=ThrusterParameters)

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
    e: NDArray[np.float64], integral: NDArray[np.float64], p: SMCParameters
) -> NDArray[np.float64]:
    """``s = e + Lambda * integral(e)`` [m/s, m/s, rad/s] (``s = e`` without the integral)."""
    return e + p.lam * integral if p.surface_integral else e


def control_law(
    q_c: NDArray[np.float64], q_c_dot: NDArray[np.float64], q: NDArray[np.float64],
    integral: NDArray[np.float64], tau_est: NDArray[np.float64], p: SMCParameters,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Force/torque ``tau = [tau_X, tau_Z, tau_N]`` [N, N, N m] of eq (28) or (25), and ``s``.

    ``tau_eq = M_hat (q_c_dot + Lambda e) + D_hat(q) q`` is the equivalent control (eq 23 for the
    reduced surface; ``M_hat q_c_dot + D_hat(q) q`` for s = e; Coriolis and restoring terms
    vanish in the decoupled model).
    """
    e = q_c - q
    s = sliding_variable(e, integral, p)
    accel = q_c_dot + p.lam * e if p.surface_integral else q_c_dot
    tau_eq = inertia(p.model) * accel + damping(q, p.model)
    if p.switching_law:
        return tau_eq + p.k_sw * np.sign(s), s
    return tau_eq + tau_est + p.k_s * s, s


def advance(
    q_c: NDArray[np.float64], q: NDArray[np.float64], integral: NDArray[np.float64],
    tau_est: NDArray[np.float64], p: SMCParameters, h: float, frozen: bool = False,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Integrate ``integral(e)`` and the adaptive estimate (eq 27) over ``h`` [s].

    Explicit Euler with the inputs held over the step (the controller is sampled at the
    communication points). ``frozen`` (anti-windup) keeps both. The switching law has no
    adaptive estimate. Returns the new ``(integral, tau_est)``.
    """
    if frozen:
        return integral, tau_est
    e = q_c - q
    s = sliding_variable(e, integral, p)
    new_integral = integral + h * e if p.surface_integral else integral
    new_est = tau_est if p.switching_law else tau_est + h * p.gamma * s
    return new_integral, new_est
