"""The fault-tolerant allocation in the loop (issue 14, part 3): the shipped thruster-loss
scenarios, the plants' health inputs, what reconfiguration does."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import SCENARIOS, run_cli

STATE = ["x", "y", "z", "psi", "u", "w", "r"]


def _run(tmp_path, scenario, *extra) -> pd.DataFrame:
    out = tmp_path / f"{len(list(tmp_path.glob('*.csv')))}.csv"
    done = run_cli("run", str(scenario), "--out", str(out), "--quiet", *extra)
    assert done.returncode == 0, done.stderr
    return pd.read_csv(out)


def test_a_lost_vertical_thruster_is_fully_compensated(fmu_dir, tmp_path):
    """Thruster 3 lost at 20 s, the allocation told: thruster 4 doubles and the vehicle
    moves exactly as with all four (pitch is not modelled)."""
    lost = _run(tmp_path, SCENARIOS / "helix-vertical-loss.toml")
    healthy = _run(tmp_path, "helix")
    after = lost.time > 20.0 + 1e-9
    assert (lost.loc[after, "T3"] == 0.0).all()
    np.testing.assert_array_equal(lost.loc[after, "T4"], 2.0 * healthy.loc[after, "T4"])
    for column in STATE:
        np.testing.assert_array_equal(lost[column], healthy[column])
    assert (lost["tau_Z_unmet"] == 0.0).all()


def test_a_blind_allocation_loses_the_thrust_the_plant_cannot_give(fmu_dir, tmp_path):
    """Without reconfiguration the allocation keeps commanding thruster 1, the plant
    delivers none of it (as if the connection were stuck at 0), and the unmet surge shows."""
    blind = _run(tmp_path, SCENARIOS / "helix-thruster-loss.toml", "--controller", "hybrid-blind")
    stuck = _run(tmp_path, "helix", "--event", "at=20,target=allocation.T1 -> plant.T1,stuck=0")
    after = blind.time > 20.0 + 1e-9
    assert (blind.loc[after, "T1"].abs() > 0).any()
    for column in STATE:
        np.testing.assert_array_equal(blind[column], stuck[column])
    assert (blind.loc[after, "tau_X_unmet"].abs() > 1.0).any()
    assert (blind.loc[~after, ["tau_X_unmet", "tau_Z_unmet", "tau_N_unmet"]] == 0.0).all().all()


@pytest.mark.parametrize("priority", [1.0, 0.0])
def test_a_reconfigured_allocation_never_commands_the_lost_thruster(fmu_dir, tmp_path, priority):
    table = _run(
        tmp_path,
        SCENARIOS / "helix-thruster-loss.toml",
        "--set",
        f"allocation.yaw_priority={priority}",
    )
    after = table.time > 20.0 + 1e-9
    assert (table.loc[after, "T1"] == 0.0).all() and (table.loc[after, "T2"] != 0.0).any()
    # what it cannot give: with yaw first the yaw moment is met, with surge first the surge
    met = "tau_N_unmet" if priority == 1.0 else "tau_X_unmet"
    other = "tau_X_unmet" if priority == 1.0 else "tau_N_unmet"
    assert table.loc[after, met].abs().max() == pytest.approx(0.0, abs=1e-9)
    assert table.loc[after, other].abs().max() > 1.0
