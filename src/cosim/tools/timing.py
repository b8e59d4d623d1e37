"""``python -m cosim timing``: each FMU's step time against the step size h, unpaced.

Every ``doStep`` (FMI 2.0 or 3.0) is timed (:class:`~cosim.run.pacing.StepTiming`) over
``runs`` runs of a scenario. A *chain* of components (default: every component that does
not play the role ``plant``: what a controller must compute within a step) gets the sum of
its members' times per macro step: its worst case against h is the margin a real-time
claim rests on.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cosim import api
from cosim.base.errors import InputError
from cosim.config.options import RunOptions
from cosim.run.master import Master
from cosim.run.pacing import StepTiming, quantiles


def measure(
    scenario: str | Path,
    runs: int = 3,
    chain: Sequence[str] | None = None,
    options: RunOptions | None = None,
) -> dict[str, Any]:
    """The step-time distributions [s] of ``runs`` runs: per component, and of ``chain``."""
    if runs < 1:
        raise InputError(f"--runs {runs}: give 1 or more")
    sc = api.prepare(scenario, options)
    try:
        names = [c.name for c in sc.components]
        chosen = list(chain) if chain else [c.name for c in sc.components if c.role != "plant"]
        unknown = [c for c in chosen if c not in names]
        if unknown:
            raise InputError(
                f"--components: no component {unknown[0]!r} in scenario {sc.name} (it has: "
                f"{', '.join(names)})"
            )
        times: dict[str, list[np.ndarray]] = {n: [] for n in names}
        for _ in range(runs):
            timing = StepTiming()
            Master(sc).run(observers=[timing])
            for name, values in timing.measured().items():
                times[name].append(values)
    finally:
        api.cleanup(sc)
    h = sc.step_size
    per = {n: np.concatenate(v) for n, v in times.items()}
    summed = np.concatenate([np.sum([times[n][r] for n in chosen], axis=0) for r in range(runs)])
    chained = quantiles(summed)
    return {
        "scenario": sc.name,
        "step_size_s": h,
        "runs": runs,
        "steps": int(len(summed)),
        "components": {
            n: {**quantiles(v), "max_over_h": float(v.max() / h)} for n, v in per.items()
        },
        "chain": {
            "components": chosen,
            **chained,
            "max_over_h": float(summed.max() / h),
            "margin_s": float(h - summed.max()),
        },
    }


def table(found: dict[str, Any]) -> str:
    """The measurement as a Markdown table (times in microseconds)."""
    h = found["step_size_s"]
    head = "| component | p50 [µs] | p99 [µs] | p99.9 [µs] | max [µs] | max / h |"
    lines = [head, "|---|---|---|---|---|---|"]
    rows = [
        *found["components"].items(),
        ("chain: " + " + ".join(found["chain"]["components"]), found["chain"]),
    ]
    for name, q in rows:
        cells = [f"{q[k] * 1e6:.1f}" for k in ("p50", "p99", "p99.9", "max")]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {q['max'] / h:.4f} |")
    return (
        "\n".join(lines)
        + f"\n\n{found['runs']} runs of {found['scenario']}, {found['steps']} steps, h = "
        f"{h * 1e3:g} ms; the chain's worst step leaves {found['chain']['margin_s'] * 1e3:.3f} "
        "ms of h.\n"
    )
