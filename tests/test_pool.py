"""FMU instances reused across runs (campaign workers): fmi2Reset (FMI 3.0: fmi3Reset)
gives fresh instances."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import SCENARIOS

from cosim.api import prepare
from cosim.base.errors import SimulationError
from cosim.config import paths
from cosim.fmi.pool import InstancePool
from cosim.run.master import Master


def _with(sc, component: str, **parameters):
    return replace(
        sc,
        components=tuple(
            replace(c, parameters={**c.parameters, **parameters}) if c.name == component else c
            for c in sc.components
        ),
    )


@pytest.mark.parametrize("version", [2, 3], ids=["fmi2", "fmi3"])
def test_reset_instances_give_the_results_of_fresh_ones(request, fmu_dir, version):
    folder = fmu_dir if version == 2 else request.getfixturevalue("fmu3_dir")
    with paths.fmu_dir_of(folder):
        a = prepare(SCENARIOS / "helix.toml", stop=5.0)
        b = _with(
            prepare(SCENARIOS / "helix.toml", controller="backstepping", stop=5.0),
            "plant",
            x0=1.0,
            m11=100.0,
        )
    assert {c.fmu.parent for c in a.components} == {folder.resolve()}
    fresh_a, fresh_b = Master(a).run().data, Master(b).run().data
    pool = InstancePool()
    try:
        runs = [Master(sc, pool).run().data for sc in (a, b, a)]
        assert pool.instantiated == 5 and pool.reused == 10
    finally:
        pool.close()
    assert not pool.root.exists()
    assert np.array_equal(runs[0], fresh_a) and np.array_equal(runs[2], fresh_a)
    assert np.array_equal(runs[1], fresh_b)
    assert not np.array_equal(fresh_a, fresh_b)


def test_a_failed_run_frees_its_instances_and_the_next_run_makes_new_ones(fmu_dir):
    good = prepare(SCENARIOS / "helix.toml", stop=1.0)
    bad = _with(good, "plant", m11=0.0)  # division by zero in the plant: step refused
    pool = InstancePool()
    try:
        with pytest.raises(
            SimulationError,
            match=r"plant: fmi2DoStep failed with status 2 "
            r"\(discard\) at t = 0.0: step from t = 0.0 over 0.01 failed: "
            "ZeroDivisionError",
        ):
            Master(bad, pool).run()
        assert pool.instantiated == 5 and pool.reused == 0
        Master(good, pool).run()
        assert pool.instantiated == 10 and pool.reused == 0
        Master(good, pool).run()
        assert pool.reused == 5
    finally:
        pool.close()
