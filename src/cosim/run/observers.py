"""What watches the step loop, and may act on it: observers.

An :class:`Observer` is told when the run starts (the :class:`~cosim.run.system.System` is
initialized: headers, units, the output buffer and the instances are known), before each
step (``before_step(k, t)``: the place to set an input or a parameter at a time, or to
override a connection's value in ``system.view``), after each step (``after_step(k, t)``
with ``k`` steps done at time ``t``: the place to record, check, report and pace against the
wall clock), and when it ends. An observer stops the run by raising :class:`Stop`. The
master calls only the hooks an observer defines.

The master's own: :class:`Recorder` (rows in memory, or handed to a sink in blocks as the
run goes), :class:`DivergenceCheck`, :class:`StopCheck` (a :class:`~cosim.base.stop.StopToken`)
and :class:`ProgressReport`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
from fmpy.fmi1 import FMICallException

from cosim.base import memory
from cosim.base.errors import InputError
from cosim.base.stop import StopToken
from cosim.config.integration import CO_SIMULATION
from cosim.fmi.instance import StepFailed
from cosim.run.results import Divergence, Interrupted, Result, RunFailed
from cosim.run.system import System

Progress = Callable[[int, int], None]
#: A sink takes the headers, a block of rows of the Real columns (time first) and the
#: block's typed columns (one array each, after the Real ones), as the run produces them.
Sink = Callable[[list[str], np.ndarray, list[np.ndarray]], None]


class Stop(Exception):
    """Raised by an observer to end the run now, as a ``kind`` of :class:`RunFailed`."""

    def __init__(self, message: str, kind: type[RunFailed] = RunFailed) -> None:
        super().__init__(message)
        self.kind = kind


class Observer:
    """Base class: every hook does nothing (and is not called unless overridden)."""

    def start(self, system: System, n_steps: int) -> None:
        """The system is initialized; ``n_steps`` macro steps follow."""

    def before_step(self, k: int, t: float) -> None:
        """Step ``k`` (from ``t``) is about to be taken."""

    def after_step(self, k: int, t: float) -> None:
        """``k`` steps are done; the outputs in ``system.view`` are those at ``t``."""

    def finish(self, complete: bool) -> None:
        """The run ended (``complete``: every step done and the FMUs terminated)."""


def hooks(observers: list[Observer], name: str) -> list[Callable[..., None]]:
    """The bound ``name`` methods of the observers that override it."""
    return [
        getattr(o, name) for o in observers if getattr(type(o), name) is not getattr(Observer, name)
    ]


#: [s] the longest a streamed row waits in memory (checked every 256 rows)
HAND_OVER_SECONDS = 1.0


class Recorder(Observer):
    """Every recorded column at every communication point, from t0 on.

    Without a sink all rows stay in memory (refused beyond the budget of :mod:`cosim.base.memory`);
    with one, a block of ``block`` rows goes to the sink when full, and at the end the rows left.
    Real columns go into one float64 block; the typed ones (integers, Booleans, Float32)
    into one block per C type, exact, handed over as one array per column.
    """

    def __init__(self, sink: Sink | None = None, block: int = 4096) -> None:
        self.sink, self.block = sink, block
        self.filled = 0
        self.typed_blocks: dict[str, np.ndarray] = {}

    def start(self, system: System, n_steps: int) -> None:
        self.headers, self.units, self.metadata = system.headers, system.units, system.metadata
        self.types = system.types
        self.columns = system.columns + system.typed_columns
        width = len(system.columns) + 1
        if self.sink is None:
            memory.require(
                (n_steps + 1) * len(self.headers) * 8,
                f"recording {n_steps} steps of {len(self.headers)} columns in memory",
                "write them to a file, or use a larger step or an earlier stop",
            )
        rows = min(n_steps + 1, self.block) if self.sink is not None else n_steps + 1
        self.data = np.empty((rows, width))
        self.cap = len(self.data)
        self.view, self.index = system.view, system.record_index
        self.system = system
        keys = [key for key, _ in system.typed_record]
        self.typed_blocks = {
            key: np.empty((rows, keys.count(key)), system.typed_views[key].dtype)
            for key in dict.fromkeys(keys)
        }
        #: per C type: the typed view, the indices to gather, the block
        self.typed = [
            (
                system.typed_views[key],
                np.array([i for k, i in system.typed_record if k == key], dtype=np.intp),
                block,
            )
            for key, block in self.typed_blocks.items()
        ]
        #: per typed column: its block, its column there, whether it is a Boolean
        self.typed_out = [
            (self.typed_blocks[key], keys[:n].count(key), system.types[header] == "Boolean")
            for n, ((key, _), header) in enumerate(zip(system.typed_record, self.headers[width:]))
        ]
        self.due = time.monotonic() + HAND_OVER_SECONDS
        self.after_step(0, system.scenario.start_time)

    def after_step(self, k: int, t: float) -> None:
        if self.filled == self.cap or (not self.filled & 255 and self._due()):
            assert self.sink is not None  # full only when streaming
            self.sink(self.headers, self.data[: self.filled], self._typed(self.filled))
            self.filled = 0
            self.due = time.monotonic() + HAND_OVER_SECONDS
        row = self.data[self.filled]
        row[0] = t
        np.take(self.view, self.index, out=row[1:])
        if self.typed:
            self.system.read_typed()
            for view, index, block in self.typed:
                np.take(view, index, out=block[self.filled])
        self.filled += 1

    def _due(self) -> bool:
        """Whether a streamed block is due before it is full (rows reach the file at least
        every :data:`HAND_OVER_SECONDS` of wall time: kept if the process dies)."""
        return self.sink is not None and self.filled > 0 and time.monotonic() >= self.due

    def _typed(self, rows: int) -> list[np.ndarray]:
        """The first ``rows`` rows of each typed column, in header order (Booleans as
        bool: FMI 2.0's are C ints)."""
        return [
            block[:rows, j] != 0 if boolean else block[:rows, j]
            for block, j, boolean in getattr(self, "typed_out", [])
        ]

    def result(self, complete: bool) -> Result:
        """The rows recorded (none if they went to the sink), as a :class:`Result`."""
        done = self.data[: self.filled] if hasattr(self, "data") else np.empty((0, 0))
        typed = self._typed(self.filled)
        if self.sink is not None and hasattr(self, "data"):
            self.sink(self.headers, done, typed)
            done, typed = done[:0], [column[:0] for column in typed]
        self.filled = 0
        data = done if complete and self.sink is None else done.copy()
        return Result(
            getattr(self, "headers", []),
            data,
            getattr(self, "units", {}),
            getattr(self, "metadata", {}),
            complete=complete,
            signals=getattr(self, "columns", []),
            typed=[column.copy() for column in typed],
            types=getattr(self, "types", {}),
        )


class OutputLimit(Observer):
    """Refuses, before the first step, a run whose CSV would exceed ``max_bytes`` (each
    value about :data:`BYTES_PER_VALUE` characters in shortest round-trip form)."""

    BYTES_PER_VALUE = 20

    def __init__(self, max_bytes: float) -> None:
        self.max_bytes = max_bytes

    def start(self, system: System, n_steps: int) -> None:
        size = (n_steps + 1) * len(system.headers) * self.BYTES_PER_VALUE
        if size > self.max_bytes:
            raise InputError(
                f"the CSV of {n_steps + 1} rows of {len(system.headers)} columns would be "
                f"about {size / 2**30:.1f} GiB, more than {self.max_bytes / 2**30:g} GiB: use a "
                f"larger step or an earlier stop, or --max-output "
                f"{math.ceil(size / 2**30 * 10) / 10:g}"
            )


class DivergenceCheck(Observer):
    """Stops the run when an output becomes non-finite (at t0 too)."""

    def start(self, system: System, n_steps: int) -> None:
        self.system, self.view = system, system.view
        if not np.isfinite(self.view).all():
            raise Stop(system.divergence(system.scenario.start_time), Divergence)

    def after_step(self, k: int, t: float) -> None:
        # one sum finds inf or NaN (inf - inf is NaN); finite values can overflow it
        if not math.isfinite(self.view.sum()) and not np.isfinite(self.view).all():
            raise Stop(self.system.divergence(t), Divergence)


class StopCheck(Observer):
    """Stops the run at the step boundary after ``token`` was set."""

    def __init__(self, token: StopToken) -> None:
        self.token = token

    def after_step(self, k: int, t: float) -> None:
        if self.token:
            raise Stop(f"interrupted at t = {t!r}", Interrupted)


class ProgressReport(Observer):
    """Calls ``progress(done, total)`` about every 1 % of the steps."""

    def __init__(self, progress: Progress) -> None:
        self.progress = progress

    def start(self, system: System, n_steps: int) -> None:
        self.n, self.every = n_steps, max(1, n_steps // 100)

    def after_step(self, k: int, t: float) -> None:
        if k % self.every == 0 or k == self.n:
            self.progress(k, self.n)


class InputTables(Observer):
    """Applies the run's input tables (:mod:`cosim.run.input_feed`) before every step, at
    ``t_k`` with ``after_event`` (as FMPy's ``simulateCS``)."""

    def start(self, system: System, n_steps: int) -> None:
        # a Model Exchange instance applies its tables inside its step (as FMPy's simulateME)
        self.feeds = [f for f in system.feeds if f.inst.interface == CO_SIMULATION]

    def before_step(self, k: int, t: float) -> None:
        feed = None
        try:
            for feed in self.feeds:
                feed.apply(t, after_event=True)
        except FMICallException as exc:
            assert feed is not None
            raise StepFailed(feed.inst, exc) from None
