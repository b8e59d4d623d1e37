"""How a component is run: its FMI interface, and for Model Exchange how it is integrated.

A scenario component may say ``interface = "model-exchange"`` (or ``"co-simulation"``);
without it the master takes co-simulation when the FMU offers it, else Model Exchange. A
Model Exchange component is integrated by the master between communication points, with
``solver = { method = "cvode", relative_tolerance = 1e-5 }`` (the default, as FMPy's
``simulate_fmu``) or a fixed-step method, ``{ method = "rk4", step = 0.001 }``
(``"euler"`` too; ``step`` divides the macro step and defaults to it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from cosim.base.errors import InputError
from cosim.config.fields import is_number

CO_SIMULATION, MODEL_EXCHANGE = "co-simulation", "model-exchange"
INTERFACES = (CO_SIMULATION, MODEL_EXCHANGE)
METHODS = ("cvode", "euler", "rk4")
#: FMPy's default relative tolerance of CVode (``fmpy.simulation.simulateME``).
RELATIVE_TOLERANCE = 1e-5
_KEYS = {"cvode": {"method", "relative_tolerance"}, "euler": {"method", "step"}}
_KEYS["rk4"] = _KEYS["euler"]


@dataclass(frozen=True)
class Solver:
    """The integration of a Model Exchange component: CVode (BDF, variable step, with
    root finding) at ``relative_tolerance``, or a fixed-step explicit method of ``step``
    seconds (None: the macro step)."""

    method: str = "cvode"
    relative_tolerance: float = RELATIVE_TOLERANCE
    step: float | None = None

    def describe(self) -> dict[str, Any]:
        """The settings, for the sidecar and the fingerprint."""
        if self.method == "cvode":
            return {"method": "cvode", "relative_tolerance": self.relative_tolerance}
        return {"method": self.method, "step": self.step}

    def substeps(self, h: float, where: str) -> int:
        """How many fixed steps make the macro step ``h`` (``step`` must divide it)."""
        if self.step is None:
            return 1
        n = round(h / self.step)
        if n < 1 or not math.isclose(n * self.step, h, rel_tol=1e-9):
            raise InputError(
                f"{where}: solver step {self.step!r} does not divide the step_size {h!r}"
            )
        return n


def interface(value: Any, where: str) -> str:
    """A component's ``interface`` key."""
    if value not in INTERFACES:
        raise InputError(f"{where} must be one of {', '.join(map(repr, INTERFACES))}")
    return str(value)


def solver(value: Any, where: str) -> Solver:
    """A component's ``solver`` table, checked."""
    if not isinstance(value, dict):
        raise InputError(f'{where} must be a table, e.g. {{ method = "cvode" }}')
    method = value.get("method", "cvode")
    if method not in METHODS:
        raise InputError(f"{where}.method must be one of {', '.join(map(repr, METHODS))}")
    unknown = sorted(set(value) - _KEYS[method])
    if unknown:
        raise InputError(
            f"{where}: unknown key {unknown[0]!r} for method {method!r} "
            f"(known: {', '.join(sorted(_KEYS[method]))})"
        )
    if method == "cvode":
        tol = value.get("relative_tolerance", RELATIVE_TOLERANCE)
        if not is_number(tol) or not 0 < tol < 1:
            raise InputError(f"{where}.relative_tolerance must be a number in (0, 1)")
        return Solver("cvode", float(tol))
    step = value.get("step")
    if step is not None and (not is_number(step) or not 0 < step < math.inf):
        raise InputError(f"{where}.step must be a positive number of seconds")
    return Solver(method, RELATIVE_TOLERANCE, None if step is None else float(step))
