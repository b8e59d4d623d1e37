"""The fault-tolerant allocation in the loop (issue 14, part 3): the shipped thruster-loss
scenarios, the plants' health inputs, what reconfiguration does."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import SCENARIOS, run_cli

STATE = ["x", "y", "z", "psi", "u", "w", "r"]


def _pushed_helix(folder, stop: float) -> None:
    """``folder/h.toml``: the helix to ``stop`` with a surge force of 20 N from 1 s."""
    (folder / "h.toml").write_text(
        f'base = "helix.toml"\nname = "h"\nstop_time = {stop}\n[[events]]\nname = "push"\n'
        'at = 1.0\ntarget = "plant.X_ext"\nset = 20.0\n'
    )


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


def test_the_figures_mark_the_events_of_the_runs(fmu_dir, tmp_path):
    from auv_study import figures
    from cosim.tools.plots import plt

    out = tmp_path / "h.csv"
    window = "at=20,until=25,target=plant.X_ext,set=30"
    assert run_cli("run", "helix", "--out", str(out), "--event", window).returncode == 0
    run = figures.read_run(out)
    assert [(e["name"], e["applied_at"], e["restored_at"]) for e in run.attrs["events"]] == [
        ("cli1", 20.0, 25.0)
    ]
    fig, axes = plt.subplots(2, 1)
    figures.mark_events(axes, {"hybrid": run})
    for ax in axes:
        assert [tuple(line.get_xdata()) for line in ax.lines] == [(20.0, 20.0)]
        assert len(ax.patches) == 1  # the window, shaded
    plt.close(fig)
    assert figures.read_run(tmp_path / "h.csv").attrs["events"]  # what compare reads


def test_compare_draws_a_fault_scenarios_figures(fmu_dir, tmp_path):
    done = run_cli(
        "compare", str(SCENARIOS / "helix-thruster-loss.toml"), "--out", str(tmp_path / "c")
    )
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "c" / "errors.png").stat().st_size > 10_000


def test_compare_takes_events_from_the_command_line(fmu_dir, tmp_path):
    from auv_study import figures

    jam = "at=20,target=allocation.T3 -> plant.T3,stuck=0"
    done = run_cli("compare", "helix", "--stop", "30", "--out", str(tmp_path), "--event", jam)
    assert done.returncode == 0, done.stderr
    for controller in ("backstepping", "hybrid"):
        run = figures.read_run(tmp_path / f"helix-{controller}.csv")
        assert [e["target"] for e in run.attrs["events"]] == ["allocation.T3 -> plant.T3"]


def test_a_campaign_runs_its_grid_for_each_controller_and_any_event_target(fmu_dir, tmp_path):
    """controller = [...] runs every grid point for each controller on the same samples; an
    event's target is a campaign variable too (values of strings)."""
    _pushed_helix(tmp_path, stop=4.0)
    (tmp_path / "c.toml").write_text(
        'scenario = "h.toml"\ncontroller = ["hybrid", "backstepping"]\nruns = 2\nseed = 3\n'
        '[vary]\n"plant.x0" = { uniform = [-1.0, 0.0] }\n'
        '"events.push.target" = { values = ["plant.X_ext", "plant.N_ext"] }\n'
    )
    done = run_cli("sweep", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"), "--quiet")
    assert done.returncode == 0, done.stderr
    table = pd.read_csv(tmp_path / "o" / "table.csv")
    assert len(table) == 8 and table.error.isna().all()
    by = {c: t.reset_index(drop=True) for c, t in table.groupby("controller", sort=False)}
    assert list(by) == ["hybrid", "backstepping"]
    assert by["hybrid"]["plant.x0"].equals(by["backstepping"]["plant.x0"])  # same samples
    assert sorted(set(table["events.push.target"])) == ["plant.N_ext", "plant.X_ext"]
    hybrid = by["hybrid"]
    surge = hybrid[hybrid["events.push.target"] == "plant.X_ext"].final_position_error.to_numpy()
    yaw = hybrid[hybrid["events.push.target"] == "plant.N_ext"].final_position_error.to_numpy()
    assert not np.allclose(surge, yaw)  # the target made a difference
    assert table.run_id.is_unique


def test_the_fault_tables_summarize_a_campaign(fmu_dir, tmp_path):
    from auv_study.faults import summary

    table = pd.DataFrame(
        {
            "run_id": list("abcd"),
            "label": ["run"] * 4,
            "controller": ["hybrid", "hybrid", "backstepping", "backstepping"],
            "events.loss.at": [10.0, 30.0, 10.0, 30.0],
            "events.loss.noise.seed": [1, 2, 3, 4],
            "max_position_error@loss": [0.5, 0.25, 9.0, float("nan")],
            "final_position_error": [0.01, 0.02, 3.0, 4.0],
            "passed": [True, True, False, False],
        }
    )
    text = summary(table)
    assert text.splitlines()[0] == (
        "| controller | loss.at | max_position_error@loss | final_position_error | passed |"
    )
    assert "| backstepping | 30.0 | NaN | 4 | 0/1 |" in text
    assert "seed" not in text


def test_a_tune_searches_an_events_field(fmu_dir, tmp_path):
    """The tune's search names an event's field like a parameter; the best set carries it."""
    _pushed_helix(tmp_path, stop=5.0)
    (tmp_path / "t.toml").write_text(
        'scenarios = ["h.toml"]\ncontrollers = ["hybrid"]\ntrials = 3\nseed = 1\n'
        'startup_trials = 3\n[search]\n"events.push.set" = { uniform = [-30.0, 30.0] }\n'
        '[objective]\nmetric = "final_position_error"\n'
    )
    done = run_cli("tune", str(tmp_path / "t.toml"), "--out", str(tmp_path / "o"), "--quiet")
    assert done.returncode == 0, done.stderr
    trials = pd.read_csv(tmp_path / "o" / "trials.csv")
    assert len(trials) == 3 and trials["events.push.set"].between(-30, 30).all()
    assert trials["objective:final_position_error"].nunique() == 3  # the push mattered
    best = (tmp_path / "o" / "best.ssv").read_text()
    assert 'name="events.push.set"' in best
    again = run_cli(
        "run",
        str(tmp_path / "h.toml"),
        "--parameters",
        str(tmp_path / "o" / "best.ssv"),
        "--out",
        str(tmp_path / "b.csv"),
    )
    assert again.returncode == 0, again.stderr
