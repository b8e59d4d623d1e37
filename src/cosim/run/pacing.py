"""Real time: each FMU's step timed, and communication points paced to the wall clock.

:class:`StepTiming` times every instance's ``doStep`` (wall clock, ``perf_counter``)
by wrapping its step for the run only: a run without it pays nothing. :class:`Pacing`
(which times the steps too) holds each communication point ``t_k`` until its absolute
deadline ``t_wall(0) + (t_k - t_0) / factor``, counted from the first communication point
(after loading and initialization), so that it never drifts: a step that ends late is
counted and its lateness recorded (an on-time point's lateness is the overshoot of the
sleep that held it), and the next deadline stays on the grid. Both write
their figures into the run's metadata (the sidecar): ``step_wall_s`` per instance and,
paced, ``realtime``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from cosim.base import memory
from cosim.base.errors import InputError
from cosim.base.stop import StopToken
from cosim.run.observers import Observer
from cosim.run.system import System

SLICE = 0.1  # [s] the longest sleep between looks at the stop token


def quantiles(values: np.ndarray) -> dict[str, float | None]:
    """p50, p99, p99.9 and max of ``values`` (None for none)."""
    if not len(values):
        return dict.fromkeys(("p50", "p99", "p99.9", "max"))
    p50, p99, p999 = np.percentile(values, [50.0, 99.0, 99.9])
    return {"p50": float(p50), "p99": float(p99), "p99.9": float(p999), "max": float(values.max())}


class StepTiming(Observer):
    """The wall time of every ``doStep`` of every instance, in ``times[name]`` [s]."""

    def start(self, system: System, n_steps: int) -> None:
        self.system = system
        self.times: dict[str, np.ndarray] = {}
        self.counts: dict[str, list[int]] = {}
        memory.require(
            8.0 * n_steps * (len(system.instances) + 1),
            f"the step times of {n_steps} steps of {len(system.instances)} FMUs",
            "use a larger step or an earlier stop",
        )
        for inst in system.instances:
            record = self.times[inst.name] = np.zeros(n_steps)
            count = self.counts[inst.name] = [0]
            inst.step = self._timed(inst.step, record, count)  # type: ignore[method-assign]

    @staticmethod
    def _timed(step: Any, record: np.ndarray, count: list[int]):
        clock = time.perf_counter

        def timed(t: float, h: float) -> None:
            began = clock()
            step(t, h)
            record[count[0]] = clock() - began
            count[0] += 1

        return timed

    def measured(self) -> dict[str, np.ndarray]:
        """Each instance's step times so far."""
        return {name: times[: self.counts[name][0]] for name, times in self.times.items()}

    def finish(self, complete: bool) -> None:
        for inst in self.system.instances:
            inst.__dict__.pop("step", None)  # the method again (a pooled instance is reused)
        self.system.metadata["step_wall_s"] = {
            name: quantiles(times) for name, times in self.measured().items()
        }


class Pacing(StepTiming):
    """Communication points paced at ``factor`` times real time (1: real time)."""

    def __init__(self, factor: float, stop_token: StopToken | None = None) -> None:
        if not 0 < factor < math.inf:
            raise InputError(f"--realtime {factor!r}: give a finite factor > 0 (1 is real time)")
        self.factor = float(factor)
        self.stop = stop_token  # a wait ends when it is set (the step loop then stops)

    def start(self, system: System, n_steps: int) -> None:
        super().start(system, n_steps)
        self.t0 = system.scenario.start_time
        self.lateness = np.zeros(n_steps)
        self.done = self.missed = 0
        self.wall0 = self.last = time.perf_counter()  # the first communication point

    def after_step(self, k: int, t: float) -> None:
        deadline = self.wall0 + (t - self.t0) / self.factor
        now = time.perf_counter()
        if now < deadline:
            while now < deadline and not self.stop:  # in slices: an interrupt is seen
                time.sleep(min(deadline - now, SLICE))
                now = time.perf_counter()
        else:  # the step ended late: a miss; the next deadline stays on the grid
            self.missed += 1
        self.lateness[k - 1] = max(now - deadline, 0.0)  # on time: the sleep's overshoot
        self.done, self.last, self.t_last = k, now, t

    def finish(self, complete: bool) -> None:
        super().finish(complete)
        late = self.lateness[: self.done]
        wall = self.last - self.wall0
        simulated = (self.t_last - self.t0) if self.done else 0.0
        self.figures = self.system.metadata["realtime"] = {
            "factor": self.factor,
            "steps": int(self.done),
            "deadline_misses": self.missed,
            "lateness_s": quantiles(late),
            "wall_time_s": wall,
            "achieved_factor": simulated / wall if wall > 0 else float("nan"),
        }


def summary(realtime: dict) -> str:
    """The one stderr line of a paced run, from its sidecar's ``realtime``."""
    late = {k: v or 0.0 for k, v in realtime["lateness_s"].items()}
    return (
        f"realtime x{realtime['factor']:g}: {realtime['steps']} steps in "
        f"{realtime['wall_time_s']:.3f} s (achieved x{realtime['achieved_factor']:.4g}), "
        f"{realtime['deadline_misses']} deadline misses, lateness p50 "
        f"{late['p50'] * 1e3:.3f} ms, p99 {late['p99'] * 1e3:.3f} ms, max "
        f"{late['max'] * 1e3:.3f} ms"
    )
