"""The kit's FMI 3.0 face: ``Var`` rows as pythonfmu3 variables, and pythonfmu3's base class.

Reals become ``Float64`` with their unit declared natively (``<UnitDefinitions>`` from
:data:`auv_fmu.variables.UNITS`), their bounds, and their start in full (shortest
round-trip) precision: pythonfmu3 0.3.4 writes 16 significant digits, one short of a
double's.
"""

from __future__ import annotations

from typing import Any
from xml.etree.ElementTree import Element

from pythonfmu3 import Boolean, DefaultExperiment, Float64, Fmi3Slave, Fmi3StepResult
from pythonfmu3 import String as _String
from pythonfmu3.enums import Fmi3Causality, Fmi3Initial, Fmi3Status, Fmi3Variability
from pythonfmu3.unit import Unit

from .variables import Var

VERSION = 3
Base = Fmi3Slave
Experiment = DefaultExperiment
ERROR = Fmi3Status.error
WARNING = Fmi3Status.warning
PARAMETER = Fmi3Causality.parameter
FLOAT = Float64
#: pythonfmu3 imports the wrapper script once, by name (``PyImport_ImportModule``).
RERUNS_SCRIPT = False
#: What ``do_step`` returns, made once: pythonfmu3 reads ``status`` and
#: ``terminateSimulation`` off it (a bool lacks both: two failed lookups per step).
STEP_OK = Fmi3StepResult(Fmi3Status.ok)
STEP_DISCARD = Fmi3StepResult(Fmi3Status.discard)


class _Float64(Float64):
    """A ``Float64`` that writes its row's start (pythonfmu3 writes the value it reads at
    build time, 16 digits) in full precision, and its bounds."""

    def __init__(self, row: Var, bounds: dict[str, float], **kwargs: Any) -> None:
        super().__init__(row.name, **kwargs)
        self._row, self._bounds = row, bounds

    def to_xml(self) -> Element:
        node = super().to_xml()
        if node.get("start") is not None:
            node.set("start", repr(float(self._row.start)))
        for key, value in self._bounds.items():
            node.set(key, repr(float(value)))
        return node


def variable(var: Var) -> Any:
    """The pythonfmu3 variable object for ``var``."""
    kwargs: dict = {
        "causality": Fmi3Causality[var.causality],
        "description": var.described(),
        "variability": Fmi3Variability[var.variability],
    }
    if var.initial:
        kwargs["initial"] = Fmi3Initial[var.initial]
    if var.type_name == "Real":
        bounds = {b: getattr(var, b) for b in ("min", "max") if getattr(var, b) is not None}
        return _Float64(var, bounds, unit=var.unit, **kwargs)
    cls = Boolean if var.type_name == "Boolean" else _String
    return cls(var.name, **kwargs)


#: The units of :func:`declare_time`.
TIME_UNITS = ["s"]


def declare_time(slave: Any) -> None:
    """Declare ``time``, the independent variable FMI 3.0 requires (its value is the FMU's
    time), after every ``Var`` row: the rows keep the value references of FMI 2.0."""
    slave.register_variable(
        Float64(
            "time",
            causality=Fmi3Causality.independent,
            variability=Fmi3Variability.continuous,
            description="simulation time [s]",
            unit="s",
        )
    )


def declare_units(slave: Any, units: dict[str, dict[str, int]]) -> None:
    """Declare ``units`` (symbol -> SI base-unit exponents) in the model description."""
    slave.register_units([Unit(name, **exponents) for name, exponents in units.items()])
