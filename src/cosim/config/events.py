"""Events: what changes during a run at a time, in any scenario (faults, steps, changes).

An event is data: a ``name``, a time ``at``, an optional end ``until``, a ``target`` and one
action. The target is a component's variable (``"plant.X_ext"``: an input or a tunable
parameter) or a connection (``"allocation.T3 -> plant.T3"``).

* On a variable: ``set = v``, ``add = v`` or ``scale = v`` (the value before the event,
  read from the FMU, plus or times ``v``). On an input a connection feeds, the action acts
  on the connection's value instead, for the window.
* On a connection: ``stuck = v``, ``bias = v``, ``scale = v``, ``noise = { sd = v, seed =
  n }`` (Gaussian, one draw per step, seeded), ``hold = true`` (a dropout: the value last
  fed before ``at`` is held) or ``delay = s`` (a whole number of steps; the line starts
  filled with the value at ``at``).

When: an event at ``at`` acts from the communication point ``t_k = at`` on: the inputs set
before the step from ``t_k`` are the changed ones, in every component's step ``k``, in
Gauss-Seidel and Jacobi alike (a connection's action is applied to the newest value of its
source as the coupling gathers it). The CSV row at ``t_k`` shows the outputs at ``t_k``,
computed before the event acted. ``until`` restores what was there before (the
connection's value, or the variable's value before the event) from ``t = until`` on.

The checks (:func:`cosim.run.checks.check_events`) run before the first step: an unknown
target, an action that does not fit it, a parameter that is not tunable, times off the
grid or outside the run, a delay of no whole number of steps, and two events on one input
that overlap in time are each an :class:`~cosim.base.errors.InputError`. The master runs the
events with the :class:`~cosim.run.event_runner.Events` observer; the sidecar lists each one
applied, with its time.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from cosim.base.errors import InputError
from cosim.config.fields import finite, required
from cosim.config.parameters import toml_value

VARIABLE_ACTIONS = ("set", "add", "scale")
CONNECTION_ACTIONS = ("stuck", "bias", "scale", "noise", "hold", "delay")
ACTIONS = tuple(dict.fromkeys(VARIABLE_ACTIONS + CONNECTION_ACTIONS))
#: The keys of an event table, besides its one action.
KEYS = ("name", "at", "until", "target")
#: A campaign or ``--set`` names an event's field ``events.NAME.FIELD`` (never a component).
PREFIX = "events"
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]{0,99}")
CONNECTION = re.compile(r"^\s*([^.\s]+)\.(\S+)\s*->\s*([^.\s]+)\.(\S+)\s*$")
_VARIABLE = re.compile(r"^([^.\s]+)\.(\S+)$")


@dataclass(frozen=True)
class Event:
    """One event. ``value`` is the action's number (``noise``: its sd, ``delay``: seconds,
    ``hold``: unused): a float, but an exact int for an integer beyond 2**53 and a bool for
    ``set = true/false``; ``seed`` that of ``noise`` (None: 0)."""

    name: str
    at: float
    target: str
    action: str
    value: float | int | bool = 0.0
    until: float | None = None
    seed: int | None = None

    @property
    def on_connection(self) -> bool:
        return "->" in self.target

    @property
    def acted_on(self) -> tuple[str, str]:
        """The component and variable the event changes (a connection's input side)."""
        match = CONNECTION.match(self.target)
        if match:
            return match.group(3), match.group(4)
        component, _, variable = self.target.partition(".")
        return component, variable

    def fields(self) -> dict[str, Any]:
        """The event as an event table (TOML keys)."""
        out: dict[str, Any] = {"name": self.name, "at": self.at, "target": self.target}
        if self.until is not None:
            out["until"] = self.until
        if self.action == "noise":
            out["noise"] = {"sd": self.value, "seed": self.seed or 0}
        elif self.action == "hold":
            out["hold"] = True
        else:
            out[self.action] = self.value
        return out

    def window(self) -> str:
        return f"t = {self.at!r}" + (f" to {self.until!r}" if self.until is not None else " on")


# ----------------------------------------------------------------------------- parsing --
def parse(value: Any, where: str) -> tuple[Event, ...]:
    """The ``[[events]]`` of a scenario: a list of tables, each checked (names unique)."""
    if not isinstance(value, list):
        raise InputError(f"{where} must be an array of tables ([[events]])")
    return unique(tuple(event(item, f"{where}[{i}]") for i, item in enumerate(value)), where)


def unique(events: tuple[Event, ...], where: str) -> tuple[Event, ...]:
    """``events`` if no two share a name, else an :class:`InputError` naming it."""
    names = [e.name for e in events]
    for name in names:
        if names.count(name) > 1:
            raise InputError(f"{where}: two events are called {name!r}")
    return events


def event(table: Any, where: str) -> Event:
    """One event table, checked on its own (against the scenario's FMUs and grid:
    :func:`cosim.run.checks.check_events`)."""
    if not isinstance(table, dict):
        raise InputError(f"{where} must be a table")
    unknown = sorted(set(table) - set(KEYS) - set(ACTIONS))
    if unknown:
        raise InputError(
            f"{where}: unknown key {unknown[0]!r} (keys: {', '.join(KEYS)} and one action of "
            f"{', '.join(ACTIONS)})"
        )
    required(table, ("name", "at", "target"), where)
    name = table["name"]
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise InputError(f"{where}.name must be a plain name (letters, digits, _ . + -)")
    where = f"event {name!r}"
    action = _action(table, where)
    target = _target(table["target"], action, where)
    at = finite(table["at"], f"{where}.at")
    until = finite(table["until"], f"{where}.until") if "until" in table else None
    if until is not None and not until > at:
        raise InputError(f"{where}: until = {until!r} is not after at = {at!r}")
    value, seed = _value(action, table[action], where)
    return Event(name, at, target, action, value, until, seed)


def _action(table: dict, where: str) -> str:
    """The one action key of an event table."""
    actions = [k for k in table if k in ACTIONS]
    if len(actions) != 1:
        raise InputError(
            f"{where} must have exactly one action of {', '.join(ACTIONS)} "
            f"(it has {', '.join(actions) or 'none'})"
        )
    return actions[0]


def _target(target: Any, action: str, where: str) -> str:
    """An event's target, a variable or a connection that ``action`` acts on."""
    if not isinstance(target, str) or not (
        CONNECTION.match(target) or _VARIABLE.match(target.strip())
    ):
        raise InputError(
            f"{where}.target must be 'component.variable' or 'source.output -> "
            f"target.input', not {target!r}"
        )
    target = target.strip()
    allowed = CONNECTION_ACTIONS if "->" in target else VARIABLE_ACTIONS
    if action not in allowed:
        kind = "a connection" if "->" in target else "a variable"
        raise InputError(
            f"{where}: {action!r} does not act on {kind} ({target}); on {kind}: "
            f"{', '.join(allowed)}"
        )
    return target


def _value(action: str, raw: Any, where: str) -> tuple[float | int | bool, int | None]:
    """The action's value and, for ``noise``, its seed (see :class:`Event`)."""
    if action == "noise":
        return _noise(raw, where)
    if action == "hold":
        if raw is not True:
            raise InputError(f"{where}.hold must be true")
        return 0.0, None
    if action == "set" and isinstance(raw, bool):  # a Boolean input or parameter
        return raw, None
    if action in ("set", "add") and isinstance(raw, int) and abs(raw) > 2**53:
        return raw, None  # an Int64 or UInt64 value a float cannot hold: kept exact
    value = finite(raw, f"{where}.{action}")
    if action == "delay" and not value > 0:
        raise InputError(f"{where}.delay = {value!r} must be a positive time [s]")
    return value, None


def _noise(raw: Any, where: str) -> tuple[float, int | None]:
    """``noise = { sd = number, seed = integer }``: its sd (>= 0) and seed (None: 0)."""
    if not isinstance(raw, dict) or "sd" not in raw or set(raw) - {"sd", "seed"}:
        raise InputError(f"{where}.noise must be {{ sd = number, seed = integer }}")
    value = finite(raw["sd"], f"{where}.noise.sd")
    if value < 0:
        raise InputError(f"{where}.noise.sd = {value!r} is negative")
    return value, _seed(raw["seed"], f"{where}.noise.seed") if "seed" in raw else None


def _seed(value: Any, where: str) -> int:
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**63:
        raise InputError(f"{where} must be an integer from 0 to 2**63 - 1, not {value!r}")
    return value


def from_assignment(text: str, index: int) -> Event:
    """An event from the command line: ``at=20,target=plant.X_ext,set=30`` (values in
    TOML syntax or bare words; ``noise.sd=0.1,noise.seed=3`` for nested fields; ``name``
    defaults to ``cli<index>``)."""
    table: dict[str, Any] = {}
    for part in text.split(","):
        key, eq, raw = part.partition("=")
        key = key.strip()
        if not eq or not key:
            raise InputError(f"--event {text!r}: write key=value pairs separated by commas")
        value: Any = toml_value(raw)  # or a bare word: a target, a name
        inner = table.setdefault("noise", {}) if key.startswith("noise.") else table
        field = key.partition(".")[2] if key.startswith("noise.") else key
        if not isinstance(inner, dict) or field in inner:
            raise InputError(f"--event {text!r}: {key} is given twice")
        inner[field] = value
    table.setdefault("name", f"cli{index}")
    return event(table, f"--event {text!r}")


def with_values(
    events: tuple[Event, ...], values: Mapping[str, Any], layer: str
) -> tuple[Event, ...]:
    """``events`` with fields set by ``NAME.FIELD`` keys (``at``, ``until``, the action's
    key, ``noise.sd``, ``noise.seed``): a campaign's samples or ``--set events.NAME.at=5``."""
    by_name = {e.name: e.fields() for e in events}
    for key, value in values.items():
        table = by_name[check_field(events, key, layer)]
        field = key.partition(".")[2]
        if field.startswith("noise."):
            table["noise"] = {**table["noise"], field.partition(".")[2]: value}
        else:
            table[field] = value
    return tuple(event(table, f"{layer}: event {table['name']!r}") for table in by_name.values())


def check_field(events: tuple[Event, ...], key: str, layer: str) -> str:
    """The event that ``NAME.FIELD`` names, if it has that field (else an InputError)."""
    name, _, field = key.partition(".")
    found = [e for e in events if e.name == name]
    if not found:
        known = ", ".join(e.name for e in events) or "none"
        raise InputError(f"{layer}: {PREFIX}.{key}: no event {name!r} (events: {known})")
    e = found[0]
    fields = ["at", "until", "target"]
    fields += ["noise.sd", "noise.seed"] if e.action == "noise" else [e.action]
    if field not in fields:
        raise InputError(
            f"{layer}: {PREFIX}.{key}: event {name!r} has no field {field!r} "
            f"(fields: {', '.join(fields)})"
        )
    return name
