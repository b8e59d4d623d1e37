"""Where the runs of a campaign or a tune run: here, on a local process pool, or on Dask.

The interface is narrow: a :class:`Job` (scenario, controller, parameter sets, sampled
inputs) in, a row of metrics out (:func:`evaluate`). A failing or diverging run is a row
with its message, never an exception.

Every process that runs jobs (this one, each pool worker, each Dask worker) keeps one
:class:`~cosim.pool.InstancePool` per thread: the FMUs are extracted and instantiated
once and reset (``fmi2Reset``) between runs. The extraction folders live below one
temporary folder of this process, removed when the executor closes, also when the pool's
workers are terminated.
"""

from __future__ import annotations

import atexit
import fcntl
import os
import shutil
import stat
import tempfile
import threading
import time
from collections.abc import Generator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import api, plugins, results
from .errors import CosimError, InputError, ResourceError
from .master import Master
from .parameters import ParameterSet, ParameterValue
from .pool import InstancePool
from .results import Interrupted
from .stop import StopToken
from .supervisor import Supervisor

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

    def prepare(self):
        """The scenario of this run, every layer applied (check it before running)."""
        return api.prepare(
            self.scenario,
            controller=self.controller,
            stop=self.stop_time,
            replace=self.replace,
            parameter_sets=(*self.parameter_sets, ParameterSet(dict(self.inputs), self.layer)),
        )


def _pool(root: str | None) -> InstancePool:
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
    :mod:`cosim.plugins`), ``error`` (empty when it ran), ``error_kind`` and ``wall_time``
    [s]. NaN metrics are None.

    ``error_kind`` is ``"run"`` when the run itself failed (an FMU error, a divergence: a
    result of its inputs) and ``"environment"`` when it could not run here (a file that
    cannot be read or written, a full disk, no memory): that says nothing of its inputs.

    The FMU instances come from this process's pool, extracted below ``root`` if that
    folder exists here (else below the system's temporary folder).
    """
    row: dict = {"run_id": job.run_id}
    start = time.perf_counter()
    sc = None
    try:
        sc = job.prepare()
        table = Master(sc, _pool(root)).run(stop_token=stop_token).to_dataframe()
        row.update(plugins.registry().metrics(table, sc.metric_options))
        row["error"] = row["error_kind"] = ""
    except Interrupted:
        raise  # not a result: the run reruns when the campaign resumes
    except CosimError as exc:
        row["error"] = str(exc)
        row["error_kind"] = "environment" if isinstance(exc, ResourceError) else "run"
    except Exception as exc:  # an FMU or numeric failure must not stop the campaign
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["error_kind"] = "environment" if isinstance(exc, OSError | MemoryError) else "run"
    finally:
        if sc is not None:
            api.cleanup(sc)
    row["wall_time"] = time.perf_counter() - start
    return results.json_safe_items(row)


def _dask_row(future: Any, job: Job) -> dict:
    """The row of a finished Dask future; a run whose workers died is a row naming that
    (Dask retries a task on another worker first, then gives up with KilledWorker)."""
    try:
        return future.result()
    except Exception as exc:  # distributed.KilledWorker: the run took its workers down
        if type(exc).__name__ != "KilledWorker":
            raise
        return {
            "run_id": job.run_id,
            "error": f"worker lost: {exc}",
            "error_kind": "run",
            "wall_time": 0.0,
        }


def _dask_client(
    dask: str | None, scheduler: str | None, workers: int, local_directory: str | None = None
):
    """A Dask client: a LocalCluster (``dask == "local"``, its scratch space in
    ``local_directory``) or the scheduler at an address."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError(
            "Dask is not installed: python -m pip install 'dask[distributed]'"
        ) from None
    if scheduler:
        try:
            return Client(scheduler, timeout="5s"), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError(f"Dask scheduler {scheduler} unreachable: {exc}") from None
    cluster = LocalCluster(
        n_workers=max(workers, 1),
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        local_directory=local_directory,
    )
    return Client(cluster), cluster


