"""The master's hooks: observers see the system before the loop, act before a step, watch
after it, and may stop the run."""

from __future__ import annotations

import numpy as np
import pytest

from cosim import api
from cosim.master import Master
from cosim.observers import Observer, Stop
from cosim.results import RunFailed


class Counting(Observer):
    def __init__(self, stop_at: int | None = None) -> None:
        self.calls: list[tuple] = []
        self.stop_at = stop_at

    def start(self, system, n_steps):
        self.calls.append(("start", n_steps, tuple(system.headers[:3])))

    def before_step(self, k, t):
        self.calls.append(("before", k, t))

    def after_step(self, k, t):
        self.calls.append(("after", k, t))
        if k == self.stop_at:
            raise Stop(f"enough at t = {t!r}")

    def finish(self, complete):
        self.calls.append(("finish", complete))


class Push(Observer):
    """Sets the plant's (unconnected) surge disturbance input from step ``k0`` on."""

    def __init__(self, k0: int, force: float) -> None:
        self.k0, self.force = k0, force

    def start(self, system, n_steps):
        self.system = system
        self.plant = system.by_name["plant"]
        self.var = self.plant.variables["X_ext"]

    def before_step(self, k, t):
        if k == self.k0:
            self.system.set(self.plant, self.var, self.force)


def _run(observers, stop=0.2):
    sc = api.prepare("helix", stop=stop)
    return Master(sc).run(observers=observers)


def test_hooks_are_called_in_order_with_the_grid_times(fmu_dir):
    seen = Counting()
    result = _run([seen], stop=0.03)
    assert seen.calls[0] == ("start", 3, ("time", "x", "y"))
    assert seen.calls[1:-1] == [
        ("before", 0, 0.0),
        ("after", 1, 0.01),
        ("before", 1, 0.01),
        ("after", 2, 0.02),
        ("before", 2, 0.02),
        ("after", 3, 0.03),
    ]
    assert seen.calls[-1] == ("finish", True)
    assert result.complete and list(result.data[:, 0]) == [0.0, 0.01, 0.02, 0.03]


def test_an_observer_stops_the_run_with_the_rows_done(fmu_dir):
    seen = Counting(stop_at=5)
    with pytest.raises(RunFailed, match=r"enough at t = 0\.05") as info:
        _run([seen])
    assert not info.value.result.complete and len(info.value.result.data) == 6
    assert seen.calls[-1] == ("finish", False)


def test_an_observer_sets_an_input_at_a_time(fmu_dir):
    """A 100 N surge push from t = 0.1 s changes the surge speed after it, not before."""
    plain = _run([]).to_dataframe()
    pushed = _run([Push(10, 100.0)]).to_dataframe()
    before, after = plain.time <= 0.1, plain.time > 0.1
    assert np.array_equal(plain.u[before], pushed.u[before])
    assert (pushed.u[after] > plain.u[after] + 1e-4).all()
