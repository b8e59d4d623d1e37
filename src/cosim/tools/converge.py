"""``python -m cosim converge``: is the scenario's communication step small enough?

The scenario runs at h, h/2 and h/4 (Gauss-Seidel as the scenario says, or as given), and at
h with the other coupling. For every recorded signal, on the grid of h:

* ``d_h``, ``d_h2``: the largest difference between the runs at h and h/2, and at h/2 and
  h/4;
* the observed order ``p = log2(d_h / d_h2)``;
* the Richardson estimate of the error of the run at h against the limit h -> 0,
  ``d_h / (1 - 2**-p)`` (for p > 0; ``d_h`` itself where p <= 0 says the runs have not
  converged yet, which is then no bound);
* the largest difference between Gauss-Seidel and Jacobi at h.

A fixed-step co-simulation holds each input constant over a step, and an FMU reads its
inputs one step late wherever the order or the coupling puts it after its source. That
lead is an O(h) error: the observed order is about 1, whatever the FMUs' own integrators
(docs/convergence.md). ``tol`` (a signal's estimate at h) says whether h is small enough.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cosim import api
from cosim.base.errors import InputError
from cosim.config.options import RunOptions
from cosim.config.scenario import ALGORITHMS

#: The step sizes run, as fractions of the scenario's h.
REFINEMENTS = (1, 2, 4)
#: Differences below this times a signal's size are round-off: the signal is exact.
ROUND_OFF = 1e-12


@dataclass(frozen=True)
class Signal:
    """One recorded signal's convergence figures (see the module docstring)."""

    name: str
    unit: str
    d_h: float
    d_h2: float
    order: float  # NaN where the differences are round-off (the signal is exact at every h)
    error_h: float
    coupling: float  # largest |Gauss-Seidel - Jacobi| at h

    @property
    def bounded(self) -> bool:
        """Whether the estimate bounds the error: the signal is exact, or converges (p > 0)."""
        return math.isnan(self.order) or (0 < self.order < math.inf)

    def meets(self, tol: float) -> bool:
        """The estimate bounds the error and is within ``tol``."""
        return self.bounded and self.error_h <= tol


def measure(
    scenario: str | Path, progress=None, stop_token=None, options: RunOptions | None = None
) -> dict[str, Any]:
    """Run ``scenario`` at h, h/2, h/4 and with the other coupling at h; the figures of
    every recorded signal, as JSON-ready values. ``options`` as :func:`cosim.api.prepare`
    (``step`` sets h); ``progress(done, total)`` is called after each run; ``stop_token``
    ends the run under way at its next step, and the measurement."""
    sc = api.prepare(scenario, options)
    try:
        h, algorithm = sc.step_size, sc.algorithm
        other = next(a for a in ALGORITHMS if a != algorithm)
        plan = [(h / f, algorithm) for f in REFINEMENTS] + [(h, other)]
        tables = []
        for i, (step, coupling) in enumerate(plan):
            try:
                variant = sc.with_grid(step=step, algorithm=coupling)
            except InputError as exc:
                raise InputError(f"converge: no run at h = {step!r}: {exc}") from None
            result, _ = api.simulate(variant, stop_token=stop_token)
            tables.append(result)
            if progress is not None:
                progress(i + 1, len(plan))
    finally:
        api.cleanup(sc)
    base = tables[0]
    columns = base.columns[1 : base.data.shape[1]]  # the Real signals (typed ones are exact)
    if not columns:
        raise InputError(f"converge: {sc.name} records no Real signal to judge")
    n = len(base.data)
    at_h = [t.data[::f][:n] for t, f in zip(tables[:3], REFINEMENTS)]
    for grid in at_h:
        if len(grid) != n or not np.allclose(grid[:, 0], base.data[:, 0], rtol=0, atol=1e-9):
            raise InputError(f"converge: the runs of {sc.name} do not share the grid of h")
    signals = []
    for j, name in enumerate(columns, start=1):
        d_h = _largest(at_h[0][:, j] - at_h[1][:, j])
        d_h2 = _largest(at_h[1][:, j] - at_h[2][:, j])
        floor = ROUND_OFF * max(1.0, _largest(at_h[0][:, j]))
        exact = not (d_h > floor or d_h2 > floor)  # differences of round-off only
        order = math.nan if exact else _order(d_h, d_h2)
        signals.append(
            Signal(
                name,
                base.units.get(name, ""),
                d_h,
                d_h2,
                order,
                d_h if exact else _richardson(d_h, order),
                _largest(base.data[:, j] - tables[3].data[:, j]),
            )
        )
    return {
        "scenario": sc.name,
        "controller": sc.controller,
        "step_size": h,
        "algorithm": algorithm,
        "other_algorithm": other,
        "stop_time": sc.stop_time,
        "signals": [s.__dict__ for s in signals],
    }


