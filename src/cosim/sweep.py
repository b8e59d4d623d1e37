"""Running a campaign: serially or on a local process pool, resumable, one row per run.

Each finished run is appended at once to ``DIR/runs.jsonl`` (flushed), so a crash or Ctrl-C
loses no finished run; re-running the campaign into the same folder skips every run whose
input hash is already there. At the end ``DIR/table.csv`` (one row per run, in campaign
order), ``DIR/summary.json`` and ``DIR/metrics.png`` are written atomically.

Every process that runs campaign runs (this one, each pool worker, each Dask worker) keeps
one :class:`~cosim.master.InstancePool`: the FMUs are extracted and instantiated once and
reset (``fmi2Reset``) between runs. The extraction folders live below one temporary folder
of this process, removed at the end, also when the pool's workers are terminated.
"""

from __future__ import annotations

import atexit
import json
import math
import multiprocessing
import os
import shutil
import sys
import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path

import pandas as pd
from fmpy import read_model_description

from . import api, results
from .campaign import Campaign, RunSpec
from .claims import peak_thrust
from .errors import CosimError, InputError
from .master import INTERRUPT, InstancePool, Interrupted, Master

WALL_CLOCK = ("wall_time",)
_LOCAL = threading.local()  # one pool per thread: a Dask worker may run several threads


def _pool(root: str | None) -> InstancePool:
    """This thread's instance pool, extracting below ``root`` if that folder is here."""
    pool = getattr(_LOCAL, "pool", None)
    if pool is not None and not pool.root.is_dir():  # its campaign ended, removed the folder
        _close_pool()
        pool = None
    if pool is None:
        local = root is not None and Path(root).is_dir()
        pool = _LOCAL.pool = InstancePool(Path(root) if local else None)
        if not local:  # a Dask worker on another machine: nobody else removes its folder
            atexit.register(shutil.rmtree, pool.root, True)
    return pool


def _close_pool() -> None:
    pool = getattr(_LOCAL, "pool", None)
    _LOCAL.pool = None
    if pool is not None:
        pool.close()


def check(campaign: Campaign) -> None:
    """Every varied parameter exists in its component's FMU; fail before any run."""
    sc = api.prepare(campaign.scenario, controller=campaign.controller, stop=campaign.stop_time)
    for controller in campaign.baseline.values():
        api.prepare(campaign.scenario, controller=controller, stop=campaign.stop_time)
    names = {c.name: c for c in sc.components}
    for key in campaign.vary:
        comp, _, param = key.partition(".")
        if comp not in names:
            raise InputError(f"campaign {campaign.path}: vary.{key}: no component {comp!r} in "
                             f"scenario {sc.name}")
        if not names[comp].fmu.is_file():
            raise InputError(f"FMU {names[comp].fmu} not found: run python build.py")
        try:
            variables = {v.name: v for v in read_model_description(
                str(names[comp].fmu), validate=False).modelVariables}
        except Exception as exc:  # fmpy raises plain Exceptions for broken archives
            raise InputError(f"FMU {names[comp].fmu} is not a readable FMU: {exc}") from None
        var = variables.get(param)
        if var is None or var.causality not in ("parameter", "input") or var.type != "Real":
            raise InputError(f"campaign {campaign.path}: vary.{key}: "
                             f"{names[comp].fmu.name} has no Real parameter {param!r}")


def run_one(campaign: Campaign, spec: RunSpec, root: str | None = None) -> dict:
    """Run one spec; a failure becomes a row with its message, never an exception.

    The FMU instances come from this process's pool, extracted below ``root`` if that
    folder exists here (else below the system's temporary folder).
    """
    from auv.metrics import metrics

    row: dict = {"run_id": spec.run_id, "index": spec.index, "label": spec.label,
                 "controller": spec.controller or campaign.controller or "", **spec.inputs}
    start = time.perf_counter()
    sc = None
    try:
        sc = api.prepare(campaign.scenario, controller=spec.controller or campaign.controller,
                         stop=campaign.stop_time)
        overrides: dict[str, dict] = {}
        for key, value in spec.inputs.items():
            comp, _, param = key.partition(".")
            overrides.setdefault(comp, {})[param] = value
        varied = replace(sc, components=tuple(
            replace(c, parameters={**c.parameters, **overrides.get(c.name, {})})
            for c in sc.components))
        found = metrics(Master(varied, _pool(root)).run().to_dataframe())
        found["peak_thrust"] = peak_thrust(found)
        row.update(found)
        row["passed"] = campaign.passed(found)
        row["error"] = ""
    except Interrupted:
        raise  # not a result: the run reruns when the campaign resumes
    except CosimError as exc:
        row.update(passed=False, error=str(exc))
    except Exception as exc:  # an FMU or numeric failure must not stop the campaign
        row.update(passed=False, error=f"{type(exc).__name__}: {exc}")
    finally:
        if sc is not None:
            api.cleanup(sc)
    row["wall_time"] = time.perf_counter() - start
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()}


