"""The interface contracts of the five roles (README), and a checker for any FMU.

A contract lists the variables an FMU in that role must have, with causality and type;
extra variables are welcome. ``python -m cosim check FMU --role ROLE`` applies it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from fmpy import read_model_description

from .errors import InputError


@dataclass(frozen=True)
class Contract:
    """Required variables of one role: name -> (causality, type)."""

    model: str
    variables: dict[str, tuple[str, str]]


def _many(causality: str, names: str, kind: str = "Real") -> dict[str, tuple[str, str]]:
    return {n: (causality, kind) for n in names.split()}


ROLES: dict[str, Contract] = {
    "plant": Contract("AUVPlant", {
        **_many("input", "T1 T2 T3 T4 X_ext Z_ext N_ext"),
        **_many("output", "x y z psi u w r"),
        **_many("parameter", "x0 y0 z0 psi0 m11 m22 m33 d11 d22 d33 d11q d22q d33q K R Tm"),
        "thrust_saturation": ("parameter", "Boolean"),
    }),
    "velocity": Contract("NeuroVelocityController", {
        **_many("input", "x y z psi u w r x_d y_d z_d psi_d u_d w_d r_d"),
        **_many("output", "u_c w_c r_c u_c_dot w_c_dot r_c_dot"),
        **_many("parameter", "k_v k_psi k_z A B D"),
        "neurodynamics": ("parameter", "Boolean"),
    }),
    "smc": Contract("AdaptiveSMC", {
        **_many("input", "u_c w_c r_c u_c_dot w_c_dot r_c_dot u w r"),
        **_many("output", "tau_X tau_Z tau_N"),
    }),
    "allocation": Contract("ThrusterAllocation", {
        **_many("input", "tau_X tau_Z tau_N"),
        **_many("output", "T1 T2 T3 T4"),
        **_many("parameter", "K R Tm"),
    }),
    "reference": Contract("ReferenceTrajectory", {
        **_many("output", "x_d y_d z_d psi_d u_d w_d r_d"),
    }),
}


def problems(fmu: Path, role: str) -> list[str]:
    """Every way ``fmu`` departs from the ``role`` contract (empty: it honours it)."""
    if role not in ROLES:
        raise InputError(f"unknown role {role!r} (roles: {', '.join(ROLES)})")
    fmu = Path(fmu)
    if not fmu.is_file():
        raise InputError(f"FMU {fmu} not found")
    try:
        md = read_model_description(str(fmu), validate=False)
    except Exception as exc:  # fmpy raises plain Exceptions for broken archives
        raise InputError(f"{fmu} is not a readable FMU: {exc}") from None
    found = []
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        found.append("not an FMI 2.0 co-simulation FMU")
    have = {v.name: v for v in md.modelVariables}
    for name, (causality, kind) in ROLES[role].variables.items():
        var = have.get(name)
        if var is None:
            found.append(f"missing {causality} {name} ({kind})")
        elif var.causality != causality:
            found.append(f"{name} is {var.causality}, expected {causality}")
        elif var.type != kind:
            found.append(f"{name} is {var.type}, expected {kind}")
    return found
