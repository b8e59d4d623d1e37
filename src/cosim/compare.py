"""Run one scenario with several controllers; write CSVs, metrics.json and the figures."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from auv.metrics import metrics

from . import api, figures, results
from .errors import CosimError

PAPER = ("backstepping", "hybrid")  # the paper's comparison: only the neuron stage differs
SMC = ("hybrid", "switching")  # adaptive term (26)-(27) against the sign law (25)


def run_all(scenario: str | Path, controllers: tuple[str, ...], out: Path,
            progress=None, **options) -> dict[str, pd.DataFrame]:
    """Run each controller into ``out/<scenario>-<controller>.csv``; return the tables."""
    runs = {}
    name = api.prepare(scenario).name
    for ctrl in controllers:
        try:
            path, _ = api.run_to_csv(scenario, out / f"{name}-{ctrl}.csv", controller=ctrl,
                                     progress=progress(ctrl) if progress else None, **options)
        except CosimError as exc:
            raise type(exc)(f"scenario {name}, controller {ctrl}: {exc}") from None
        runs[ctrl] = pd.read_csv(path)
    return runs


def _clean(value: float):
    return None if isinstance(value, float) and math.isnan(value) else value


def compare(scenario: str | Path, out: Path, controllers: tuple[str, ...] = PAPER,
            progress=None, **options) -> dict[str, dict[str, float]]:
    """Run, then write ``metrics.json`` and the four PNG figures into ``out``."""
    out = Path(out)
    runs = run_all(scenario, controllers, out, progress, **options)
    table = {ctrl: metrics(df) for ctrl, df in runs.items()}
    results.write_text(out / "metrics.json", json.dumps(
        {c: {k: _clean(v) for k, v in m.items()} for c, m in table.items()}, indent=2) + "\n")
    figures.all_figures(runs, out, title=api.prepare(scenario).name)
    return table


def format_table(table: dict[str, dict[str, float]]) -> str:
    """The metrics as a text table: one row per metric, one column per controller."""
    names = list(table)
    keys = list(next(iter(table.values())))
    width = max(len(k) for k in keys)
    lines = [f"{'metric':{width}s} " + " ".join(f"{n:>14s}" for n in names)]
    for key in keys:
        lines.append(f"{key:{width}s} " + " ".join(f"{table[n][key]:14.4g}" for n in names))
    return "\n".join(lines)
