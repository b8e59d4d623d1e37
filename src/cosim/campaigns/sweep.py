"""Running a campaign: serially, on a local process pool or on Dask; resumable, one row
per run.

Each finished run is appended at once to ``DIR/runs.jsonl`` (flushed), so a crash or Ctrl-C
loses no finished run; re-running the campaign into the same folder skips every run whose
input hash is already there. At the end ``DIR/table.csv`` (one row per run, in campaign
order), ``DIR/summary.json`` and ``DIR/metrics.png`` are written atomically. The runs
themselves go through :mod:`cosim.campaigns.executor`.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from cosim import api
from cosim.base import files, plugins, progress
from cosim.base.errors import CosimError, InputError
from cosim.base.stop import StopToken
from cosim.campaigns import criteria
from cosim.campaigns.campaign import MAX_RUNS, Campaign, RunSpec
from cosim.campaigns.executor import Executor
from cosim.campaigns.jobs import Job
from cosim.campaigns.options import SERIAL, EngineOptions
from cosim.campaigns.pages import campaign_page, pareto
from cosim.campaigns.supervisor import TIMED_OUT
from cosim.config import events
from cosim.config.options import RunOptions
from cosim.config.parameters import ParameterSet
from cosim.fmi import fingerprint
from cosim.fmi.versions import is_real
from cosim.run import folders, results
from cosim.run.checks import check_parameters, model_variables


def check(campaign: Campaign) -> dict[str, str]:
    """Every varied parameter exists in its component's FMU as a Real, and every value the
    scenario and the parameter sets give is of the right type; fail before any run. Return
    what the runs depend on (:func:`cosim.fmi.fingerprint.parts`)."""
    found: dict[str, str] = {}
    for controller in dict.fromkeys(
        (campaign.controller, *campaign.controllers, *campaign.baseline.values())
    ):
        sc = api.prepare(
            campaign.scenario,
            RunOptions(
                controller=controller,
                stop=campaign.stop_time,
                parameter_sets=campaign.parameter_sets,
                replace=campaign.replace,
                names=campaign.names,
            ),
        )
        try:
            check_parameters(sc)
            if controller == campaign.controller:
                _check_varied(campaign, sc)
                criteria.check_events(
                    campaign.criteria, {e.name for e in sc.events}, f"campaign {campaign.path}"
                )
                criteria.check_windows(
                    list(campaign.criteria.values()), sc, f"campaign {campaign.path}"
                )
            found.update(fingerprint.parts([sc]))
        finally:
            api.cleanup(sc)
    return found


def noise_events(campaign: Campaign) -> tuple[str, ...]:
    """The scenario's noise events that name no seed: each run of the campaign draws one."""
    sc = api.prepare(
        campaign.scenario, RunOptions(controller=campaign.controller, stop=campaign.stop_time)
    )
    try:
        return tuple(e.name for e in sc.events if e.action == "noise" and e.seed is None)
    finally:
        api.cleanup(sc)


def _check_varied(campaign: Campaign, sc) -> None:
    names = {c.name: c for c in sc.components}
    for key in campaign.vary:
        if key.startswith(f"{events.PREFIX}."):  # an event's field: it must exist
            events.check_field(sc.events, key.partition(".")[2], f"campaign {campaign.path}: vary")
            continue
        comp, _, param = key.partition(".")
        comp = sc.aliases.get(comp, comp)
        if comp not in names:
            raise InputError(
                f"campaign {campaign.path}: vary.{key}: no component {comp!r} in scenario {sc.name}"
            )
        var = model_variables(names[comp]).get(param)
        if var is None or var.causality not in ("parameter", "input") or not is_real(var):
            raise InputError(
                f"campaign {campaign.path}: vary.{key}: "
                f"{names[comp].fmu.name} has no Real parameter {param!r}"
            )