def _largest(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(np.max(np.abs(finite))) if finite.size else math.nan


def _order(d_h: float, d_h2: float) -> float:
    if d_h2 == 0.0:
        return math.inf
    return math.log2(d_h / d_h2) if d_h > 0 else -math.inf


def _richardson(d_h: float, order: float) -> float:
    if order <= 0 or math.isinf(order):
        return d_h  # not converging (yet): the difference itself, no bound
    return d_h / (1.0 - 2.0**-order)


def signals(found: dict[str, Any]) -> list[Signal]:
    """The :class:`Signal` rows of a :func:`measure` result."""
    return [Signal(**s) for s in found["signals"]]


def chosen(found: dict[str, Any], names: Sequence[str] | None) -> list[Signal]:
    """The signals ``names`` (default: all) of a :func:`measure` result; an unknown name is
    an :class:`InputError`."""
    rows = signals(found)
    if not names:
        return rows
    known = {s.name: s for s in rows}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise InputError(
            f"--signals: {unknown[0]!r} is not a recorded signal of {found['scenario']} "
            f"(it has: {', '.join(list(known)[:12])} ...)"
        )
    return [known[n] for n in names]


def verdict(found: dict[str, Any], tol: float | None, names: Sequence[str] | None = None) -> str:
    """One line: the observed order, the largest estimated error at h, where, and whether
    every signal (of ``names``) meets ``tol``."""
    judged = chosen(found, names)
    rows = [s for s in judged if math.isfinite(s.error_h)]
    orders = [s.order for s in rows if math.isfinite(s.order) and s.d_h > 0]
    median = float(np.median(orders)) if orders else math.nan
    line = (
        f"h = {found['step_size']!r} s: observed order {median:.2f} (median over "
        f"{len(orders)} signals)"
    )
    if rows:
        worst = max(rows, key=lambda s: s.error_h)
        line += f"; largest estimated error at h {worst.error_h:.3g} {worst.unit} ({worst.name})"
    unbounded = [s.name for s in judged if not s.bounded]
    if unbounded:
        line += f"; not converging at this h: {', '.join(unbounded[:5])}"
    if tol is None:
        return line
    failing = [s.name for s in judged if not s.meets(tol)]
    if not failing:
        return f"{line}: meets --tol {tol!r}"
    return f"{line}: {len(failing)} signals above --tol {tol!r} ({', '.join(failing[:5])})"


def meets(found: dict[str, Any], tol: float, names: Sequence[str] | None = None) -> bool:
    """Whether every signal (of ``names``) has an estimated error at h within ``tol``."""
    return all(s.meets(tol) for s in chosen(found, names))


def table(
    found: dict[str, Any], tol: float | None = None, names: Sequence[str] | None = None
) -> str:
    """The figures as a Markdown table, one row per signal; with ``tol``, whether each
    signal judged (``names``, default all) meets it."""
    judged = set(names) if names else None
    lines = [
        f"| signal | unit | d(h, h/2) | d(h/2, h/4) | order | error at h | "
        f"{found['algorithm']} - {found['other_algorithm']} |" + (" meets tol |" if tol else ""),
        "|---|---|---|---|---|---|---|" + ("---|" if tol else ""),
    ]
    for s in signals(found):
        cells = [
            s.name,
            s.unit,
            f"{s.d_h:.3g}",
            f"{s.d_h2:.3g}",
            "exact" if math.isnan(s.order) else f"{s.order:.2f}",
            f"{s.error_h:.3g}",
            f"{s.coupling:.3g}",
        ]
        if tol:
            if judged is not None and s.name not in judged:
                cells.append("")
            else:
                cells.append("yes" if s.meets(tol) else "**no**")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(found: dict[str, Any], path: Path, tol: float | None = None) -> Path:
    """Per signal: the estimated error at h (log scale, ``tol`` as a line) and the observed
    order (1 marked)."""
    from cosim.tools.plots import plt, save_figure

    rows = [s for s in signals(found) if s.d_h > 0 and math.isfinite(s.error_h)]
    names = [s.name for s in rows]
    fig, (err, order) = plt.subplots(
        1, 2, figsize=(11, max(3.0, 0.22 * len(rows) + 1.2)), sharey=True
    )
    y = np.arange(len(rows))
    err.barh(y, [s.error_h for s in rows], color="tab:blue")
    err.set_xscale("log")
    err.set_yticks(y, names, fontsize=7)
    err.set_xlabel("estimated error at h (Richardson) [signal's unit]")
    if tol:
        err.axvline(tol, color="tab:red", linestyle="--", label=f"--tol {tol:g}")
        err.legend(fontsize="small")
    order.barh(y, [s.order if math.isfinite(s.order) else 0.0 for s in rows], color="tab:gray")
    order.axvline(1.0, color="black", linestyle="--", linewidth=0.8, label="order 1")
    order.set_xlim(0.0, max(2.0, *(s.order for s in rows if math.isfinite(s.order))))
    order.set_xlabel("observed order log2(d(h, h/2) / d(h/2, h/4))")
    order.legend(fontsize="small")
    fig.suptitle(
        f"{found['scenario']}: convergence in the communication step h = {found['step_size']} s"
    )
    fig.tight_layout()
    return save_figure(fig, path)


def orders(found: dict[str, Any], names: Sequence[str] | None = None) -> list[float]:
    """The finite observed orders of the signals ``names`` (default: all that move)."""
    chosen = set(names) if names is not None else None
    return [
        s.order
        for s in signals(found)
        if (chosen is None or s.name in chosen) and s.d_h > 0 and math.isfinite(s.order)
    ]
