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

from collections.abc import Sequence
from dataclasses import dataclass, field

from .parameters import (
    RULE_LAMBDA,
    SMC_GAMMA,
    SMC_K_S,
    SMC_LAMBDA,
    SWITCHING_GAIN,
    SMCGains,
    ThrusterParameters,
    VehicleParameters,
)
from .plant import damping, inertia

Floats = Sequence[float]
Vector3 = tuple[float, float, float]


def pole_placement(m_hat: float, lam: float = RULE_LAMBDA) -> SMCGains:
    """Gains that put the three nominal closed-loop poles of one axis at ``-lam`` (the rule
    of the rule-based set)."""
    return SMCGains(lam=lam, k_s=2.0 * m_hat * lam, gamma=m_hat * lam**2)


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else -1.0 if x < 0.0 else 0.0 * x  # sign(0) = 0, sign(nan) = nan


@dataclass(frozen=True)
class SMCParameters:
    """Per-axis gains (3 floats each, order u, w, r), the model estimates, and the variants.

    ``switching_law`` selects the conventional law (25), ``tau_eq + k_sw sgn(s)``, instead of
    the adaptive term (26)-(27); ``surface_integral = False`` drops the integral from the
    surface (s = e); ``anti_windup`` (default) stops integrating ``integral(e)`` and
    ``tau_est`` while the demanded thrust (allocated with ``thrusters``) exceeds 1; without it
    the law is the paper's literal one.
    """

    lam: Floats
    k_s: Floats
    gamma: Floats
    model: VehicleParameters
    k_sw: Floats = field(default_factory=lambda: SWITCHING_GAIN)
    switching_law: bool = False
    surface_integral: bool = True
    anti_windup: bool = True
    thrusters: ThrusterParameters = field(default_factory=ThrusterParameters)

    @classmethod
    def default(cls, model: VehicleParameters | None = None) -> SMCParameters:
        """The shipped gains (:mod:`auv.parameters`) with the given model estimates."""
        return cls(lam=SMC_LAMBDA, k_s=SMC_K_S, gamma=SMC_GAMMA, model=model or VehicleParameters())

    @classmethod
    def rule_based(cls, model: VehicleParameters | None = None) -> SMCParameters:
        """Pole placement at ``-RULE_LAMBDA`` on each axis for the given model estimates."""
        model = model or VehicleParameters()
        gains = [pole_placement(m) for m in inertia(model)]
        return cls(
            lam=tuple(g.lam for g in gains),
            k_s=tuple(g.k_s for g in gains),
            gamma=tuple(g.gamma for g in gains),
            model=model,
        )


def sliding_variable(e: Floats, integral: Floats, p: SMCParameters) -> Vector3:
    """``s = e + Lambda * integral(e)`` [m/s, m/s, rad/s] (``s = e`` without the integral)."""
    if not p.surface_integral:
        return (e[0], e[1], e[2])
    lam = p.lam
    return (e[0] + lam[0] * integral[0], e[1] + lam[1] * integral[1], e[2] + lam[2] * integral[2])


def control_law(
    q_c: Floats, q_c_dot: Floats, q: Floats, integral: Floats, tau_est: Floats, p: SMCParameters
) -> tuple[Vector3, Vector3]:
    """Force/torque ``tau = [tau_X, tau_Z, tau_N]`` [N, N, N m] of eq (28) or (25), and ``s``.

    ``tau_eq = M_hat (q_c_dot + Lambda e) + D_hat(q) q`` is the equivalent control (eq 23 for the
    reduced surface; ``M_hat q_c_dot + D_hat(q) q`` for s = e; Coriolis and restoring terms
    vanish in the decoupled model).
    """
    e = (q_c[0] - q[0], q_c[1] - q[1], q_c[2] - q[2])
    s = sliding_variable(e, integral, p)
    m, d, lam = inertia(p.model), damping(q, p.model), p.lam
    tau = []
    for i in range(3):
        accel = q_c_dot[i] + lam[i] * e[i] if p.surface_integral else q_c_dot[i]
        tau_eq = m[i] * accel + d[i]
        if p.switching_law:
            tau.append(tau_eq + p.k_sw[i] * _sign(s[i]))
        else:
            tau.append(tau_eq + tau_est[i] + p.k_s[i] * s[i])
    return (tau[0], tau[1], tau[2]), s


def advance(
    q_c: Floats,
    q: Floats,
    integral: Floats,
    tau_est: Floats,
    p: SMCParameters,
    h: float,
    frozen: bool = False,
) -> tuple[Vector3, Vector3]:
    """Integrate ``integral(e)`` and the adaptive estimate (eq 27) over ``h`` [s].

    Explicit Euler with the inputs held over the step (the controller is sampled at the
    communication points). ``frozen`` (anti-windup) keeps both. The switching law has no
    adaptive estimate. Returns the new ``(integral, tau_est)``.
    """
    new_integral: Vector3 = (integral[0], integral[1], integral[2])
    new_tau_est: Vector3 = (tau_est[0], tau_est[1], tau_est[2])
    if frozen:
        return new_integral, new_tau_est
    e = (q_c[0] - q[0], q_c[1] - q[1], q_c[2] - q[2])
    s = sliding_variable(e, new_integral, p)
    if p.surface_integral:
        new_integral = (integral[0] + h * e[0], integral[1] + h * e[1], integral[2] + h * e[2])
    if not p.switching_law:
        g = p.gamma
        new_tau_est = (
            tau_est[0] + h * g[0] * s[0],
            tau_est[1] + h * g[1] * s[1],
            tau_est[2] + h * g[2] * s[2],
        )
    return new_integral, new_tau_est
