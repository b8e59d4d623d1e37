"""The current compensation against its goals, stated before measuring (issue 28).

    python -m auv_study.current_goals      # the tables of docs/paper-notes.md, section 10.6

Runs the shipped scenarios in a current with ``hybrid`` (the paper's law), ``hybrid-current``
(the compensation with its default estimator, the observer) and the same with the
tracking-error estimator, and prints the goals' metrics as Markdown tables.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from cosim import run_scenario
from cosim.config.parameters import ParameterSet

from .metrics import metrics

#: label -> (controller, extra parameter values)
LAWS: dict[str, tuple[str, dict[str, Any]]] = {
    "hybrid": ("hybrid", {}),
    "hybrid-current": ("hybrid-current", {}),
    "hybrid-current, tracking estimator": (
        "hybrid-current",
        {"velocity.current_estimator": "tracking"},
    ),
}
#: The goals inside the envelope: scenario, what is set, the goal's words.
GOALS = (
    ("helix-current", {}, "0.15 m/s step towards north-east"),
    *(
        ("helix-current", {"plant.current_direction": k * math.pi / 4}, f"0.15 m/s step, {k * 45}°")
        for k in range(8)
    ),
    ("broken-line-current", {}, "steady 0.2 m/s cross current"),
    ("survey-current", {}, "steady 0.2 m/s cross current"),
)
STILL = ("helix", "broken-line", "survey")
BEYOND = (0.2, 0.25, 0.3, 0.4)
REALISTIC = ("helix-realistic", "broken-line-realistic", "survey-realistic")


def measure(scenario: str, law: str, values: dict[str, Any], **options: Any) -> dict:
    """The metrics of ``scenario`` under ``law`` with ``values`` set on top."""
    controller, extra = LAWS[law]
    layer = ParameterSet({**extra, **values}, "goals")
    df = run_scenario(scenario, controller=controller, parameter_sets=[layer])
    return metrics(df, **options)


def _row(cells: Iterable[object]) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def goals_table() -> str:
    """Max error over the last 10 s [m], peak |T| and (helix) recovery under 0.1 m [s]."""
    lines = [
        _row(["scenario", "current", *(f"{law}: last 10 s / peak T / recovery" for law in LAWS)]),
        _row(["---"] * (2 + len(LAWS))),
    ]
    for scenario, values, words in GOALS:
        cells = []
        for law in LAWS:
            m = measure(scenario, law, values, event_time=20.0, within=0.1)
            recovery = m["recovery_time"] if scenario == "helix-current" else math.nan
            peak = max(m[f"peak_T{i}"] for i in range(1, 5))
            cells.append(
                f"{m['max_position_error_last']:.3f} m / {peak:.2f}"
                + (f" / {recovery:.1f} s" if math.isfinite(recovery) else "")
            )
        lines.append(_row([scenario, words, *cells]))
    return "\n".join(lines)


def _last_and_peak(head: str, rows: Iterable[tuple[str, str, dict[str, Any]]]) -> str:
    """A table of ``(label, scenario, values)`` rows: max error over the last 10 s and peak
    |T| under each law."""
    lines = [_row([head, *LAWS]), _row(["---"] * (1 + len(LAWS)))]
    for label, scenario, values in rows:
        cells = []
        for law in LAWS:
            m = measure(scenario, law, values)
            peak = max(m[f"peak_T{i}"] for i in range(1, 5))
            cells.append(f"{m['max_position_error_last']:.3f} m / {peak:.2f}")
        lines.append(_row([label, *cells]))
    return "\n".join(lines)


def still_table() -> str:
    """What the compensation costs in still water: last 10 s error and peak |T|."""
    return _last_and_peak("scenario", ((s, s, {}) for s in STILL))


def beyond_table() -> str:
    """The helix after a step beyond the envelope (towards north-east)."""
    rows = ((f"{v:g} m/s", "helix-current", {"events.current.set": v}) for v in BEYOND)
    return _last_and_peak("step", rows)


def realistic_table() -> str:
    """Bounds B1 (last 10 s <= 1 m) and B2 (survey after 40 s <= 3 m) on the realistic plant."""
    lines = [_row(["scenario", "bound", *LAWS]), _row(["---"] * (2 + len(LAWS)))]
    for scenario in REALISTIC:
        survey = scenario.startswith("survey")
        key, bound = (
            ("max_position_error_after", "B2 <= 3 m")
            if survey
            else ("max_position_error_last", "B1 <= 1 m")
        )
        options = {"after": 40.0} if survey else {}
        cells = [f"{measure(scenario, law, {}, **options)[key]:.3f} m" for law in LAWS]
        lines.append(_row([scenario, bound, *cells]))
    return "\n".join(lines)


if __name__ == "__main__":
    for title, make in (
        ("Inside the envelope (max error last 10 s / peak |T| / recovery)", goals_table),
        ("Still water (max error last 10 s / peak |T|)", still_table),
        ("Beyond the envelope: the helix after a step (last 10 s / peak |T|)", beyond_table),
        ("The realistic plant", realistic_table),
    ):
        print(f"\n{title}\n")
        print(make(), flush=True)
