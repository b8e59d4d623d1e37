"""The master's hooks: observers see the system before the loop, act before a step, watch
after it, and may stop the run."""

from __future__ import annotations

import numpy as np
import pytest

from cosim import api
from cosim.base.errors import InputError
from cosim.run.master import Master
from cosim.run.observers import Observer, Stop
from cosim.run.results import RunFailed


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


class Force(Observer):
    """Feeds a constant surge command to the SMC from step ``k0`` on (a connection's value
    overridden), and gives it back to the velocity controller at ``k1``."""

    def __init__(self, k0: int, k1: int, value: float) -> None:
        self.k0, self.k1, self.value = k0, k1, value

    def start(self, system, n_steps):
        self.system = system

    def before_step(self, k, t):
        if k == self.k0:
            self.system.override("smc", "u_c", self.value)
        elif k == self.k1:
            self.system.override("smc", "u_c", None)


def test_an_observer_overrides_a_connection_for_a_while(fmu_dir):
    """velocity.u_c -> smc.u_c is a forward connection of the Gauss-Seidel order: the
    override holds although velocity writes u_c before smc reads it."""
    plain = _run([]).to_dataframe()
    forced = _run([Force(5, 15, 2.0)]).to_dataframe()
    assert np.array_equal(plain.tau_X[:6], forced.tau_X[:6])  # up to t = 0.05
    assert (forced.tau_X[6:16] > plain.tau_X[6:16] + 1.0).all()  # pushed for 2 m/s
    # the velocity controller's own output is untouched: at t = 0.06 it saw the same plant
    assert forced.u_c[6] == plain.u_c[6] and forced.u_c[6] < 1.0


def test_overriding_what_is_not_a_connected_input_is_bad_input(fmu_dir):
    class Wrong(Observer):
        def start(self, system, n_steps):
            system.override("plant", "X_ext", 1.0)  # an input, but not connected

    with pytest.raises(InputError, match="plant.X_ext: not a connected input"):
        _run([Wrong()])
