"""A scenario against its FMUs' model descriptions, before any run: each parameter must exist
with the value's type, each connection must join a Real output to a Real input, each
recorded column must be an output of a recorded type (any but String and Binary)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from fmpy.model_description import ScalarVariable

from cosim.base import memory
from cosim.base.errors import InputError
from cosim.config.events import CONNECTION, Event
from cosim.config.fields import is_number
from cosim.config.inputs import InputTable
from cosim.config.names import renamed
from cosim.config.parameters import ParameterValue
from cosim.config.scenario import MAX_STEPS, Component, Connection, Scenario
from cosim.fmi.pool import component_description
from cosim.fmi.versions import (
    FLOAT32_MAX,
    enumeration_items,
    integer_range,
    is_real,
    kind,
    recordable,
)
from cosim.run.input_feed import signals


def coerce_value(var: ScalarVariable, value: Any, where: str) -> ParameterValue:
    """``value`` as the variable's type, or an :class:`InputError` saying ``where``."""
    type_ = kind(var)
    if type_ in ("Real", "Float32"):
        if not is_number(value):
            raise InputError(f"{where} is {var.type}: give a number, not {value!r}")
        if type_ == "Float32" and not abs(float(value)) <= FLOAT32_MAX:
            raise InputError(f"{where} is a Float32: {value!r} is beyond ±{FLOAT32_MAX:g}")
        return float(value)
    if type_ == "Boolean":
        if not isinstance(value, bool):
            raise InputError(f"{where} is Boolean: give true or false, not {value!r}")
        return value
    if type_ == "String":
        if not isinstance(value, str):
            raise InputError(f"{where} is a String: give text, not {value!r}")
        return value
    if type_ in ("Integer", "Enumeration"):
        if (
            not isinstance(value, int | float)
            or isinstance(value, bool)
            or not float(value).is_integer()
        ):
            raise InputError(f"{where} is an {var.type}: give a whole number, not {value!r}")
        low, high = integer_range(var)
        if not low <= int(value) <= high:
            raise InputError(f"{where} is an {var.type}: give {low} to {high}, not {value!r}")
        items = enumeration_items(var)
        if items and int(value) not in items:
            raise InputError(
                f"{where} is an Enumeration: give one of {', '.join(map(str, sorted(items)))} "
                f"({', '.join(f'{v} = {n}' for v, n in sorted(items.items()))}), not {value!r}"
            )
        return int(value)
    raise InputError(f"{where} has unsupported type {var.type}")


def article(word: str) -> str:
    """``word`` with its indefinite article (``an output``, ``a parameter``)."""
    return f"{'an' if word[:1].lower() in 'aeiou' else 'a'} {word}"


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
    md = renamed(
        component_description(component),
        component.names,
        f"component {component.name} (FMU {component.fmu})",
    )
    return {v.name: v for v in md.modelVariables}


def connection_error(
    conn: Connection,
    source: Component,
    target: Component,
    out: ScalarVariable | None,
    inp: ScalarVariable | None,
) -> str | None:
    """Why ``conn`` cannot join ``out`` (of ``source``) to ``inp`` (of ``target``), or None."""
    if out is None or out.causality != "output" or not is_real(out):
        return (
            f"connection {conn}: {conn.source} ({source.fmu.name}) has no Real output "
            f"{conn.source_var!r}{_map_hint(source, out)}"
        )
    if inp is None or inp.causality != "input" or not is_real(inp):
        return (
            f"connection {conn}: {conn.target} ({target.fmu.name}) has no Real input "
            f"{conn.target_var!r}{_map_hint(target, inp)}"
        )
    return None


def _map_hint(component: Component, found: ScalarVariable | None) -> str:
    """For a name an FMU swapped in lacks: the way to give it under another name."""
    if found is not None or not component.replaced or component.names:
        return ""
    key = component.role or component.name
    return f" (if it has it under another name: --names {key}=FILE, docs/own-plant.md)"


def record_error(
    item: str, component: Component, variables: dict[str, ScalarVariable]
) -> str | None:
    """Why the record entry ``item`` (``component.output`` or ``component.*``) names no
    recorded output of ``component``, or None."""
    var = item.partition(".")[2]
    found = variables.get(var)
    if var == "*" or (found is not None and found.causality == "output" and recordable(found)):
        return None
    if found is not None and found.causality == "output":
        return (
            f"record entry {item!r}: {component.name}.{var} is a {found.type} output; "
            "String and Binary outputs are not recorded"
        )
    return f"record entry {item!r}: {component.name} ({component.fmu.name}) has no output {var!r}"


