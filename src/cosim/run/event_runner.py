"""The observer that runs a scenario's events (:mod:`cosim.config.events`) in the step loop."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from cosim.base.errors import InputError
from cosim.config.events import Event
from cosim.fmi.versions import kind
from cosim.run.checks import check_events, coerce_value
from cosim.run.observers import Observer, Stop
from cosim.run.system import System


def _feed(e: Event, held: float, delay: int) -> Callable[[float], float]:
    """What a connected input is fed during ``e``, as a function of its source's value."""
    v = e.value
    if e.action in ("set", "stuck"):
        return lambda _source: v
    if e.action in ("add", "bias"):
        return lambda source: source + v
    if e.action == "scale":
        return lambda source: source * v
    if e.action == "hold":
        return lambda _source: held
    if e.action == "noise":
        rng = np.random.default_rng(e.seed or 0)
        return lambda source: source + v * float(rng.standard_normal())
    line: deque[float] = deque()

    def delayed(source: float) -> float:
        if not line:  # the first call, at `at`: the line is full of that value
            line.extend([source] * delay)
        line.append(source)
        return line.popleft()

    return delayed


def _changed(e: Event, var: Any, before: Any) -> Any:
    """The variable's value after the event, of its own type (an integer stays exact; a
    result out of its range stops the run)."""
    if var.type == "Boolean":
        return bool(e.value)
    if kind(var) in ("Real", "Float32"):
        after = {"set": e.value, "add": before + e.value, "scale": before * e.value}[e.action]
        if kind(var) == "Real":
            return after
    else:
        after = int(e.value) if e.action == "set" else int(before) + int(e.value)  # exact
    try:
        return coerce_value(var, after, f"event {e.name!r}: {e.target}")
    except InputError as exc:
        raise Stop(str(exc)) from None


class Events(Observer):
    """Runs a scenario's events: each is applied before the step from its ``at`` and
    undone before the step from its ``until``; the sidecar's ``events`` lists them."""

    def __init__(self, events: Iterable[Event]) -> None:
        self.events = tuple(events)

    def start(self, system: System, n_steps: int) -> None:
        self.system = system
        variables = {i.name: i.variables for i in system.instances}
        steps = check_events(system.scenario, variables)
        # at one step, the windows that end are undone before those that begin act
        self.ends: dict[int, list[Callable[[float], None]]] = {}
        self.begins: dict[int, list[Callable[[float], None]]] = {}
        self.applied: list[dict[str, Any]] = []
        system.metadata["events"] = self.applied  # the same list: filled as they act
        for e in self.events:
            k_at, k_until, delay = steps[e.name]
            undo: list[Callable[[], None]] = []
            self.begins.setdefault(k_at, []).append(self._apply(e, delay, undo))
            if k_until is not None and k_until < n_steps:
                self.ends.setdefault(k_until, []).append(self._restore(e, undo))

    def before_step(self, k: int, t: float) -> None:
        for action in self.ends.get(k, ()):
            action(t)
        for action in self.begins.get(k, ()):
            action(t)

    def _apply(self, e: Event, delay: int, undo: list) -> Callable[[float], None]:
        def apply(t: float) -> None:
            system = self.system
            component, variable = e.acted_on
            inst = system.by_name[component]
            if system.connected_input(component, variable):
                held = float(inst.in_view[inst.input_positions[variable]])
                system.override(component, variable, _feed(e, held, delay))
                undo.append(lambda: system.override(component, variable, None))
            else:
                var = inst.variables[variable]
                assert inst.slave is not None
                before = inst.api.getter(inst.slave, var)([var.valueReference])[0]
                after = _changed(e, var, before)
                system.set(inst, var, after)
                undo.append(lambda: system.set(inst, var, before))
            self.applied.append({**e.fields(), "applied_at": t})

        return apply

    def _restore(self, e: Event, undo: list) -> Callable[[float], None]:
        def restore(t: float) -> None:
            for action in undo:
                action()
            for entry in self.applied:
                if entry["name"] == e.name:
                    entry["restored_at"] = t

        return restore
