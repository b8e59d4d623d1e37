"""Parameter values against the FMUs' model descriptions: each name must exist, each value
must have the variable's type."""

from __future__ import annotations

from typing import Any

from fmpy.model_description import ScalarVariable

from .errors import InputError
from .parameters import ParameterValue
from .pool import component_description
from .scenario import Component, Scenario


def coerce_value(var: ScalarVariable, value: Any, where: str) -> ParameterValue:
    """``value`` as the variable's type, or an :class:`InputError` saying ``where``."""
    if var.type == "Real":
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(f"{where} is Real: give a number, not {value!r}")
        return float(value)
    if var.type == "Boolean":
        if not isinstance(value, bool):
            raise InputError(f"{where} is Boolean: give true or false, not {value!r}")
        return value
    if var.type == "String":
        if not isinstance(value, str):
            raise InputError(f"{where} is a String: give text, not {value!r}")
        return value
    if var.type in ("Integer", "Enumeration"):
        if (
            not isinstance(value, int | float)
            or isinstance(value, bool)
            or not float(value).is_integer()
        ):
            raise InputError(f"{where} is an {var.type}: give a whole number, not {value!r}")
        return int(value)
    raise InputError(f"{where} has unsupported type {var.type}")


def typed_parameters(
    component: Component, variables: dict[str, ScalarVariable], warnings: list[str]
) -> list[tuple[ScalarVariable, ParameterValue]]:
    """The component's parameter values as (variable, value of the variable's type).

    A name the FMU lacks, or a value of the wrong type, is an :class:`InputError` naming
    the layer that set it; only the scenario's own values for an FMU swapped in from the
    command line (``--replace``) may name parameters it lacks: those get one warning line.
    """
    values, unknown = [], []
    for pname, value in component.parameters.items():
        var = variables.get(pname)
        layer = component.set_by(pname)
        where = f"parameter {component.name}.{pname} (set by {layer})"
        if var is None or var.causality not in ("parameter", "input"):
            if component.replaced and layer.startswith(("scenario", "controller")):
                unknown.append(pname)
                continue
            raise InputError(f"{where}: {component.fmu.name} has no such parameter")
        values.append((var, coerce_value(var, value, where)))
    if unknown:
        warnings.append(
            f"warning: {component.fmu.name} ({component.name}) has no parameter "
            f"{', '.join(unknown)}: not set"
        )
    return values


def model_variables(component: Component) -> dict[str, ScalarVariable]:
    """The variables of the component's FMU by name (an unreadable FMU is bad input)."""
    return {v.name: v for v in component_description(component).modelVariables}


def check_parameters(sc: Scenario) -> list[str]:
    """Check every parameter value of ``sc`` against its FMU's model description before any
    run; return the warnings. Errors are :class:`InputError`."""
    warnings: list[str] = []
    for comp in sc.components:
        typed_parameters(comp, model_variables(comp), warnings)
    return warnings
