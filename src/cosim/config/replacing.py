"""A component that replaces several of its base scenario's: one FMU doing their work.

A child scenario says, of a component, ``replaces = ["a", "b", "c"]``: components of its
base that one FMU now does the work of, with their variables under the same names (the
controller of a chain of three blocks, built as one). The scenario is then rewritten as if
written for the one component:

* the replaced components go; the new one steps where the first of them stepped;
* their parameters become its parameters (under its own, which win); two of them giving
  one parameter two values is an error;
* a connection to or from one of them is to or from it; a connection between two of them
  is inside it and goes; the same connection reached twice is kept once;
* record entries, controller tables, events and input tables naming them name it;
* every later address ``a.NAME`` (a parameter set, ``--set``, a campaign or a tune) is
  ``new.NAME`` (:func:`address`): the old names stay aliases of the new component.

Whether the FMU has every variable so addressed is checked as for any component, when the
FMUs are read.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import replace as dataclass_replace
from typing import Any

from cosim.base.errors import InputError
from cosim.config.events import CONNECTION, Event
from cosim.config.inputs import InputTable

KEY = "replaces"


def apply(data: dict, where: str) -> dict[str, str]:
    """Rewrite ``data`` (a scenario's tables, its base merged in) for its components'
    ``replaces``; return the aliases, old component name -> new."""
    components = data.get("components")
    if not isinstance(components, dict):
        return {}
    aliases = _aliases(components, where)
    if not aliases:
        return {}
    for new in set(aliases.values()):
        replaced = [old for old, n in aliases.items() if n == new]
        values = merged(
            ((old, _parameters(components[old])) for old in replaced),
            f"{where}: components.{new} (replacing {', '.join(replaced)})",
        )
        spec = dict(components[new])
        spec.pop(KEY)
        own = spec.get("parameters", {})
        if isinstance(own, dict):
            spec["parameters"] = {**values, **own}
        components[new] = spec
    data["components"] = {
        name: components[name] for name in _order(list(components), aliases) if name in components
    }
    if isinstance(data.get("order"), list):
        data["order"] = _order(data["order"], aliases)
    data["connections"] = _connections(data.get("connections", []), aliases)
    if isinstance(data.get("record"), list):
        data["record"] = _unique(
            address(aliases, item) if isinstance(item, str) else item for item in data["record"]
        )
    controllers = data.get("controllers")
    if isinstance(controllers, dict):
        for ctrl, table in controllers.items():
            if isinstance(table, dict):
                controllers[ctrl] = by_component(aliases, table, f"{where}: controllers.{ctrl}")
    return aliases


def _aliases(components: dict, where: str) -> dict[str, str]:
    aliases: dict[str, str] = {}
    for new, spec in components.items():
        if not isinstance(spec, dict) or KEY not in spec:
            continue
        w = f"{where}: components.{new}.{KEY}"
        names = spec[KEY]
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            raise InputError(f"{w} must be a non-empty list of component names")
        for old in names:
            if old == new or old not in components:
                others = ", ".join(n for n in components if n != new)
                raise InputError(
                    f"{w}: no other component {old!r} to replace (components: {others})"
                )
            if old in aliases:
                raise InputError(f"{w}: {old!r} is replaced twice ({aliases[old]!r} and {new!r})")
            if isinstance(components[old], dict) and KEY in components[old]:
                raise InputError(f"{w}: {old!r} replaces components itself; replace those instead")
            aliases[old] = new
    return aliases


def _parameters(spec: Any) -> dict:
    table = spec.get("parameters", {}) if isinstance(spec, dict) else {}
    return table if isinstance(table, dict) else {}


def merged(groups: Iterable[tuple[str, Mapping[str, Any]]], where: str) -> dict[str, Any]:
    """The values of ``groups`` (each named by the component it was given for) in one
    table; one parameter given two different values is an :class:`InputError`."""
    out: dict[str, Any] = {}
    given: dict[str, str] = {}
    for name, values in groups:
        for key, value in values.items():
            if key in out and (out[key] != value or type(out[key]) is not type(value)):
                raise InputError(
                    f"{where}: {key} is given twice: {given[key]}.{key} = {out[key]!r} and "
                    f"{name}.{key} = {value!r}"
                )
            out[key], given[key] = value, name
    return out


def by_component(aliases: Mapping[str, str], table: dict, where: str) -> dict:
    """A table keyed by component (a controller's, a parameter set's) with the aliases
    resolved; tables for one component merged (:func:`merged`), other keys kept."""
    if not aliases or not any(key in aliases for key in table):
        return table
    groups: dict[str, list[tuple[str, Any]]] = {}
    for key, value in table.items():
        groups.setdefault(aliases.get(key, key), []).append((key, value))
    return {
        name: merged(given, where) if all(isinstance(v, dict) for _, v in given) else given[-1][1]
        for name, given in groups.items()
    }


def _order(names: list, aliases: Mapping[str, str]) -> list:
    """``names`` with each replaced one's place taken by its new component (at the first)."""
    new = set(aliases.values())
    out: list = []
    for name in names:
        if isinstance(name, str) and name in new:
            continue
        name = _alias(aliases, name)
        if name not in out:
            out.append(name)
    return out


def _alias(aliases: Mapping[str, str], name: Any) -> Any:
    return aliases.get(name, name) if isinstance(name, str) else name


def _connections(specs: Any, aliases: Mapping[str, str]) -> Any:
    """The ``[[connections]]`` rewired (module docstring); malformed ones are left to the
    loader to name."""
    if not isinstance(specs, list):
        return specs
    out: list = []
    seen: set[tuple[str, str, str, str]] = set()
    for spec in specs:
        variables = spec.get("variables") if isinstance(spec, dict) else None
        to_variables = spec.get("to_variables", variables) if isinstance(spec, dict) else None
        if not (isinstance(variables, list) and isinstance(to_variables, list)):
            out.append(spec)
            continue
        src, dst = (_alias(aliases, spec.get(k)) for k in ("from", "to"))
        pairs = list(zip(variables, to_variables))
        if (src, dst) == (spec.get("from"), spec.get("to")):
            out.append(spec)
            seen.update((src, a, dst, b) for a, b in pairs if isinstance(a, str))
            continue
        if src == dst:  # between two blocks the new component holds: inside it
            continue
        kept = [(a, b) for a, b in pairs if (src, a, dst, b) not in seen]
        seen.update((src, a, dst, b) for a, b in kept)
        if kept:
            out.append(
                {
                    **spec,
                    "from": src,
                    "to": dst,
                    "variables": [a for a, _ in kept],
                    "to_variables": [b for _, b in kept],
                }
            )
    return out


def _unique(items: Iterable) -> list:
    out: list = []
    for item in items:
        if item not in out:
            out.append(item)
    return out


def address(aliases: Mapping[str, str], key: str) -> str:
    """``component.NAME`` with the component's alias resolved."""
    comp, dot, rest = key.partition(".")
    return f"{aliases[comp]}{dot}{rest}" if dot and comp in aliases else key


def event(aliases: Mapping[str, str], e: Event, where: str) -> Event:
    """``e`` acting on the new component where it named a replaced one."""
    if not aliases:
        return e
    match = CONNECTION.match(e.target)
    if not match:
        target = address(aliases, e.target)
    else:
        ends = [_alias(aliases, match.group(i)) for i in (1, 3)]
        if ends == [match.group(1), match.group(3)]:
            return e
        if ends[0] == ends[1] and ends[0] != match.group(1):
            raise InputError(
                f"{where}: event {e.name!r}: the connection {e.target} is inside "
                f"{ends[0]!r} here, which replaces both its ends"
            )
        target = f"{ends[0]}.{match.group(2)} -> {ends[1]}.{match.group(4)}"
    return e if target == e.target else dataclass_replace(e, target=target)


def table(aliases: Mapping[str, str], t: InputTable) -> InputTable:
    """``t`` feeding the new component where it fed a replaced one."""
    to = tuple(_unique(aliases.get(name, name) for name in t.to))
    return t if to == t.to else dataclass_replace(t, to=to)