def job(campaign: Campaign, spec: RunSpec, expects: dict[str, str] | None = None) -> Job:
    """The run of ``spec``: the campaign's scenario, its samples as the top layer; it checks
    that what it depends on is still ``expects`` (:func:`check`'s parts)."""
    return Job(
        spec.run_id,
        campaign.scenario,
        spec.controller or campaign.controller,
        campaign.stop_time,
        campaign.parameter_sets,
        spec.inputs,
        "campaign",
        replace=campaign.replace,
        names=campaign.names,
        expects=expects or {},
        criteria=tuple(c for c in campaign.criteria.values() if c.event is not None),
    )


def row_of(campaign: Campaign, spec: RunSpec, ran: dict, stamp: str = "") -> dict:
    """The table row of a finished run: its identity, inputs, metrics, verdict, and the
    fingerprint of what it depended on (``stamp``)."""
    found = {
        k: v for k, v in ran.items() if k not in ("run_id", "error", "error_kind", "wall_time")
    }
    passed = not ran["error"] and campaign.passed(
        {k: math.nan if v is None else v for k, v in found.items()},
        criteria.not_judged_columns(ran.get("not_judged")),
    )
    return {
        "run_id": spec.run_id,
        "index": spec.index,
        "label": spec.label,
        "controller": spec.controller or campaign.controller or "",
        **spec.inputs,
        **found,
        "passed": passed,
        "error": ran["error"],
        "error_kind": ran["error_kind"],
        "wall_time": ran["wall_time"],
        "run_timeout": campaign.run_timeout,
        "fingerprint": stamp,
    }


def decided_by_timeout(row: dict, now: float | None) -> bool:
    """Whether ``row`` timed out under another timeout than ``now`` (this sweep's), or
    one an older version did not record: then it runs again. A run that finished is kept
    whatever the timeout now (it guards against hangs; it is not a criterion)."""
    timed_out = row.get("error_kind") == "run" and TIMED_OUT in str(row.get("error", ""))
    return timed_out and ("run_timeout" not in row or row["run_timeout"] != now)


FINGERPRINT = "fingerprint.json"


def _resumable(
    done: dict[str, dict],
    specs: list[RunSpec],
    stamp: str,
    depends: dict[str, str],
    known: dict[str, dict[str, str]],
    out: Path,
    rerun_changed: bool,
    run_timeout: float | None = None,
) -> tuple[int, int, int, int]:
    """Drop from ``done`` what must run again; return (kept, retried, changed, timed)
    counts.

    A finished run made with other inputs (another fingerprint) is refused unless
    ``rerun_changed``; a run that could not run there is retried, and so is one whose
    outcome another ``run_timeout`` decided (:func:`decided_by_timeout`).
    """
    wanted = {s.run_id for s in specs}
    changed = [r for r, row in done.items() if r in wanted and row.get("fingerprint") != stamp]
    if changed and not rerun_changed:
        before = known.get(str(done[changed[0]].get("fingerprint")), {})
        what = fingerprint.changes(before, depends) if before else []
        why = "; ".join(what) or "they carry no fingerprint of theirs (an older version)"
        raise InputError(
            f"{out}: {len(changed)} finished runs were made with other inputs "
            f"({why}): rerun them with --rerun-changed, or use another folder"
        )
    retried = [
        r
        for r, row in done.items()
        if r in wanted and r not in changed and row.get("error_kind") == "environment"
    ]
    redone = {*changed, *retried}  # a set: a campaign has up to 100,000 runs
    timed = [
        r
        for r, row in done.items()
        if r in wanted and r not in redone and decided_by_timeout(row, run_timeout)
    ]
    for run_id in (*changed, *retried, *timed):
        del done[run_id]
    kept = sum(1 for r in done if r in wanted)
    return kept, len(retried), len(changed), len(timed)