_PREFIX = "cosim-runs-"
_ALIVE = ".alive"  # locked (flock) by the executor that made the folder, for its whole life


def _remove_abandoned() -> None:
    """Remove the run folders that killed executors left in the temporary folder.

    A folder counts as abandoned only if it is a real folder of this user and nobody holds
    the lock on its ``.alive`` file: the kernel drops a lock when its process dies, in any
    PID namespace. Anything else (other users, links, older folders without the file, a
    lock that cannot be tried) is left alone.
    """
    for folder in Path(tempfile.gettempdir()).glob(f"{_PREFIX}*"):
        try:
            info = folder.lstat()
            if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.getuid():
                continue
            fd = os.open(folder / _ALIVE, os.O_RDWR | os.O_NOFOLLOW)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            continue  # alive
        finally:
            os.close(fd)
        shutil.rmtree(folder, ignore_errors=True)


class Executor:
    """Runs jobs on up to ``workers`` supervised local processes (one for a serial
    campaign: a crashing FMU costs one row, :mod:`cosim.supervisor`), or on Dask
    (``dask="local"``: a LocalCluster of ``workers`` processes; ``scheduler``: an existing
    cluster). Use it as a context manager; :meth:`map` may be called many times and the
    workers (and their FMU instances) stay up in between. Once ``stop_token`` is set,
    :meth:`map` stops within :data:`cosim.supervisor.POLL` seconds (locally; on Dask at the
    next finished run); the runs under way are not results. ``run_timeout`` [s] ends a local
    run that takes longer as an error row.
    """

    def __init__(
        self,
        workers: int = 1,
        dask: str | None = None,
        scheduler: str | None = None,
        stop_token: StopToken | None = None,
        run_timeout: float | None = None,
    ) -> None:
        self.workers, self.dask, self.scheduler = workers, dask, scheduler
        self.stop = stop_token if stop_token is not None else StopToken()
        self.run_timeout = run_timeout
        self.client: Any = None
        self.cluster: Any = None
        self.supervisor: Supervisor | None = None  # local workers, started at the first map
        self.root = ""

    def __enter__(self) -> Executor:
        _remove_abandoned()
        self.root = tempfile.mkdtemp(prefix=_PREFIX)
        self._alive = os.open(Path(self.root) / _ALIVE, os.O_RDWR | os.O_CREAT, 0o600)
        fcntl.flock(self._alive, fcntl.LOCK_EX)
        if self.dask or self.scheduler:
            try:
                self.client, self.cluster = _dask_client(
                    self.dask, self.scheduler, self.workers, self.root
                )
            except BaseException:
                shutil.rmtree(self.root, ignore_errors=True)
                os.close(self._alive)
                raise
        return self

    def __exit__(self, *exc) -> None:
        try:
            if self.client is not None:
                self.client.close()
                if self.cluster is not None:
                    self.cluster.close()
            self._stop_workers()
            _close_pool()
        finally:
            shutil.rmtree(self.root, ignore_errors=True)
            os.close(self._alive)

    def map(self, jobs: Sequence[Job]) -> Generator[dict, None, None]:
        """Rows of ``jobs`` as they finish (any order); stops early on an interrupt (the
        rows not yielded are not results: those runs rerun on resume)."""
        if not jobs:
            return
        try:
            yield from self._map(jobs)
        except Interrupted:
            return  # the run under way in this process

    def _map(self, jobs: Sequence[Job]) -> Generator[dict, None, None]:
        if self.client is not None:
            from distributed import as_completed

            futures = self.client.map(evaluate, list(jobs), [self.root] * len(jobs), pure=False)
            job_of = {future.key: job for future, job in zip(futures, jobs)}
            for future in as_completed(futures):
                yield _dask_row(future, job_of[future.key])
                if self.stop:
                    self.client.cancel(futures)
                    return
        else:
            if self.supervisor is None:
                self.supervisor = Supervisor(self.workers, self.root, self.run_timeout, self.stop)
            yield from self.supervisor.map(jobs)

    def _stop_workers(self) -> None:
        if self.supervisor is not None:
            self.supervisor.close()
            self.supervisor = None