def check_parameters(sc: Scenario) -> list[str]:
    """Check ``sc`` against its FMUs' model descriptions before any run: every parameter
    value, connection and record entry; return the warnings. Errors are
    :class:`InputError`."""
    warnings: list[str] = []
    variables = {c.name: model_variables(c) for c in sc.components}
    for comp in sc.components:
        typed_parameters(comp, variables[comp.name], warnings)
    by_name = {c.name: c for c in sc.components}
    for conn in sc.connections:
        problem = connection_error(
            conn,
            by_name[conn.source],
            by_name[conn.target],
            variables[conn.source].get(conn.source_var),
            variables[conn.target].get(conn.target_var),
        )
        if problem:
            raise InputError(problem)
    for item in sc.record:
        name = item.partition(".")[0]
        problem = record_error(item, by_name[name], variables[name])
        if problem:
            raise InputError(problem)
    check_events(sc, variables)
    for table, fed, chosen in input_columns(sc, variables):  # and each value's type
        signals(table, chosen, component_description(by_name[fed]).fmiVersion)
    return warnings


def input_columns(
    sc: Scenario, variables: Mapping[str, Mapping[str, ScalarVariable]]
) -> list[tuple[InputTable, str, list[ScalarVariable]]]:
    """Check ``sc.inputs`` against the FMUs (``variables``: each component's by name);
    return (table, component, the inputs it drives there) for each component a table
    feeds. Each column must be an input of one of the table's components (not a
    parameter: FMPy's ``Input`` would set a tunable one too), of a type a table sets (not
    String or Binary: ``Input`` has no setter for them), fed by no connection, no event and
    no other table."""
    fed = {(c.target, c.target_var) for c in sc.connections}
    evented = {e.acted_on for e in sc.events}
    tabled: dict[tuple[str, str], str] = {}
    found: list[tuple[InputTable, str, list[ScalarVariable]]] = []
    for table in sc.inputs:
        where = f"input table {table.source}"
        fed_here: dict[str, list[ScalarVariable]] = {comp: [] for comp in table.to}
        for name in table.columns:
            takers = [comp for comp in table.to if name in variables[comp]]
            if not takers:
                raise InputError(
                    f"{where}: column {name!r} is no variable of {', '.join(table.to)}"
                )
            for comp in takers:
                var = variables[comp][name]
                what = f"{where}: column {name!r}: {comp}.{name}"
                if var.causality != "input":
                    raise InputError(
                        f"{what} is {article(var.causality)}, not an input; tables drive "
                        "inputs (set parameters with --set or an event)"
                    )
                if var.type in ("String", "Binary"):
                    raise InputError(
                        f"{what} is a {var.type} input; tables set numbers and Booleans "
                        "(FMPy's Input has no String or Binary setter)"
                    )
                if (comp, name) in fed:
                    raise InputError(f"{what} is fed by a connection; a table drives free inputs")
                if (comp, name) in evented:
                    raise InputError(f"{what} is the target of an event; a table drives it")
                if (comp, name) in tabled:
                    raise InputError(f"{what} is driven by {tabled[comp, name]} too")
                tabled[comp, name] = where
                fed_here[comp].append(var)
        found += [(table, comp, chosen) for comp, chosen in fed_here.items() if chosen]
    return found


