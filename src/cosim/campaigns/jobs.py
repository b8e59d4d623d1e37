"""One run of a campaign or a tune: a :class:`Job` in, a row of metrics out
(:func:`evaluate`). A failing or diverging run is a row with its message, never an
exception.

Every process that runs jobs (each local worker, each Dask worker) keeps one
:class:`~cosim.fmi.pool.InstancePool` per thread: the FMUs are extracted and instantiated once
and reset (``fmi2Reset``) between runs, below the executor's temporary folder.
"""

from __future__ import annotations

import atexit
import shutil
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from cosim import api
from cosim.base import plugins
from cosim.base.errors import CosimError, ResourceError
from cosim.base.stop import StopToken
from cosim.campaigns.criteria import Criterion, measured, unjudged
from cosim.config.options import RunOptions
from cosim.config.parameters import ParameterSet, ParameterValue
from cosim.config.scenario import Scenario
from cosim.fmi import fingerprint
from cosim.fmi.pool import InstancePool
from cosim.run import results
from cosim.run.master import Master
from cosim.run.results import Interrupted

_LOCAL = threading.local()  # one pool per thread: a Dask worker may run several threads


@dataclass(frozen=True)
class Job:
    """One run: the scenario with ``parameter_sets`` applied, then ``inputs``
    (``component.parameter`` -> value) as the top layer, recorded as ``layer``."""

    run_id: str
    scenario: Path | str
    controller: str | None = None
    stop_time: float | None = None
    parameter_sets: tuple[ParameterSet, ...] = ()
    inputs: Mapping[str, ParameterValue] = field(default_factory=dict)
    layer: str = "sample"
    replace: dict[str, Path] = field(default_factory=dict)  # role -> FMU (--replace)
    names: dict[str, Path] = field(default_factory=dict)  # role -> names map (--names)
    #: what the run must depend on (cosim.fmi.fingerprint.parts), checked before it runs
    expects: Mapping[str, str] = field(default_factory=dict)
    #: criteria tied to the run's events: their values join the row (cosim.campaigns.criteria)
    criteria: tuple[Criterion, ...] = ()

    def prepare(self):
        """The scenario of this run, every layer applied (check it before running)."""
        return api.prepare(
            self.scenario,
            RunOptions(
                controller=self.controller,
                stop=self.stop_time,
                replace=self.replace,
                names=self.names,
                parameter_sets=(*self.parameter_sets, ParameterSet(dict(self.inputs), self.layer)),
            ),
        )


def process_pool(root: str | None) -> InstancePool:
    """This thread's instance pool, extracting below ``root`` if that folder is here."""
    pool = getattr(_LOCAL, "pool", None)
    if pool is not None and not pool.root.is_dir():  # its campaign ended, removed the folder
        _close_pool()
        pool = None
    if pool is None:
        local = root is not None and Path(root).is_dir()
        pool = _LOCAL.pool = InstancePool(Path(root) if root is not None and local else None)
        if not local:  # a Dask worker on another machine: nobody else removes its folder
            atexit.register(shutil.rmtree, pool.root, True)
    return pool


def _close_pool() -> None:
    pool = getattr(_LOCAL, "pool", None)
    _LOCAL.pool = None
    if pool is not None:
        pool.close()


def evaluate(job: Job, root: str | None = None, stop_token: StopToken | None = None) -> dict:
    """Run ``job``; return ``run_id``, its metrics (every registered one,
    :mod:`cosim.base.plugins`), ``error`` (empty when it ran), ``error_kind`` and ``wall_time``
    [s]. NaN metrics are None.

    ``error_kind`` is ``"run"`` when the run itself failed (an FMU error, a divergence: a
    result of its inputs) and ``"environment"`` when it could not run here (a file that
    cannot be read or written, a full disk, no memory): that says nothing of its inputs.

    The FMU instances come from this process's pool, extracted below ``root`` if that
    folder exists here (else below the system's temporary folder).
    """
    return evaluate_prepared(
        job.run_id, job.prepare, root, stop_token, lambda sc: check_expected(job, sc), job.criteria
    )


def check_expected(job: Job, sc: Scenario) -> None:
    """Raise a :class:`ResourceError` naming what differs if the prepared scenario ``sc``
    no longer depends on what ``job`` expects (edited or rebuilt while the campaign ran)."""
    if job.expects:
        now = fingerprint.parts([sc])
        changed = fingerprint.changes({k: job.expects.get(k, "") for k in now}, now)
        if changed:
            raise ResourceError(f"inputs changed during the campaign: {'; '.join(changed)}")


def evaluate_prepared(
    run_id: str,
    prepare: Callable[[], Scenario],
    root: str | None = None,
    stop_token: StopToken | None = None,
    check: Callable[[Scenario], None] | None = None,
    criteria: tuple[Criterion, ...] = (),
) -> dict:
    """:func:`evaluate` of the scenario ``prepare`` returns (``check`` looks at it first;
    the values of ``criteria`` tied to events join the metrics)."""
    row: dict = {"run_id": run_id}
    start = time.perf_counter()
    sc = None
    try:
        sc = prepare()
        if check is not None:
            check(sc)
        result = Master(sc, process_pool(root)).run(stop_token=stop_token)
        table = result.to_dataframe()
        row.update(plugins.registry().metrics(table, sc.metric_options))
        ended = result.metadata.get("ended_early")
        times = {e.name: e.at for e in sc.events}
        if criteria:
            row.update(measured(criteria, table, sc.metric_options, times))
        if ended is not None:  # the run ended normally, asked by an FMU, before its stop time
            row["ended_early"] = f"{ended['component']} at t = {ended['time']!r}"
            reasons = unjudged(criteria, times, float(ended["time"]))
            if reasons:  # no value of a window cut short: it would read as a measurement
                row.update(dict.fromkeys(reasons, None))
                row["not_judged"] = "; ".join(f"{c}: {why}" for c, why in reasons.items())
        row["error"] = row["error_kind"] = ""
    except Interrupted:
        raise  # not a result: the run reruns when the campaign resumes
    except Exception as exc:  # an FMU or numeric failure must not stop the campaign
        row = failure_row(run_id, exc)
    finally:
        if sc is not None:
            api.cleanup(sc)
    row["wall_time"] = time.perf_counter() - start
    return results.json_safe_items(row)


def failure_row(run_id: str, exc: Exception) -> dict:
    """The row of a run that raised ``exc``: ``environment`` when it could not run here
    (a :class:`ResourceError`, an ``OSError``, no memory), else ``run``."""
    if isinstance(exc, CosimError):
        error, environment = str(exc), isinstance(exc, ResourceError)
    else:
        error = f"{type(exc).__name__}: {exc}"
        environment = isinstance(exc, OSError | MemoryError)
    return {
        "run_id": run_id,
        "error": error,
        "error_kind": "environment" if environment else "run",
        "wall_time": 0.0,
    }
