"""Run one scenario with several controllers; write CSVs, metrics.json and the figures."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from cosim import api
from cosim.base.errors import CosimError, InputError, SimulationError
from cosim.base.stop import StopToken
from cosim.config.options import RunOptions, merged
from cosim.run import results
from cosim.run.checks import check_parameters
from cosim.run.results import Interrupted

from . import figures
from .metrics import metrics

PAPER = ("backstepping", "hybrid")  # the paper's comparison: only the neuron stage differs
SMC = ("hybrid", "switching")  # adaptive term (26)-(27) against the sign law (25)


def run_variants(
    scenario: str | Path,
    variants: dict[str, dict],
    out: Path,
    progress=None,
    stop_token: StopToken | None = None,
    options: RunOptions | None = None,
) -> dict[str, pd.DataFrame]:
    """Run the scenario once per ``{label: run options}`` into ``out/<scenario>-<label>.csv``,
    each label's over ``options`` (:class:`~cosim.config.options.RunOptions`).

    A failure names the scenario and the label; the tables are returned in order.
    ``stop_token`` ends the run under way at its next step (:class:`Interrupted`).
    """
    runs = {}
    name = api.scenario_name(scenario)
    given = options if options is not None else RunOptions()
    for label, extra in variants.items():
        clash = [k for k in extra if getattr(given, k) != getattr(RunOptions(), k)]
        if clash:
            raise ValueError(f"variant {label!r} sets {clash[0]!r}, which options sets too")
    for label, extra in variants.items():  # every variant checked before the first runs
        try:
            sc = api.prepare(scenario, merged(options, extra))
            try:
                check_parameters(sc)
            finally:
                api.cleanup(sc)
        except CosimError as exc:
            raise InputError(f"scenario {name}, {label}: {_without(str(exc), name)}") from None
    for label, extra in variants.items():
        try:
            path, _ = api.run_to_csv(
                scenario,
                out / f"{name}-{label}.csv",
                progress=progress(label) if progress else None,
                stop_token=stop_token,
                options=merged(options, extra),
            )
        except Interrupted:
            raise
        except CosimError as exc:
            kind = InputError if isinstance(exc, InputError) else SimulationError
            raise kind(f"scenario {name}, {label}: {_without(str(exc), name)}") from None
        runs[label] = figures.read_run(path)
    return runs


def _without(message: str, name: str) -> str:
    """``message`` without a leading ``scenario NAME: `` (the caller names it already)."""
    prefix = f"scenario {name}: "
    return message[len(prefix) :] if message.startswith(prefix) else message


def run_all(
    scenario: str | Path,
    controllers: tuple[str, ...],
    out: Path,
    progress=None,
    stop_token: StopToken | None = None,
    options: RunOptions | None = None,
) -> dict[str, pd.DataFrame]:
    """Run each controller into ``out/<scenario>-<controller>.csv``; return the tables."""
    variants = {c: {"controller": c} for c in controllers}
    return run_variants(scenario, variants, out, progress, stop_token, options)


def summarize(
    scenario: str | Path, runs: dict[str, pd.DataFrame], out: Path
) -> dict[str, dict[str, float]]:
    """Metrics of each run into ``out/metrics.json``, and the four figures."""
    options = api.metric_options(scenario)
    table = {label: metrics(df, **options) for label, df in runs.items()}
    results.write_text(
        Path(out) / "metrics.json",
        json.dumps({c: results.json_safe_items(m) for c, m in table.items()}, indent=2) + "\n",
    )
    figures.all_figures(runs, out, title=api.scenario_name(scenario))
    return table


def compare(
    scenario: str | Path,
    out: Path,
    controllers: tuple[str, ...] = PAPER,
    progress=None,
    stop_token: StopToken | None = None,
    options: RunOptions | None = None,
) -> dict[str, dict[str, float]]:
    """Run, then write ``metrics.json`` and the four PNG figures into ``out``."""
    runs = run_all(scenario, controllers, Path(out), progress, stop_token, options)
    return summarize(scenario, runs, out)


def compare_plants(
    scenario: str | Path,
    plants: list[Path],
    out: Path,
    progress=None,
    names: dict[str, Path] | None = None,
    stop_token: StopToken | None = None,
    options: RunOptions | None = None,
) -> dict[str, dict[str, float]]:
    """One controller against each plant FMU (labels: the FMU file names); ``names`` maps
    a label to the names map its plant is seen through."""
    labels = [Path(p).stem for p in plants]
    if len(set(labels)) != len(labels):
        raise InputError("compare-plants: give plant FMUs with different file names")
    names = {k.removesuffix(".fmu"): v for k, v in (names or {}).items()}
    unknown = sorted(set(names) - set(labels))
    if unknown:
        raise InputError(
            f"compare-plants: --names {unknown[0]}: no --plant FMU is called {unknown[0]}.fmu "
            f"(plants: {', '.join(labels)})"
        )
    variants = {
        label: {"replace": {"plant": Path(p)}}
        | ({"names": {"plant": names[label]}} if label in names else {})
        for label, p in zip(labels, plants)
    }
    return summarize(
        scenario, run_variants(scenario, variants, Path(out), progress, stop_token, options), out
    )


PLANT_KEYS = (
    "final_position_error",
    "rms_position_error_after",
    "max_position_error_after",
    "peak_T1",
    "peak_T2",
    "peak_T3",
    "peak_T4",
    "fraction_over_limit",
)


def format_table(table: dict[str, dict[str, float]], keys=None) -> str:
    """The metrics as a text table: one row per metric, one column per run."""
    names = list(table)
    keys = list(keys or next(iter(table.values())))
    width = max(len(k) for k in keys)
    lines = [f"{'metric':{width}s} " + " ".join(f"{n:>14s}" for n in names)]
    for key in keys:
        lines.append(f"{key:{width}s} " + " ".join(f"{table[n][key]:14.4g}" for n in names))
    return "\n".join(lines)
