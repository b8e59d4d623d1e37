"""The roles an FMU can play in the paper's system, declared once.

A role names the FMU built for it and which of that FMU's variables (its ``Var`` rows in
``fmus/``) another FMU in the role must have: ``required`` ones, and ``optional`` inputs a
replacement may lack (a scenario then leaves them unconnected, and ``cosim check`` says so).
Causality, type and unit come from the ``Var`` rows, never written here. ``build.py``
writes the roles into ``contracts.json`` beside the FMUs, the file ``cosim check`` reads.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Role:
    """One role: its name, the FMU built for it, the variables any FMU in it must have."""

    name: str
    model: str
    required: tuple[str, ...]
    optional: tuple[str, ...] = ()


def _names(*groups: str) -> tuple[str, ...]:
    return tuple(n for group in groups for n in group.split())


ROLES: tuple[Role, ...] = (
    Role(
        "plant",
        "AUVPlant",
        _names(
            "T1 T2 T3 T4",
            "x y z psi u w r",
            "x0 y0 z0 psi0",
            "m11 m22 m33 d11 d22 d33 d11q d22q d33q",
            "K R Tm thrust_saturation",
        ),
        optional=_names("X_ext Z_ext N_ext h1 h2 h3 h4"),
    ),
    Role(
        "velocity",
        "NeuroVelocityController",
        _names(
            "x y z psi u w r x_d y_d z_d psi_d u_d w_d r_d",
            "u_c w_c r_c u_c_dot w_c_dot r_c_dot",
            "k_v k_psi k_z A B D neurodynamics",
        ),
    ),
    Role(
        "smc",
        "AdaptiveSMC",
        _names("u_c w_c r_c u_c_dot w_c_dot r_c_dot u w r", "tau_X tau_Z tau_N"),
    ),
    Role(
        "allocation",
        "ThrusterAllocation",
        _names("tau_X tau_Z tau_N", "T1 T2 T3 T4", "K R Tm"),
        optional=_names("h1 h2 h3 h4"),
    ),
    Role(
        "control",
        "AUVController",
        _names(
            "x y z psi u w r x_d y_d z_d psi_d u_d w_d r_d",
            "u_c w_c r_c tau_X tau_Z tau_N T1 T2 T3 T4",
        ),
        optional=_names("h1 h2 h3 h4"),
    ),
    Role("health", "ThrusterHealth", _names("h1 h2 h3 h4")),
    Role("reference", "ReferenceTrajectory", _names("x_d y_d z_d psi_d u_d w_d r_d")),
)
