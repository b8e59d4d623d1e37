"""FMU variables declared once, as data: the :class:`Var` rows of every wrapper in ``fmus/``.

The rows know nothing of an FMI version: :mod:`auv_fmu.fmi2` maps them to pythonfmu
(FMI 2.0), :mod:`auv_fmu.fmi3` to pythonfmu3 (FMI 3.0); ``build.py`` reads them for the
units, the contracts and the interface tables.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Causality = Literal["input", "output", "parameter", "local"]


@dataclass(frozen=True)
class Var:
    """One FMU variable: name, causality, unit (SI symbol, '1' for none), description, start.

    The type follows from the start value (bool -> Boolean, str -> String, else Real: a
    ``Float64`` in FMI 3.0). ``fixed`` parameters can only change before the end of
    initialization.
    """

    name: str
    causality: Causality
    unit: str
    description: str
    start: float | bool | str = 0.0
    fixed: bool = False
    min: float | None = None  # only where the value can never leave the range
    max: float | None = None

    @property
    def type_name(self) -> str:
        """FMI 2.0 type: 'Real', 'Boolean' or 'String'."""
        if isinstance(self.start, bool):
            return "Boolean"
        if isinstance(self.start, str):
            return "String"
        return "Real"

    @property
    def variability(self) -> str:
        """FMI variability: parameters fixed or tunable, Reals continuous, others discrete."""
        if self.causality == "parameter":
            return "fixed" if self.fixed else "tunable"
        return "continuous" if self.type_name == "Real" else "discrete"

    @property
    def initial(self) -> str | None:
        """'exact' for outputs and locals (their start is their value at initialization)."""
        return "exact" if self.causality in ("output", "local") else None

    def described(self) -> str:
        """Description, with the unit appended for Reals (for tools that ignore units)."""
        return f"{self.description} [{self.unit}]" if self.type_name == "Real" else self.description


def nonnegative(name: str, unit: str, description: str, start: float) -> Var:
    """A Real parameter that is physically >= 0 (mass, drag, gain, size): ``min = 0``."""
    return Var(name, "parameter", unit, description, start, min=0.0)


def inputs(*names: str, unit: str, description: str) -> tuple[Var, ...]:
    """Several Real inputs sharing a unit; ``description`` may contain ``{name}``."""
    return tuple(Var(n, "input", unit, description.format(name=n)) for n in names)


#: SI base-unit exponents of every unit symbol the FMUs use (``BaseUnit`` in FMI 2.0 and 3.0).
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "m": {"m": 1},
    "rad": {"rad": 1},
    "m/s": {"m": 1, "s": -1},
    "rad/s": {"rad": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad/s2": {"rad": 1, "s": -2},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "kg/s": {"kg": 1, "s": -1},
    "kg/m": {"kg": 1, "m": -1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m.s": {"kg": 1, "m": 2, "s": -1},
}
