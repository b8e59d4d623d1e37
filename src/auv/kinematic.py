"""Kinematic backstepping velocity controller, eq (13), and its neurodynamic form, eq (17).

Interpretation (``docs/paper-notes.md``): the errors are ``e = eta_d - eta`` in the earth
frame, ``e = [e_x, e_y, e_z, e_psi]`` with the heading difference wrapped to (-pi, pi]. With
this sign law (13) as printed is the Zhang-Velinsky-Feng tracking law, whose Lyapunov
function ``V = (e_x^2 + e_y^2 + e_z^2)/2 + 2 (1 - cos(e_psi/2))`` decreases along the closed
loop. Eq (17) feeds the same law with neuron activities ``S`` in place of ``e``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from .angles import wrap_angle
from .parameters import KinematicGains

Floats = Sequence[float]
Vector3 = tuple[float, float, float]
Vector4 = tuple[float, float, float, float]


def mean_heading(psi: float, psi_d: float) -> float:
    """``(psi_d + psi)/2`` taken across the wrapped difference: ``psi + wrap(psi_d - psi)/2``.

    With continuous headings that differ by whole turns, the plain mean would flip the sign
    of cos and sin of the mean heading in eq (13).
    """
    return psi + 0.5 * wrap_angle(psi_d - psi)


def tracking_error(eta: Floats, eta_d: Floats) -> Vector4:
    """Earth-frame tracking error ``e = eta_d - eta`` [m, m, m, rad], heading wrapped."""
    return (eta_d[0] - eta[0], eta_d[1] - eta[1], eta_d[2] - eta[2], wrap_angle(eta_d[3] - eta[3]))


def tracking_error_rate(eta: Floats, q: Floats, eta_d: Floats, q_d: Floats) -> Vector4:
    """Time derivative of :func:`tracking_error` [m/s, m/s, m/s, rad/s].

    The reference moves like the vehicle (eq 1 with ``q_d``): ``x_d_dot = u_d cos(psi_d)``.
    """
    psi, psi_d = eta[3], eta_d[3]
    u, w, r = q
    u_d, w_d, r_d = q_d
    return (
        u_d * math.cos(psi_d) - u * math.cos(psi),
        u_d * math.sin(psi_d) - u * math.sin(psi),
        w_d - w,
        r_d - r,
    )


def velocity_command(
    s: Floats, psi: float, psi_d: float, q_d: Floats, gains: KinematicGains
) -> Vector3:
    """Commanded velocity ``q_c = [u_c, w_c, r_c]`` [m/s, m/s, rad/s], eq (13) / (17).

    ``s`` is the error vector ``e`` (plain backstepping, eq 13) or the neuron activities
    ``V`` (hybrid, eq 17), both ordered ``[x, y, z, psi]``.
    """
    s1, s2, s3, s4 = s
    u_d, w_d, r_d = q_d
    mean = mean_heading(psi, psi_d)
    u_c = u_d + gains.k_v * (s1 * math.cos(psi) + s2 * math.sin(psi))
    r_c = (
        r_d
        + gains.k_psi * math.sin(0.5 * s4)
        + 2.0 * u_d * (s2 * math.cos(mean) - s1 * math.sin(mean))
    )
    w_c = w_d + gains.k_z * s3
    return (u_c, w_c, r_c)


def velocity_command_rate(
    s: Floats,
    s_dot: Floats,
    psi: float,
    psi_d: float,
    q: Floats,
    q_d: Floats,
    gains: KinematicGains,
    q_d_dot: Floats = (0.0, 0.0, 0.0),
) -> Vector3:
    """Analytic time derivative of :func:`velocity_command` [m/s^2, m/s^2, rad/s^2].

    ``s_dot`` is the error rate (eq 13) or the neuron rate of eq (16) (eq 17).
    ``q_d_dot`` are the reference's accelerations: zero for both paper trajectories between
    their corners (the default); a water-relative reference (:mod:`auv.current`) has some.
    """
    s1, s2, s3, s4 = s
    d1, d2, d3, d4 = s_dot
    r = q[2]
    u_d, r_d = q_d[0], q_d[2]
    c, sn = math.cos(psi), math.sin(psi)
    mean = mean_heading(psi, psi_d)
    mean_dot = 0.5 * (r_d + r)
    cm, sm = math.cos(mean), math.sin(mean)
    u_c_dot = gains.k_v * (d1 * c + d2 * sn + (s2 * c - s1 * sn) * r)
    r_c_dot = 0.5 * gains.k_psi * math.cos(0.5 * s4) * d4 + 2.0 * u_d * (
        d2 * cm - d1 * sm - (s2 * sm + s1 * cm) * mean_dot
    )
    w_c_dot = gains.k_z * d3
    a_u, a_w, a_r = q_d_dot
    if a_u or a_w or a_r:  # the reference accelerates (not the paper's references)
        u_c_dot += a_u
        w_c_dot += a_w
        r_c_dot += a_r + 2.0 * a_u * (s2 * cm - s1 * sm)
    return (u_c_dot, w_c_dot, r_c_dot)


def lyapunov(e: Floats) -> float:
    """Lyapunov function of the kinematic loop, ``|e_p|^2/2 + 2 (1 - cos(e_psi/2))``."""
    return 0.5 * float(e[0] ** 2 + e[1] ** 2 + e[2] ** 2) + 2.0 * (1.0 - math.cos(0.5 * e[3]))