def _worker(args):
    return run_one(*args)


def _ignore_sigint() -> None:
    """Pool workers leave Ctrl-C (sent to the whole process group) to the parent, which
    stops the campaign; a KeyboardInterrupt inside an FMU would become fmi2Fatal."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _finished(log: Path) -> dict[str, dict]:
    done = {}
    if log.is_file():
        for line in log.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:  # a line cut by a crash: that run reruns
                continue
            done[row["run_id"]] = row
    return done


def _progress(total: int):
    start = time.perf_counter()
    tty = sys.stderr.isatty()

    def show(done: int, failed: int, skipped: int) -> None:
        ran = done - skipped
        elapsed = time.perf_counter() - start
        eta = elapsed / ran * (total - done) if ran else math.nan
        text = (f"sweep [{done}/{total}] failures {failed}, "
                f"ETA {eta:.0f} s" if math.isfinite(eta) else f"sweep [{done}/{total}] "
                f"failures {failed}")
        sys.stderr.write(("\r" if tty else "") + text + ("" if tty else "\n"))
        if tty and done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def _dask_client(dask: str | None, scheduler: str | None, workers: int):
    """A Dask client: a LocalCluster (``dask == "local"``) or the scheduler at an address."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError("Dask is not installed: python -m pip install 'dask[distributed]'") \
            from None
    if scheduler:
        try:
            return Client(scheduler, timeout="5s"), None
        except (OSError, TimeoutError) as exc:
            raise InputError(f"Dask scheduler {scheduler} unreachable: {exc}") from None
    cluster = LocalCluster(n_workers=max(workers, 1), threads_per_worker=1, processes=True,
                           dashboard_address=None)
    return Client(cluster), cluster


def run(campaign: Campaign, out: Path, workers: int = 1, quiet: bool = False,
        dask: str | None = None, scheduler: str | None = None) -> pd.DataFrame:
    """Run (or resume) the campaign into ``out``; return the table, one row per run.

    Engines: serial (``workers == 1``), a local process pool (``workers > 1``), or Dask
    (``dask="local"`` for a LocalCluster of ``workers`` processes, or ``scheduler``).
    """
    check(campaign)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"output {out} is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot write {out}: {exc.strerror or exc}") from None
    log = out / "runs.jsonl"
    specs = campaign.specs()
    done = _finished(log)
    if log.is_file() and log.stat().st_size and not log.read_bytes().endswith(b"\n"):
        with open(log, "a", encoding="utf-8") as handle:  # end a line cut by a crash
            handle.write("\n")
    client = cluster = None
    if dask or scheduler:
        client, cluster = _dask_client(dask, scheduler, workers)
    todo = [s for s in specs if s.run_id not in done]
    show = (lambda *a: None) if quiet else _progress(len(specs))
    failed = sum(1 for r in done.values() if not r["passed"])
    count = len(specs) - len(todo)
    with open(log, "a", encoding="utf-8") as handle:
        root = tempfile.mkdtemp(prefix="cosim-sweep-")
        def record(row: dict) -> None:
            nonlocal failed, count
            handle.write(json.dumps(row) + "\n")
            handle.flush()
            os.fsync(handle.fileno())
            done[row["run_id"]] = row
            failed += 0 if row["passed"] else 1
            count += 1
            show(count, failed, len(specs) - len(todo))

        try:
            _dispatch(record, campaign, todo, root, workers, client, cluster)
        except Interrupted:
            pass  # the run under way in this process: it reruns on resume
        finally:
            shutil.rmtree(root, ignore_errors=True)
    if INTERRUPT:
        raise CosimError(f"campaign interrupted: {count} of {len(specs)} runs are in {log}; "
                         "run it again into the same folder to resume")
    rows = [dict(done[s.run_id]) for s in specs]
    for row in rows:  # criteria may have changed since a resumed run was recorded
        row["passed"] = not row.get("error") and campaign.passed(
            {k: math.nan if v is None else v for k, v in row.items()
             if isinstance(v, int | float | type(None))})
    table = pd.DataFrame(rows)
    results.write_text(out / "table.csv", table.to_csv(index=False, float_format="%.17g"))
    results.write_text(out / "summary.json", json.dumps(summary(table), indent=2) + "\n")
    plot(table, out / "metrics.png")
    return table