def _read_parts(path: Path) -> dict[str, dict[str, str]]:
    """The parts of every fingerprint the folder's rows were made with, by fingerprint."""
    if not path.exists():
        return {}
    try:
        found = json.loads(files.read_bounded(path, "text", "fingerprints", pipes=False))
    except (ValueError, RecursionError):
        return {}
    if not isinstance(found, dict):
        return {}
    return {k: v for k, v in found.items() if isinstance(v, dict)}


def _finished(log: Path) -> dict[str, dict]:
    """The rows of ``runs.jsonl`` by run id; a line that is not a whole row (cut by a crash,
    edited by hand) is skipped: that run runs again."""
    done: dict[str, dict] = {}
    if log.exists() and not log.is_file():
        raise InputError(f"{log} is not a file: use another --out")
    if log.is_file():
        raw = files.read_bounded(log, "result", "runs log", pipes=False)
        text = raw.decode("utf-8", errors="replace")
        for line in text.splitlines():
            try:
                row = json.loads(line)
            except (json.JSONDecodeError, RecursionError):
                continue
            if (
                isinstance(row, dict)
                and isinstance(row.get("run_id"), str)
                and isinstance(row.get("passed"), bool)
            ):
                done[row["run_id"]] = row
    return done


def _progress(total: int):
    start = time.perf_counter()

    def show(done: int, failed: int, skipped: int) -> None:
        ran = done - skipped
        elapsed = time.perf_counter() - start
        eta = f", ETA {elapsed / ran * (total - done):.0f} s" if ran else ""
        progress.show(f"sweep [{done}/{total}] failures {failed}{eta}", last=done == total)

    return show


def _specs(campaign: Campaign, stop_token: StopToken | None) -> list[RunSpec]:
    """The campaign's runs, made one by one so that an interrupt ends it at once."""
    specs = []
    for spec in campaign.iter_specs():
        specs.append(spec)
        if stop_token and len(specs) % 1000 == 0:
            raise CosimError(
                f"campaign interrupted while its {campaign.count()} runs were being made: "
                "nothing ran"
            )
    return specs


