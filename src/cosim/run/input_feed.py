"""Input tables applied to the instances of a run, with FMPy's own ``fmpy.simulation.Input``.

Semantics are FMPy's ``simulateCS``: the table is applied in initialization mode at the
start time, then before every step from ``t_k`` with ``after_event=True``. A continuous
Real (Float64, Float32) input is interpolated linearly; every other input (discrete Reals,
integers, Booleans, enumerations) takes the value of the last row at or before ``t_k`` (of a
repeated time, the row after the jump); before the first row the first is held, after the
last the last. Communication points are the run's fixed grid: a change between two points
takes effect at the next one.

Each cell is parsed as its input's own type (integers exactly, 64 bits included). FMPy's
``Input`` would warn on stdout about every input the table lacks and would also set tunable
parameters of the same name: it is given a model description of the table's inputs only.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import SimpleNamespace
from typing import Any

import numpy as np
from fmpy.model_description import ScalarVariable
from fmpy.simulation import Input

from cosim.base.errors import InputError
from cosim.config.inputs import InputTable
from cosim.fmi.versions import enumeration_items, integer_range

_FLOATS: dict[str, Any] = {"Real": np.float64, "Float64": np.float64, "Float32": np.float32}
_BOOLEANS = {"true": True, "false": False, "1": True, "0": False, "1.0": True, "0.0": False}


def _dtype(var: ScalarVariable, version: str) -> Any:
    if var.type in _FLOATS:
        return _FLOATS[var.type]
    if var.type == "Boolean":
        return np.bool_
    if var.type in ("Integer", "Enumeration"):
        return np.int32 if version == "2.0" or var.type == "Integer" else np.int64
    return np.dtype(var.type.lower())  # FMI 3.0's Int8 ... UInt64


def _value(cell: str, var: ScalarVariable, where: str) -> Any:
    """``cell`` as a value of ``var``'s type, or an :class:`InputError`."""
    if var.type in _FLOATS:
        try:
            number = float(cell)
        except ValueError:
            raise InputError(f"{where}: {cell!r} is not a number ({var.type})") from None
        largest = float(np.finfo(_FLOATS[var.type]).max)
        if not abs(number) <= largest:
            raise InputError(f"{where}: {cell} is outside {var.type}'s range (not finite)")
        return number
    if var.type == "Boolean":
        found = _BOOLEANS.get(cell.lower())
        if found is None:
            raise InputError(f"{where}: {cell!r} is not a Boolean (true, false, 1 or 0)")
        return found
    try:
        number = int(cell)
    except ValueError:
        try:
            whole = float(cell)
        except ValueError:
            whole = 0.5
        if not whole.is_integer():
            raise InputError(f"{where}: {cell!r} is not a whole number ({var.type})") from None
        if abs(whole) > 2**53:
            raise InputError(
                f"{where}: {cell!r} is beyond what a float holds exactly: write the integer's "
                f"digits ({var.type})"
            ) from None
        number = int(whole)
    low, high = integer_range(var)
    if not low <= number <= high:
        raise InputError(f"{where}: {cell} is outside {var.type}'s range {low} to {high}")
    items = enumeration_items(var)
    if items and number not in items:
        raise InputError(f"{where}: {cell} is no item of the enumeration ({sorted(items)})")
    return number


def signals(table: InputTable, variables: Sequence[ScalarVariable], version: str) -> np.ndarray:
    """The structured array FMPy's ``Input`` takes: ``time`` and one field per variable,
    each of its variable's type, parsed exactly from the table's cells."""
    dtype = [("time", np.float64)] + [(v.name, _dtype(v, version)) for v in variables]
    rows = table.rows
    out = np.zeros(len(rows), dtype=dtype)
    out["time"] = table.times
    for var in variables:
        j = 1 + table.columns.index(var.name)
        column = [
            _value(row[j], var, f"input table {table.source}, line {n}, {var.name}")
            for n, row in enumerate(rows, start=2)
        ]
        out[var.name] = np.array(column, dtype=_dtype(var, version))
    if len(out) == 1:  # FMPy's Input cannot hold one row of a discrete input: two equal rows
        out = np.concatenate([out, out])
        out["time"][1] = np.nextafter(out["time"][0], np.inf)
    return out


class Feed:
    """One table's inputs of one instance, applied through FMPy's ``Input``."""

    def __init__(self, inst: Any, variables: list[ScalarVariable], values: np.ndarray) -> None:
        self.inst, self.variables, self.values = inst, variables, values
        self.input: Input | None = None

    def start(self) -> None:
        """Bind FMPy's ``Input`` to the instantiated FMU (its setters are the slave's); a
        Model Exchange instance applies it itself, inside its step, as FMPy does."""
        description = SimpleNamespace(modelVariables=self.variables)  # nothing else
        self.input = Input(self.inst.slave, description, self.values)
        self.inst.tables.append(self.input)

    def apply(self, t: float, after_event: bool) -> None:
        assert self.input is not None
        self.input.apply(t, after_event=after_event)