def check_events(
    sc: Scenario, variables: Mapping[str, Mapping[str, ScalarVariable]]
) -> dict[str, tuple[int, int | None, int]]:
    """Check ``sc.events`` against its grid, wiring and FMUs (``variables``: each
    component's variables by name); return each event's step of ``at``, of ``until`` and
    its delay in steps."""
    t0, h, n = sc.start_time, sc.step_size, sc.n_steps
    connections = {(c.source, c.source_var, c.target, c.target_var): c for c in sc.connections}
    fed = {(c.target, c.target_var) for c in sc.connections}
    steps: dict[str, tuple[int, int | None, int]] = {}
    windows: dict[tuple[str, str], list[tuple[int, float, str]]] = {}
    lines = 0  # the values the delay lines hold
    for e in sc.events:
        where = f"event {e.name!r}"
        k_at = _grid_step(e.at, t0, h, f"{where}: at")
        if not 0 <= k_at < n:
            raise InputError(
                f"{where}: at = {e.at!r} is outside the run (from {t0!r} to before "
                f"{sc.stop_time!r}: an event needs a step after it)"
            )
        k_until = None
        if e.until is not None:
            k_until = _grid_step(e.until, t0, h, f"{where}: until")
            if k_until > n:
                raise InputError(f"{where}: until = {e.until!r} is after the run's end")
        delay = 0
        if e.action == "delay":
            delay = _grid_step(float(e.value), 0.0, h, f"{where}: delay")
            if delay >= n:  # its line holds one value per step: no longer than the run
                raise InputError(
                    f"{where}: delay = {e.value!r} is not shorter than the run "
                    f"({sc.stop_time - t0!r} s)"
                )
            lines += delay
            memory.require(
                8.0 * lines,
                f"{where}: its delay line with the others' ({lines} values)",
                "use a shorter delay",
            )
        component, variable = e.acted_on
        if e.on_connection:
            match = CONNECTION.match(e.target)
            assert match is not None
            if tuple(match.groups()) not in connections:
                raise InputError(f"{where}: no connection {e.target} in scenario {sc.name}")
        else:
            _check_variable(where, component, variable, variables, (component, variable) in fed)
            _check_event_value(where, e, variables[component][variable])
        for k_from, until_time, other in windows.get((component, variable), []):
            if k_from < (k_until if k_until is not None else n + 1) and k_at < until_time:
                raise InputError(
                    f"{where} ({e.window()}) and event {other!r} act on {component}.{variable} "
                    "at the same time"
                )
        windows.setdefault((component, variable), []).append(
            (k_at, k_until if k_until is not None else n + 1, e.name)
        )
        steps[e.name] = (k_at, k_until, delay)
    return steps


def _check_event_value(where: str, e: Event, var: ScalarVariable) -> None:
    """The event's action and value fit the variable's type: any action on a Real or a
    Float32; ``set`` and ``add`` of whole numbers on an integer or an enumeration (a set
    value within its range); only ``set`` of true/false (1/0) on a Boolean."""
    type_ = kind(var)
    name = f"{e.acted_on[0]}.{e.acted_on[1]}"
    if type_ == "Boolean":
        if e.action != "set" or not isinstance(e.value, bool):
            raise InputError(f"{where}: {name} is a Boolean: give set = true or false")
        return
    if isinstance(e.value, bool):
        raise InputError(f"{where}: {name} is {article(var.type)}: give a number, not true/false")
    if type_ in ("Real", "Float32"):
        if type_ == "Float32" and e.action == "set":
            coerce_value(var, e.value, f"{where}: {name}")
        return
    if e.action not in ("set", "add") or not float(e.value).is_integer():
        raise InputError(
            f"{where}: {name} is an {var.type}: give set or add with a whole number, "
            f"not {e.action} = {e.value!r}"
        )
    if e.action == "set":
        coerce_value(var, e.value, f"{where}: {name}")


def _grid_step(t: float, t0: float, h: float, where: str) -> int:
    steps = (t - t0) / h
    if not math.isfinite(steps) or abs(steps) > MAX_STEPS:
        raise InputError(f"{where} = {t!r} is {abs(steps):.3g} steps away: outside any run")
    k = round(steps)
    if abs(t0 + k * h - t) > 1e-9 * max(1.0, abs(t)):
        raise InputError(f"{where} = {t!r} is not on the grid of step {h!r} from {t0!r}")
    return int(k)


def _check_variable(
    where: str,
    component: str,
    variable: str,
    variables: Mapping[str, Mapping[str, ScalarVariable]],
    connected: bool,
) -> None:
    if component not in variables:
        raise InputError(
            f"{where}: no component {component!r} (components: {', '.join(variables)})"
        )
    var = variables[component].get(variable)
    if var is None:
        raise InputError(f"{where}: {component} has no variable {variable!r}")
    if var.type in ("String", "Binary", "Clock"):
        raise InputError(
            f"{where}: {component}.{variable} is a {var.type}; events change numbers and Booleans"
        )
    if var.causality == "input" or connected:
        return
    if var.causality == "parameter" and var.variability == "tunable":
        return
    if var.causality == "parameter":
        raise InputError(
            f"{where}: parameter {component}.{variable} is not tunable ({var.variability}): "
            "it cannot change during a run"
        )
    raise InputError(
        f"{where}: {component}.{variable} is an {var.causality}; events change inputs and "
        "tunable parameters"
    )