def run(
    campaign: Campaign,
    out: Path,
    engine: EngineOptions = SERIAL,
    parameter_sets: Sequence[ParameterSet] = (),
    stop_token: StopToken | None = None,
    rerun_changed: bool = False,
    max_runs: int = MAX_RUNS,
    table_format: str = "csv",
) -> pd.DataFrame:
    """Run (or resume) the campaign into ``out``; return the table, one row per run
    (written as ``table.csv``, or ``table.parquet`` with ``table_format="parquet"``).

    ``engine`` (:class:`~cosim.campaigns.options.EngineOptions`): serial (``workers == 1``),
    a local process pool (``workers > 1``), or Dask (``dask="local"`` for a LocalCluster of
    ``workers`` processes, or ``scheduler``); its ``run_timeout`` over the campaign's.
    ``parameter_sets`` (``--parameters``, ``--set``) apply to every run, under the samples.
    Once ``stop_token`` is set the campaign ends after the runs under way, keeping every finished
    one.

    Resuming keeps the finished runs made with the same inputs (:mod:`cosim.fmi.fingerprint`):
    runs made with another scenario content, other FMUs or another engine version are
    refused, naming what changed, unless ``rerun_changed``; runs that could not run here
    (``error_kind`` environment: a file unreadable, a full disk) are run again.
    """
    if parameter_sets:
        campaign = replace(campaign, parameter_sets=(*campaign.parameter_sets, *parameter_sets))
    if engine.run_timeout is not None:
        campaign = replace(campaign, run_timeout=engine.run_timeout)
    campaign = replace(campaign, noise_events=noise_events(campaign))
    if campaign.count() > max_runs:
        raise InputError(
            f"campaign {campaign.path} has {campaign.count()} runs, more than "
            f"{max_runs}: give --max-runs {campaign.count()} to run them"
        )
    depends = check(campaign)
    stamp = fingerprint.combined(depends)
    with folders.owned(out, "sweep") as out:
        log = out / "runs.jsonl"
        specs = _specs(campaign, stop_token)
        done = _finished(log)
        try:
            if log.is_file() and not files.ends_with_newline(log):
                with open(log, "a", encoding="utf-8") as handle:  # end a line cut by a crash
                    handle.write("\n")
        except OSError as exc:
            raise InputError(f"cannot write {log}: {exc.strerror or exc}") from None
        resuming = bool(done)
        known = _read_parts(out / FINGERPRINT)
        kept, retried, changed, timed = _resumable(
            done, specs, stamp, depends, known, out, rerun_changed, campaign.run_timeout
        )
        known[stamp] = depends  # every stamp's parts: a later resume names what changed
        results.write_text(out / FINGERPRINT, json.dumps(known, indent=1, sort_keys=True) + "\n")
        if resuming and not engine.quiet:
            sys.stderr.write(
                f"sweep: {kept} finished runs kept, {retried} retried (could not run "
                f"there), {changed} rerun (made with other inputs)\n"
            )
        if timed:
            now = f"{campaign.run_timeout:g} s" if campaign.run_timeout else "none"
            sys.stderr.write(
                f"sweep: {timed} runs rerun: another run_timeout decided them (now {now})\n"
            )
        todo = {s.run_id: s for s in specs if s.run_id not in done}
        show = (lambda *a: None) if engine.quiet else _progress(len(specs))
        wanted = {s.run_id for s in specs}
        failed = sum(1 for r, row in done.items() if r in wanted and not row["passed"])
        count = len(specs) - len(todo)
        with (
            Executor(
                engine.workers, engine.dask, engine.scheduler, stop_token, campaign.run_timeout
            ) as executor,
            open(log, "a", encoding="utf-8") as handle,
            contextlib.closing(
                executor.map([job(campaign, s, depends) for s in todo.values()])
            ) as runs,
        ):
            for ran in runs:
                row = row_of(campaign, todo[ran["run_id"]], ran, stamp)
                try:
                    handle.write(json.dumps(row) + "\n")
                    handle.flush()
                    os.fsync(handle.fileno())
                except OSError as exc:  # a full disk: the rows written so far are kept
                    raise CosimError(
                        f"cannot write {log}: {exc.strerror or exc}; the {count} finished runs "
                        "before it are kept: run it again into the same folder to resume"
                    ) from None
                done[row["run_id"]] = row
                failed += 0 if row["passed"] else 1
                count += 1
                show(count, failed, len(specs) - len(todo))
        if executor.stop:
            raise CosimError(
                f"campaign interrupted: {count} of {len(specs)} runs are in {log}; "
                "run it again into the same folder to resume"
            )
        rows = [dict(done[s.run_id]) for s in specs]
        for row in rows:  # criteria may have changed since a resumed run was recorded
            row["passed"] = not row.get("error") and campaign.passed(
                {
                    k: math.nan if v is None else v
                    for k, v in row.items()
                    if isinstance(v, int | float | type(None))
                },
                criteria.not_judged_columns(row.get("not_judged")),
            )
        table = pd.DataFrame(rows)
        results.write_table(out / "table", table, table_format)
        results.write_text(out / "summary.json", json.dumps(summary(table), indent=2) + "\n")
        plot(table, out / "metrics.png")
        campaign_page(table, out / "index.html", f"campaign {campaign.path.stem}")
        return table


def read_table(out: Path) -> pd.DataFrame:
    """The table of the finished campaign in folder ``out`` (``table.csv`` or
    ``table.parquet``), read with the result bound; InputError if it has none."""
    out = Path(out)
    for name in ("table.csv", "table.parquet"):
        path = out / name
        if path.is_file():
            with files.open_bounded(path, "result", "campaign table") as handle:
                try:
                    if name.endswith(".csv"):
                        return pd.read_csv(handle)
                    return pd.read_parquet(handle)
                except (ValueError, OSError, ImportError, pd.errors.ParserError) as exc:
                    raise InputError(f"campaign table {path} cannot be read: {exc}") from None
    raise InputError(f"{out}: no finished campaign there (no table.csv or table.parquet)")


