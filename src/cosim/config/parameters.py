"""Parameter sets: SSP 1.0 parameter values files (``.ssv``) and ``--set`` assignments.

A :class:`ParameterSet` maps ``component.parameter`` to a value and says where it came
from (its layer). Layers, lowest to highest (a higher one wins)::

    fmu default < scenario < controller < controller's parameter set
                < --parameters (in order) < --set < campaign or tune sample

Every value a run sets is recorded with the layer that set it (``Component.origin``, and
``set_by`` in the JSON sidecar). An SSV is data: its values are typed by their element
(``ssv:Real``, ``ssv:Integer``, ``ssv:Boolean``, ``ssv:String``); a ``--set`` value is read
as a TOML value (``1.5``, ``true``, ``"text"``), and a bare word is a string.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from cosim.base import files
from cosim.base.errors import InputError
from cosim.config.fields import finite, has_control, short_repr, valid_text

ParameterValue = bool | int | float | str
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
ET.register_namespace("ssv", SSV)

#: Layer names, lowest precedence first (``fmu default`` is whatever the FMU declares).
LAYERS = (
    "fmu default",
    "scenario",
    "controller",
    "controller parameter set",
    "--parameters",
    "--set",
    "sample",
)


@dataclass(frozen=True)
class ParameterSet:
    """Values by ``component.parameter``; ``layer`` is where they come from, for the record
    (e.g. ``"--parameters best.ssv"``)."""

    values: dict[str, ParameterValue]
    layer: str
    name: str = "parameters"
    description: str = ""
    source: Path | None = field(default=None, compare=False)  # the file it was read from
    by_component: dict[str, dict[str, ParameterValue]] = field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        grouped: dict[str, dict[str, ParameterValue]] = {}
        for key, value in self.values.items():
            comp, param = split_name(key, self.layer)
            grouped.setdefault(comp, {})[param] = value
        object.__setattr__(self, "by_component", grouped)


def split_name(key: str, where: str) -> tuple[str, str]:
    """``("component", "parameter")`` of ``"component.parameter"``."""
    if has_control(valid_text(key, where)):
        raise InputError(f"{where}: {short_repr(key)} holds a control character")
    comp, dot, param = key.partition(".")
    if not (comp and dot and param):
        raise InputError(f"{where}: {key!r} must be named 'component.parameter'")
    return comp, param


def checked(value: ParameterValue, where: str) -> ParameterValue:
    """A parameter value as it may be set: a finite number, a boolean or valid text."""
    if isinstance(value, bool):
        return value
    if isinstance(value, str):
        return valid_text(value, where)
    if isinstance(value, int):
        finite(value, where)
        return value
    return finite(value, where)


def number(value: int | float, where: str) -> int | float:
    """A TOML number as a parameter value: a float, but an integer that a float cannot hold
    exactly (beyond 2**53: a 64-bit Int64 or UInt64) stays an exact int."""
    if isinstance(value, int) and abs(value) > 2**53:
        if not -(2**63) <= value < 2**64:
            raise InputError(f"{where} is too large for any FMI integer: {short_repr(value)}")
        return value
    return finite(value, where)


def values_table(table: Mapping, where: str) -> dict[str, ParameterValue]:
    """The values of a TOML table of parameters (numbers as float but integers beyond
    2**53, :func:`number`), each checked."""
    out: dict[str, ParameterValue] = {}
    for key, value in table.items():
        if isinstance(value, bool | str):
            out[key] = checked(value, f"{where}.{key}")
        elif isinstance(value, int | float):
            out[key] = number(value, f"{where}.{key}")
        else:
            raise InputError(f"{where}.{key} must be a number, true/false or text")
    return out


# ------------------------------------------------------------------------- --set ----------
def parse_assignment(assignment: str) -> tuple[str, ParameterValue]:
    """``"component.parameter=value"`` as a name and a typed value (TOML syntax)."""
    name, eq, raw = assignment.partition("=")
    name = valid_text(name.strip(), "--set")
    where = f"--set {short_repr(assignment)}"
    if not eq or not raw.strip():
        raise InputError(f"{where}: write component.parameter=value")
    split_name(name, where)
    value = toml_value(raw)  # or a bare word: a string (helix, broken_line)
    if isinstance(value, int) and not isinstance(value, bool):
        value = number(value, f"--set {name}")  # as in scenario files
    if isinstance(value, bool | str | float | int):
        return name, checked(value, f"--set {name}")
    raise InputError(f"{where}: the value must be a number, true/false or text")


def toml_value(raw: str) -> Any:
    """``raw`` read as a TOML value (0.5, true, "text"), else the bare word it is."""
    try:
        return tomllib.loads(f"v = {raw.strip()}")["v"]
    except (tomllib.TOMLDecodeError, ValueError, RecursionError):
        return raw.strip(_XML_SPACE)


def from_assignments(texts: Iterable[str]) -> ParameterSet:
    """The ``--set`` layer from its assignments (a later one wins)."""
    return ParameterSet(dict(parse_assignment(t) for t in texts), "--set")


# ------------------------------------------------------------------------- .ssv -----------
def _tag(element: ET.Element) -> str:
    return element.tag.rsplit("}", 1)[-1]


_REAL = re.compile(r"[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?")  # xs:double
_INTEGER = re.compile(r"[+-]?[0-9]+")
_XML_SPACE = " \t\r\n"
_BOOLEAN = {"true": True, "1": True, "false": False, "0": False}


def parse_value(element: ET.Element, where: str) -> ParameterValue:
    """The typed value of an ``ssv:Parameter`` (or ``ssd`` inline) element; the text must be
    of its XML Schema type (``xs:double`` finite, ``xs:int``, ``xs:boolean``)."""
    for child in element:
        kind, raw = _tag(child), child.get("value")
        if raw is None:
            continue
        value = raw.strip(_XML_SPACE)
        if kind == "Real" and _REAL.fullmatch(value):
            return finite(float(value), where)
        if kind == "Integer" and _INTEGER.fullmatch(value) and len(value) < 20:
            return int(value)
        if kind == "Boolean" and value in _BOOLEAN:
            return _BOOLEAN[value]
        if kind == "String":
            return valid_text(raw, where)
        if kind in ("Real", "Integer", "Boolean"):
            raise InputError(f"{where}: {short_repr(raw)} is not a valid {kind}")
        raise InputError(f"{where}: unsupported value type {kind}")
    raise InputError(f"{where}: no value")


def parameters_of(pset: ET.Element, where: str) -> dict[str, ParameterValue]:
    """The values of an ``ssv:ParameterSet`` element, by name."""
    values: dict[str, ParameterValue] = {}
    for child in pset:
        if _tag(child) == "Parameters" and child.tag != f"{{{SSV}}}Parameters":
            raise InputError(f"{where}: Parameters is not in the ssv namespace ({SSV})")
        for entry in child if child.tag == f"{{{SSV}}}Parameters" else ():
            if entry.tag != f"{{{SSV}}}Parameter":
                raise InputError(
                    f"{where}: {short_repr(_tag(entry))} in Parameters is not an ssv:Parameter"
                )
    for param in pset.iterfind(f"{{{SSV}}}Parameters/{{{SSV}}}Parameter"):
        name = param.get("name")
        if not name:
            raise InputError(f"{where}: a Parameter has no name")
        if name in values:
            raise InputError(f"{where}: parameter {name!r} is given twice")
        values[name] = parse_value(param, f"{where}: parameter {name!r}")
    return values


def ssv_root(path: Path, where: str, digest=None) -> ET.Element:
    """The ``ssv:ParameterSet`` element of an ``.ssv`` file, read once (its bytes also go
    into ``digest`` if given); too large, unreadable, not XML or another root is bad input."""
    data = files.read_bounded(path, "text", "parameter set")
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise InputError(f"{where}: not valid XML: {exc}") from None
    if root.tag != f"{{{SSV}}}ParameterSet":
        raise InputError(f"{where}: not an SSP parameter set (root must be ssv:ParameterSet)")
    if digest is not None:
        digest.update(data)
    return root


def read_ssv(path: Path, layer: str | None = None, digest=None) -> ParameterSet:
    """Read an SSP 1.0 parameter values file; names are ``component.parameter``."""
    path = Path(path)
    where = str(path)
    root = ssv_root(path, where, digest)
    values = parameters_of(root, where)
    for name in values:
        split_name(name, where)
    return ParameterSet(
        values,
        layer or f"--parameters {path.name}",
        root.get("name") or path.stem,
        root.get("description") or "",
        source=path,
    )


def ssv_element(
    values: Mapping[str, ParameterValue], name: str, description: str = ""
) -> ET.Element:
    """An ``ssv:ParameterSet`` element holding ``values``."""
    attrib = {"version": "1.0", "name": name}
    if description:
        attrib["description"] = description
    root = ET.Element(f"{{{SSV}}}ParameterSet", attrib)
    params = ET.SubElement(root, f"{{{SSV}}}Parameters")
    for key, value in values.items():
        kind, text = typed_text(value)
        param = ET.SubElement(params, f"{{{SSV}}}Parameter", {"name": key})
        ET.SubElement(param, f"{{{SSV}}}{kind}", {"value": text})
    ET.indent(root)
    return root


def ssv_bytes(values: Mapping[str, ParameterValue], name: str, description: str = "") -> bytes:
    """The text of an ``.ssv`` file holding ``values``."""
    return (
        ET.tostring(ssv_element(values, name, description), encoding="UTF-8", xml_declaration=True)
        + b"\n"
    )


def typed_text(value: ParameterValue) -> tuple[str, str]:
    """SSP type name and text of a value (Reals in shortest round-trip form)."""
    if isinstance(value, bool):
        return "Boolean", str(value).lower()
    if isinstance(value, str):
        return "String", value
    if isinstance(value, int):
        return "Integer", str(value)
    return "Real", repr(float(value))