def _dispatch(record, campaign: Campaign, todo: list[RunSpec], root: str, workers: int,
              client, cluster) -> None:
    """Run ``todo`` serially, on a local process pool, or on Dask; ``record`` each row."""
    if client is not None:
        from distributed import as_completed

        try:
            futures = client.map(run_one, [campaign] * len(todo), todo, [root] * len(todo),
                                 pure=False)
            for future in as_completed(futures):
                record(future.result())
                if INTERRUPT:
                    client.cancel(futures)
                    break
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    elif workers <= 1:
        try:
            for spec in todo:
                record(run_one(campaign, spec, root))
                if INTERRUPT:
                    break
        finally:
            _close_pool()
    elif todo:
        pool = multiprocessing.get_context("spawn").Pool(workers, initializer=_ignore_sigint)
        try:
            for row in pool.imap_unordered(_worker, [(campaign, s, root) for s in todo]):
                record(row)
                if INTERRUPT:
                    break
        finally:
            # terminate, not close: pythonfmu's interpreter teardown can crash at exit
            pool.terminate()
            pool.join()


def summary(table: pd.DataFrame) -> dict:
    """Pass rate and the worst runs (largest RMS error after the settling window)."""
    runs = table[table.label == "run"]
    key = "rms_position_error_after"
    worst = runs.sort_values(key, ascending=False, na_position="first").head(5) \
        if len(runs) and key in runs else runs.head(5)
    return {
        "runs": int(len(runs)),
        "passed": int(runs.passed.sum()),
        "pass_rate": float(runs.passed.mean()) if len(runs) else math.nan,
        "failed_with_error": int((runs.error.fillna("") != "").sum()),
        "worst": [{"run_id": r.run_id, "index": int(r["index"]),
                   key: _plain(r.get(key)),
                   "error": r.error} for _, r in worst.iterrows()],
    }


def _plain(value):
    return None if value is None or (isinstance(value, float) and math.isnan(value)) else float(
        value)


def plot(table: pd.DataFrame, path: Path) -> Path:
    """Histograms of the main metrics, and RMS error against peak thrust (Pareto view)."""
    from .figures import plt, save_figure

    runs = table[table.label == "run"]
    keys = [k for k in ("rms_position_error_after", "peak_thrust", "final_position_error",
                        "fraction_over_limit") if k in table]
    fig, axes = plt.subplots(1, len(keys) + 1, figsize=(4 * (len(keys) + 1), 3.6),
                             squeeze=False)
    axes = list(axes[0])
    units = {"rms_position_error_after": "m", "final_position_error": "m",
             "peak_thrust": "1", "fraction_over_limit": "1"}
    for ax, key in zip(axes, keys):
        values = pd.to_numeric(runs[key], errors="coerce").dropna()
        ax.hist(values, bins=20, color="tab:red", alpha=0.8)
        ax.ticklabel_format(axis="x", useOffset=False)
        ax.locator_params(axis="x", nbins=4)
        ax.tick_params(axis="x", labelrotation=20)
        ax.set_xlabel(f"{key} [{units[key]}]")
        ax.set_ylabel("runs")
    ax = axes[-1]
    if "peak_thrust" in table and "rms_position_error_after" in table:
        ok = runs.passed.astype(bool)
        ax.scatter(runs.rms_position_error_after[ok], runs.peak_thrust[ok], s=12,
                   color="tab:red", label="passed")
        ax.scatter(runs.rms_position_error_after[~ok], runs.peak_thrust[~ok], s=12,
                   color="gray", label="failed")
        front = pareto(runs)
        ax.plot(front.rms_position_error_after, front.peak_thrust, color="black",
                linewidth=1, label="Pareto front")
        for _, base in table[table.label != "run"].iterrows():
            ax.scatter([base.rms_position_error_after], [base.peak_thrust], marker="*", s=120,
                       color="tab:blue", label=base.label)
        ax.set_xlabel("RMS position error after 20 s [m]")
        ax.set_ylabel("peak demanded |T| [1]")
        ax.legend(fontsize="small")
    fig.tight_layout()
    return save_figure(fig, path)


def pareto(runs: pd.DataFrame) -> pd.DataFrame:
    """Runs not dominated in (RMS error, peak thrust), both minimized, sorted by error."""
    data = runs.dropna(subset=["rms_position_error_after", "peak_thrust"]).sort_values(
        ["rms_position_error_after", "peak_thrust"])
    keep, best = [], math.inf
    for i, row in data.iterrows():
        if row.peak_thrust < best:
            keep.append(i)
            best = row.peak_thrust
    return data.loc[keep]