def summary(table: pd.DataFrame) -> dict:
    """Pass rate and the worst runs (largest value of the registered error metric: the first
    of a metric set's ``pareto`` pair)."""
    runs = table[table.label == "run"]
    key = plugins.registry().error_metric() or ""
    worst = (
        runs.sort_values(key, ascending=False, na_position="first").head(5)
        if len(runs) and key in runs
        else runs.head(5)
    )
    return {
        "runs": int(len(runs)),
        "passed": int(runs.passed.sum()),
        "pass_rate": float(runs.passed.mean()) if len(runs) else math.nan,
        "failed_with_error": int((runs.error.fillna("") != "").sum()),
        "worst": [
            {
                "run_id": r.run_id,
                "index": int(r["index"]),
                key: results.json_number(r.get(key)),
                "error": r.error,
            }
            for _, r in worst.iterrows()
        ],
    }


def plot(table: pd.DataFrame, path: Path) -> Path:
    """Histograms of the registered headline metrics (passed runs green, failed red,
    stacked), and the registered (error, cost) pair against each other with its Pareto front
    (:class:`cosim.base.plugins.MetricSet`)."""
    from cosim.tools.plots import plt, save_figure

    registry = plugins.registry()
    units = registry.metric_units()
    runs = table[table.label == "run"]
    keys = [k for s in registry.metric_sets for k in s.histograms if k in table]
    pair = next(
        (s.pareto for s in registry.metric_sets if s.pareto and all(k in table for k in s.pareto)),
        None,
    )
    fig, axes = plt.subplots(1, len(keys) + 1, figsize=(4 * (len(keys) + 1), 3.6), squeeze=False)
    panels = list(axes[0])
    passed = runs.passed.astype(bool)
    for ax, key in zip(panels, keys):
        values = pd.to_numeric(runs[key], errors="coerce")
        finite = np.isfinite(values)
        groups = [values[finite & passed], values[finite & ~passed]]
        colors = dict(color=["tab:green", "tab:red"], label=["passed", "failed"], alpha=0.8)
        try:
            ax.hist(groups, bins=20, stacked=True, **colors)
        except ValueError:  # values so large that 20 bins around them are not finite-sized
            lo, hi = float(values[finite].min()), float(values[finite].max())
            span = 0.01 * max(abs(lo), abs(hi))
            ax.hist(groups, bins=[lo - span, hi + span], stacked=True, **colors)
        ax.ticklabel_format(axis="x", useOffset=False)
        ax.locator_params(axis="x", nbins=4)
        ax.tick_params(axis="x", labelrotation=20)
        ax.set_xlabel(f"{key} [{units.get(key, '1')}]")
        ax.set_ylabel("runs")
    if keys:
        panels[0].legend(fontsize="small")
    ax = panels[-1]
    if pair is not None:
        x, y = pair
        ok = passed
        ax.scatter(runs[x][ok], runs[y][ok], s=12, color="tab:green", label="passed")
        ax.scatter(runs[x][~ok], runs[y][~ok], s=12, color="tab:red", label="failed")
        front = pareto(runs, x, y)
        ax.plot(front[x], front[y], color="black", linewidth=1, label="Pareto front")
        for _, base in table[table.label != "run"].iterrows():
            ax.scatter([base[x]], [base[y]], marker="*", s=120, color="tab:blue", label=base.label)
        ax.set_xlabel(f"{x} [{units.get(x, '1')}]")
        ax.set_ylabel(f"{y} [{units.get(y, '1')}]")
        ax.legend(fontsize="small")
    fig.tight_layout()
    return save_figure(fig, path)
