"""Where the runs of a campaign or a tune run: on supervised local worker processes
(:mod:`cosim.campaigns.supervisor`) or on Dask.

The interface is narrow: a :class:`~cosim.campaigns.jobs.Job` in, a row of metrics out
(:func:`~cosim.campaigns.jobs.evaluate`). The workers' extraction folders live below one temporary
folder of this executor, removed when it closes, also when workers are killed.
"""

from __future__ import annotations

import pickle
import time
from collections.abc import Generator, Iterator, Sequence
from typing import Any

from cosim.base import scratch
from cosim.base.errors import InputError
from cosim.base.stop import StopToken
from cosim.campaigns import remote
from cosim.campaigns.jobs import Job, _close_pool
from cosim.campaigns.supervisor import POLL, Supervisor
from cosim.run.results import Interrupted


def _dask_row(future: Any, job: Job) -> dict:
    """The row of a finished Dask future. A run never raises on its worker, so an
    exception here is the cluster's: workers that died running it (Dask retries a task on
    another worker first, then gives up with KilledWorker), or a task it could not run."""
    try:
        return future.result()
    except Exception as exc:  # often a nanny over its memory limit: not the run's inputs
        lost = type(exc).__name__ == "KilledWorker"
        return {
            "run_id": job.run_id,
            "error": f"Dask worker lost: {exc}" if lost else f"Dask: {type(exc).__name__}: {exc}",
            "error_kind": "environment",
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
    from dask import config

    with config.set({"temporary-directory": local_directory}):  # its locks too
        cluster = LocalCluster(
            n_workers=max(workers, 1),
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            local_directory=local_directory,
        )
    return Client(cluster), cluster


_PREFIX = "cosim-runs-"  # the executor's folder (scratch.Folder: removed when abandoned)


class Executor:
    """Runs jobs on up to ``workers`` supervised local processes (one for a serial
    campaign: a crashing FMU costs one row, :mod:`cosim.campaigns.supervisor`), or on Dask
    (``dask="local"``: a LocalCluster of ``workers`` processes; ``scheduler``: an existing
    cluster). Use it as a context manager; :meth:`map` may be called many times and the
    workers (and their FMU instances) stay up in between. Once ``stop_token`` is set,
    :meth:`map` stops within :data:`cosim.campaigns.supervisor.POLL` seconds (locally; on Dask at
    the next finished run); the runs under way are not results. ``run_timeout`` [s] ends a local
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
        self._folder = scratch.Folder(_PREFIX)
        self.root = str(self._folder.path)
        if self.dask or self.scheduler:
            try:
                self.client, self.cluster = _dask_client(
                    self.dask, self.scheduler, self.workers, self.root
                )
            except BaseException:
                self._folder.close()
                raise
            self._blobs: dict[str, Any] = {}  # content name -> its future on the cluster
            self._packer = remote.Packer(self._send)
            self._entry, self._versions = remote.entry(), remote.versions()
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
            self._folder.close()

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
        if self.client is None:
            if self.supervisor is None:
                self.supervisor = Supervisor(self.workers, self.root, self.run_timeout, self.stop)
            yield from self.supervisor.map(jobs)
            return
        from distributed import as_completed

        done = as_completed()  # fed as the runs are sent: rows are kept while sending
        job_of: dict[str, Job] = {}
        for job in jobs:  # prepared here; workers get data and bytes, never the client's paths
            if self.stop:
                break
            parcel = self._packer.pack(job)
            if isinstance(parcel, dict):
                yield parcel  # it could not be prepared: a row, no task
                continue
            blobs = {name: self._blobs[name] for name in parcel.digests}
            future = self.client.submit(
                self._entry,
                job.run_id,
                self._versions,
                pickle.dumps(parcel),
                blobs,
                self.root,
                pure=False,
            )
            job_of[future.key] = job
            done.add(future)
            yield from self._finished(done, job_of)
        while not self.stop and not done.is_empty():
            if not done.has_ready():
                time.sleep(POLL)  # the stop token is looked at in between
            yield from self._finished(done, job_of)
        if self.stop:  # the runs that finished are results; the others are cancelled
            self.client.cancel(list(done.futures))
            yield from self._finished(done, job_of)

    @staticmethod
    def _finished(done: Any, job_of: dict[str, Job]) -> Iterator[dict]:
        """The rows of the runs that finished since the last look (without waiting)."""
        if done.has_ready():
            for future in done.next_batch(block=False):
                if future.status != "cancelled":
                    yield _dask_row(future, job_of[future.key])

    def _send(self, name: str, data: bytes) -> None:
        """Put a file's content on the cluster once (Dask copies it to the workers that
        need it, and keeps it while this executor lives)."""
        self._blobs[name] = self.client.scatter(data, hash=False)

    def _stop_workers(self) -> None:
        if self.supervisor is not None:
            self.supervisor.close()
            self.supervisor = None
