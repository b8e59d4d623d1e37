"""The kit's FMI 2.0 face: ``Var`` rows as pythonfmu variables, and pythonfmu's base class.

pythonfmu 0.7 has no units: ``build.py`` adds ``<UnitDefinitions>``, ``unit=``, bounds and
full-precision starts to the model description after the build.
"""

from __future__ import annotations

from typing import Any

from pythonfmu import Boolean, DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu import String as _String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from .variables import Var

VERSION = 2
Base = Fmi2Slave
Experiment = DefaultExperiment
ERROR = Fmi2Status.error
WARNING = Fmi2Status.warning
PARAMETER = Fmi2Causality.parameter
FLOAT = Real
#: pythonfmu 0.7 runs the wrapper script again on every instantiation (slave.py).
RERUNS_SCRIPT = True
#: What ``do_step`` returns: pythonfmu 0.7 reads a bool (False: fmi2Discard).
STEP_OK, STEP_DISCARD = True, False


def variable(var: Var) -> Any:
    """The pythonfmu variable object for ``var``."""
    cls = {"Real": Real, "Boolean": Boolean, "String": _String}[var.type_name]
    kwargs: dict = {
        "causality": Fmi2Causality[var.causality],
        "description": var.described(),
        "variability": Fmi2Variability[var.variability],
    }
    if var.initial:
        kwargs["initial"] = Fmi2Initial[var.initial]
    return cls(var.name, **kwargs)


#: The units of :func:`declare_time` (none).
TIME_UNITS: list[str] = []


def declare_units(slave: Any, units: dict[str, dict[str, int]]) -> None:
    """Nothing: pythonfmu 0.7 cannot declare units (``build.py`` adds them)."""


def declare_time(slave: Any) -> None:
    """Nothing: FMI 2.0 has no independent variable among the model variables."""
