"""``Var`` rows several FMUs share, written once: the vehicle's Table 1 parameters (the
plant's, and the SMC's model estimates of them, ``*_hat``) and the thrusters' ``K R Tm``."""

from __future__ import annotations

from operator import attrgetter

from auv import parameters as P

from .slave import Var, nonnegative

#: Table 1 of the paper, and the quadratic drag (docs/paper-notes.md): name, unit, meaning,
#: default.
VEHICLE_TABLE: tuple[tuple[str, str, str, float], ...] = (
    ("m11", "kg", "surge inertia incl. added mass (Table 1)", P.M11),
    ("m22", "kg", "heave inertia incl. added mass (Table 1, v row)", P.M22),
    ("m33", "kg.m2", "yaw inertia incl. added inertia (Table 1)", P.M33),
    ("d11", "kg/s", "linear surge drag magnitude (Table 1)", P.D11),
    ("d22", "kg/s", "linear heave drag magnitude (Table 1, v row)", P.D22),
    ("d33", "N.m.s", "linear yaw drag magnitude (Table 1)", P.D33),
    ("d11q", "kg/m", "quadratic surge drag magnitude", P.D11Q),
    ("d22q", "kg/m", "quadratic heave drag magnitude", P.D22Q),
    ("d33q", "kg.m2", "quadratic yaw drag magnitude", P.D33Q),
)
VEHICLE = tuple(row[0] for row in VEHICLE_TABLE)


def vehicle_parameters(estimate: bool = False) -> tuple[Var, ...]:
    """The vehicle's parameters (``m11`` .. ``d33q``), or a controller's model estimates of
    them (``m11_hat`` .. ``d33q_hat``); all physically >= 0."""
    if estimate:
        return tuple(
            nonnegative(f"{n}_hat", unit, f"model estimate of {n}", start)
            for n, unit, _, start in VEHICLE_TABLE
        )
    return tuple(nonnegative(n, unit, text, start) for n, unit, text, start in VEHICLE_TABLE)


def thruster_parameters(purpose: str = "") -> tuple[Var, ...]:
    """``K``, ``R`` and ``Tm`` of eq 7, each >= 0 (``purpose`` is added to the texts)."""
    tail = f" ({purpose})" if purpose else ""
    return (
        nonnegative("K", "1", f"thruster force factor K of eq 7{tail}", P.K_THRUST),
        nonnegative("R", "m", f"yaw moment arm R of the horizontal thrusters, eq 7{tail}", P.R_ARM),
        nonnegative("Tm", "N", f"maximum force of one thruster{tail}", P.T_MAX),
    )


#: Thruster health inputs of the allocation and the plants: 1 healthy, 0 lost, in between
#: the fraction a thruster delivers (auv.allocation).
HEALTH = tuple(
    Var(
        f"h{i}",
        "input",
        "1",
        f"health of thruster {i}: 1 healthy, 0 lost, in between the fraction it delivers",
        1.0,
    )
    for i in range(1, 5)
)
health = attrgetter("h1", "h2", "h3", "h4")
