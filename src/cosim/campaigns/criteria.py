"""Pass/fail criteria of campaigns, over a whole run or relative to one of its events.

A criterion is a registered metric (:mod:`cosim.base.plugins`) with bounds, ``max`` and/or
``min``. Two keys tie it to an event of the run (:mod:`cosim.config.events`, its time as the run
has it, sampled or not):

* ``after_event = "NAME"``, optional ``window = W`` [s]: the metric is computed over the
  rows from the event's time to ``W`` seconds after it (to the end without ``window``);
  e.g. ``max_position_error = { max = 1.0, after_event = "loss", window = 20.0 }``;
* ``event = "NAME"``: the metric is computed over the whole run with the metric option
  ``event_time`` set to the event's time (a metric that measures from an event, e.g.
  ``recovery_time = { max = 15.0, event = "loss", within = 0.5 }``).

Any other key is a metric option for that criterion only (``within`` above), as a
scenario's ``[metrics]`` table sets them for all. A criterion tied to an event has its own
column in the campaign's table, ``METRIC@EVENT``; the others read the run's metrics.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from cosim.base import plugins
from cosim.base.errors import InputError
from cosim.config.fields import finite

BOUNDS = ("max", "min")
EVENT_KEYS = ("after_event", "event", "window")


@dataclass(frozen=True)
class Criterion:
    """A metric, its bounds, and where it is taken (``event``: None for the whole run)."""

    metric: str
    bounds: dict[str, float]
    event: str | None = None
    windowed: bool = False  # after_event: the rows from the event on
    window: float | None = None  # [s] after the event (None: to the end)
    options: dict[str, float] = field(default_factory=dict)

    @property
    def column(self) -> str:
        """The table column it reads."""
        return self.metric if self.event is None else f"{self.metric}@{self.event}"

    def met(self, value: float) -> bool:
        """Whether ``value`` meets the bounds (NaN never does)."""
        if not math.isfinite(value):
            return False
        return value <= self.bounds.get("max", math.inf) and value >= self.bounds.get(
            "min", -math.inf
        )


def check_windows(found: Sequence[Criterion], sc: Any, where: str) -> None:
    """A criterion whose metric's window starts after the run of ``sc`` ends (with the
    scenario's ``[metrics]`` and the criterion's own options) could judge no run: an
    :class:`InputError` naming it and the option to change."""
    for c in found:
        begins = plugins.registry().starts(c.metric, {**sc.metric_options, **c.options})
        if begins is not None and begins[0] > sc.stop_time:
            raise InputError(
                f"{where}: criterion {c.column}: {c.metric} is taken from t = {begins[0]:g} s "
                f"on ({begins[1]}), after the runs end at t = {sc.stop_time:g} s: it could "
                "judge no run"
            )


def parse(name: Any, table: Any, where: str) -> Criterion:
    """The criterion ``name = table`` of a campaign's ``[criteria]``."""
    if not isinstance(table, dict) or not set(table) & set(BOUNDS):
        raise InputError(f"{where}.{name} must be {{ max = x }} and/or {{ min = x }}")
    metric = plugins.check_metric(name, where)
    where = f"{where}.{metric}"
    bounds = {k: finite(table[k], f"{where}.{k}") for k in BOUNDS if k in table}
    if bounds.get("min", -math.inf) > bounds.get("max", math.inf):
        raise InputError(
            f"{where}: min = {bounds['min']!r} is above max = {bounds['max']!r}: no run can meet it"
        )
    if "after_event" in table and "event" in table:
        raise InputError(f"{where}: give after_event or event, not both")
    event = table.get("after_event", table.get("event"))
    if event is not None and not isinstance(event, str):
        raise InputError(f"{where}: the event must be named by a string")
    window = None
    if "window" in table:
        if "after_event" not in table:
            raise InputError(f"{where}.window needs after_event")
        window = finite(table["window"], f"{where}.window")
        if not window > 0:
            raise InputError(f"{where}.window = {window!r} must be positive")
    known = plugins.registry().metric_options()
    options = {}
    for key, value in table.items():
        if key in BOUNDS or key in EVENT_KEYS:
            continue
        if key not in known:
            listed = ", ".join([*BOUNDS, *EVENT_KEYS, *known])
            raise InputError(f"{where}: unknown key {key!r} (keys: {listed})")
        options[key] = finite(value, f"{where}.{key}")
    if options and event is None:
        raise InputError(
            f"{where}: {', '.join(options)} applies to a criterion tied to an event "
            "(after_event or event); for the whole run set it in the scenario's [metrics]"
        )
    return Criterion(metric, bounds, event, "after_event" in table, window, options)


def check_events(criteria: Mapping[str, Criterion], names: set[str], where: str) -> None:
    """Every event a criterion names is one of the scenario's ``names``."""
    for c in criteria.values():
        if c.event is not None and c.event not in names:
            known = ", ".join(sorted(names)) or "none"
            raise InputError(
                f"{where}: criteria.{c.metric}: no event {c.event!r} in the scenario "
                f"(events: {known})"
            )


def measured(
    criteria: tuple[Criterion, ...], table: Any, options: Mapping[str, float], times: Mapping
) -> dict[str, float]:
    """The values of the criteria tied to events, by column, from a run's result table
    (``options``: its scenario's ``[metrics]``; ``times``: each event's time)."""
    out: dict[str, float] = {}
    registry = plugins.registry()
    for c in criteria:
        if c.event is None:
            continue
        t_event = times.get(c.event)
        if t_event is None:
            out[c.column] = math.nan
            continue
        rows, opts = table, {**options, **c.options}
        if c.windowed:
            end = math.inf if c.window is None else t_event + c.window
            time = table["time"]
            rows = table[(time >= t_event - 1e-9) & (time <= end + 1e-9)]
        else:
            opts["event_time"] = t_event
        out[c.column] = (
            registry.metrics(rows, opts).get(c.metric, math.nan) if len(rows) else math.nan
        )
    return out


def unjudged(
    criteria: tuple[Criterion, ...], times: Mapping[str, float], end: float
) -> dict[str, str]:
    """The criteria tied to events that a run which ended early at ``end`` cannot judge,
    by column, with the reason: the window (or the event) lies past the end. A criterion
    over the whole run judges the run as it ended."""
    out: dict[str, str] = {}
    for c in criteria:
        t_event = times.get(c.event) if c.event is not None else None
        if t_event is None:
            continue
        tol = 1e-9 * max(1.0, abs(end))
        if t_event > end + tol:
            out[c.column] = f"the event at t = {t_event!r} lies past the run's end at t = {end!r}"
        elif c.windowed and c.window is not None and t_event + c.window > end + tol:
            out[c.column] = (
                f"its window to t = {t_event + c.window!r} lies past the run's end at t = {end!r}"
            )
    return out


def not_judged_columns(text: object) -> set[str]:
    """The columns a row's ``not_judged`` text names (``COLUMN: reason; ...``)."""
    if not isinstance(text, str) or not text:
        return set()
    return {part.split(": ", 1)[0] for part in text.split("; ")}
