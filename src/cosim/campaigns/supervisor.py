"""Local worker processes, supervised: one run at a time each, a lost or hung worker costs
one row, never the campaign.

Each worker is a spawned process that takes a job, runs it (:func:`cosim.campaigns.jobs.evaluate`,
with its own FMU instance pool) and sends back the row. The supervisor waits on the
workers' pipes and process sentinels at once, so it knows which run a worker was running
when it died:

* killed by SIGKILL (the OOM killer, ``kill -9``): the run could not run here, an
  ``environment`` row (a resumed campaign runs it again);
* crashed (SIGSEGV, SIGABRT, any other death): the run gets one more try in a fresh worker,
  then it is a ``run`` row naming the signal;
* over ``run_timeout`` seconds: the worker is killed and the run is a ``run`` row.

A dead worker is replaced. A stop request (:class:`~cosim.base.stop.StopToken`) is seen within
:data:`POLL` seconds; the workers are then killed and their runs are not results (they
rerun on resume).
"""

from __future__ import annotations

import multiprocessing
import signal
import time
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any

from cosim.base.stop import StopToken

POLL = 0.2  # seconds between looks at the stop token and the clocks


def signal_name(code: int) -> str:
    try:
        return f"signal {-code} ({signal.Signals(-code).name})"
    except ValueError:
        return f"signal {-code}"


STARTED = "started"
#: The end of the error of a run that took longer than its ``run_timeout``.
TIMED_OUT = "(run_timeout)"
#: Deaths that are the run's own doing (a crash); any other signal came from outside.
CRASHES = {signal.SIGSEGV, signal.SIGABRT, signal.SIGBUS, signal.SIGFPE, signal.SIGILL}


def die_with_parent() -> None:
    """Linux: this worker gets SIGKILL when the supervisor's process dies (never orphaned,
    hung in an FMU for ever)."""
    try:
        import ctypes

        ctypes.CDLL(None).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _worker_main(conn: Connection, root: str) -> None:
    """A worker: run the jobs sent until told to stop (None); send each row back."""
    import os

    from cosim.campaigns.jobs import evaluate

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the supervisor's to handle
    die_with_parent()
    try:
        while True:
            job = conn.recv()
            if job is None:
                break
            conn.send(STARTED)  # the run's clock starts now, not while the worker started
            conn.send(evaluate(job, root))
    except (EOFError, OSError, KeyboardInterrupt):
        pass
    finally:  # no interpreter teardown: pythonfmu's can crash after the FMUs were freed
        conn.close()
        os._exit(0)


@dataclass
class _Worker:
    process: Any
    conn: Connection
    job: Any = None
    started: float = 0.0
    tries: dict = field(default_factory=dict)


class Supervisor:
    """Up to ``workers`` supervised worker processes for the jobs of one executor."""

    def __init__(
        self,
        workers: int,
        root: str,
        run_timeout: float | None = None,
        stop_token: StopToken | None = None,
    ) -> None:
        self.size, self.root, self.run_timeout = max(1, workers), root, run_timeout
        self.stop = stop_token if stop_token is not None else StopToken()
        self.context = multiprocessing.get_context("spawn")
        self.idle: list[_Worker] = []

    def _start(self) -> _Worker:
        ours, theirs = self.context.Pipe()
        process = self.context.Process(target=_worker_main, args=(theirs, self.root), daemon=True)
        process.start()
        theirs.close()
        return _Worker(process, ours)

    def map(self, jobs: Sequence[Any]) -> Iterator[dict]:
        """Rows of ``jobs`` as they finish; stops early once the stop token is set."""
        queue = deque(jobs)
        crashed: set[str] = set()  # run ids that crashed a worker once
        busy: list[_Worker] = []
        try:
            while queue or busy:
                while queue and len(busy) < self.size:
                    worker = self.idle.pop() if self.idle else self._start()
                    worker.job, worker.started = queue.popleft(), time.monotonic()
                    try:
                        worker.conn.send(worker.job)
                    except OSError:  # it died while idle: put the job back, start another
                        queue.appendleft(worker.job)
                        self._kill(worker)
                        continue
                    busy.append(worker)
                ready = wait(
                    [w.conn for w in busy] + [w.process.sentinel for w in busy], timeout=POLL
                )
                if self.stop:  # rows already sent are results: keep them, then stop
                    for worker in busy:
                        row = self._ready_row(worker, ready)
                        if row is not None:
                            yield row
                    return
                for worker in list(busy):
                    ended, row, alive = self._outcome(worker, ready, crashed, queue)
                    if not ended:
                        continue
                    busy.remove(worker)
                    if row is not None:
                        yield row
                    if alive:
                        worker.job = None
                        self.idle.append(worker)
                    else:
                        self._kill(worker)
        finally:
            for worker in busy:  # interrupted, or the reader went away: not results
                self._kill(worker)

    def _outcome(
        self, worker: _Worker, ready: list, crashed: set[str], queue: deque
    ) -> tuple[bool, dict | None, bool]:
        """Whether the worker's run ended, its row (None: it runs again), and whether the
        worker lives on."""
        job = worker.job
        row = self._ready_row(worker, ready)
        if row is not None:
            return True, row, True
        elapsed = time.monotonic() - worker.started
        if worker.process.sentinel in ready or not worker.process.is_alive():
            worker.process.join(1)
            code = worker.process.exitcode or 0
            how = signal_name(code) if code < 0 else f"exit status {code}"
            if code < 0 and -code not in CRASHES:  # the OOM killer, kill: not the run's doing
                return True, _lost(job, f"worker lost: {how}", "environment", elapsed), False
            if job.run_id not in crashed:
                crashed.add(job.run_id)
                queue.appendleft(job)  # one more try, in a fresh worker
                return True, None, False
            return (
                True,
                _lost(job, f"the run crashed its worker twice: {how}", "run", elapsed),
                False,
            )
        if self.run_timeout is not None and elapsed > self.run_timeout:
            message = f"timed out after {self.run_timeout:g} s {TIMED_OUT}"
            return True, _lost(job, message, "run", elapsed), False
        return False, None, True

    def _ready_row(self, worker: _Worker, ready: list) -> dict | None:
        """The row the worker sent, if it sent one; a ``started`` message restarts its
        run's clock."""
        while worker.conn in ready and worker.conn.poll():
            try:
                message = worker.conn.recv()
            except (EOFError, OSError):
                return None  # it died while sending: its sentinel says how
            if message == STARTED:
                worker.started = time.monotonic()
                continue
            return message
        return None

    def _kill(self, worker: _Worker) -> None:
        if worker.process.is_alive():
            worker.process.kill()
        worker.process.join(5)
        worker.conn.close()

    def close(self) -> None:
        """Stop the idle workers."""
        for worker in self.idle:
            try:
                worker.conn.send(None)
            except OSError:
                pass
        deadline = time.monotonic() + 5
        for worker in self.idle:
            worker.process.join(max(0.0, deadline - time.monotonic()))
            self._kill(worker)
        self.idle.clear()


def _lost(job: Any, message: str, kind: str, elapsed: float) -> dict:
    return {"run_id": job.run_id, "error": message, "error_kind": kind, "wall_time": elapsed}
