"""Campaigns: identical tables serially and on a pool, resume by input hash, failures kept."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from conftest import SCENARIOS, run_cli

from cosim.campaigns import campaign

MC = SCENARIOS / "campaigns" / "helix-monte-carlo.toml"


def _table(folder):
    return pd.read_csv(folder / "table.csv").drop(columns=["wall_time"])


@pytest.fixture(scope="module")
def monte_carlo(fmu_dir, tmp_path_factory):
    """The shipped Monte Carlo, 20 runs, on 2 workers and serially."""
    root = tmp_path_factory.mktemp("mc")
    for name, extra in (
        ("2", ["--workers", "2"]),
        ("1", []),
        ("dask", ["--workers", "2", "--dask", "local"]),
    ):
        done = run_cli("sweep", str(MC), "--out", str(root / name), "--runs", "20", *extra)
        assert done.returncode == 0, done.stderr
    return root


@pytest.mark.slow
def test_pool_serial_and_dask_give_identical_tables(monte_carlo):
    pool, serial = _table(monte_carlo / "2"), _table(monte_carlo / "1")
    assert len(pool) == 20
    assert pool.equals(serial)
    assert _table(monte_carlo / "dask").equals(serial)
    assert pool.run_id.is_unique


@pytest.mark.slow
def test_unreachable_scheduler_fails_before_any_run(fmu_dir, tmp_path):
    out = tmp_path / "o"
    done = run_cli("sweep", str(MC), "--out", str(out), "--scheduler", "tcp://127.0.0.1:9")
    assert done.returncode == 2 and "unreachable" in done.stderr
    assert not (out / "runs.jsonl").exists()


@pytest.mark.slow
def test_table_summary_and_plot(monte_carlo):
    table = _table(monte_carlo / "2")
    for column in (
        "plant.x0",
        "plant.m11",
        "rms_position_error_after",
        "peak_thrust",
        "passed",
        "error",
    ):
        assert column in table
    summary = json.loads((monte_carlo / "2" / "summary.json").read_text())
    assert summary["runs"] == 20 and summary["passed"] == int(table.passed.sum())
    assert (monte_carlo / "2" / "metrics.png").stat().st_size > 10_000
    # the varied inputs are really in the runs: x0 spans its range
    assert table["plant.x0"].between(-1.5, 0.5).all() and table["plant.x0"].std() > 0.2


def test_resume_runs_only_what_is_missing(fmu_dir, tmp_path):
    assert 'scenario = "../helix-controller.toml"' in MC.read_text()
    text = MC.read_text().replace(
        'scenario = "../helix-controller.toml"',
        f'scenario = "{SCENARIOS / "helix-controller.toml"}"',
    )
    path = tmp_path / "mc.toml"
    path.write_text("stop_time = 5.0\n" + text)
    out = tmp_path / "out"
    assert run_cli("sweep", str(path), "--out", str(out), "--runs", "2").returncode == 0
    first = (out / "runs.jsonl").read_text().splitlines()
    done = run_cli("sweep", str(path), "--out", str(out), "--runs", "4")
    assert done.returncode == 0, done.stderr
    lines = (out / "runs.jsonl").read_text().splitlines()
    assert lines[:2] == first and len(lines) == 4  # two kept, two new
    again = run_cli("sweep", str(path), "--out", str(out), "--runs", "4")
    assert again.returncode == 0 and len((out / "runs.jsonl").read_text().splitlines()) == 4


def test_a_diverging_run_is_recorded_and_the_others_go_on(fmu_dir, tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(
        f'scenario = "{SCENARIOS / "helix.toml"}"\nstop_time = 2.0\n'
        '[vary]\n"smc.k_s_u" = {{ values = [320.0, 1e150, 330.0] }}\n'.replace("{{", "{").replace(
            "}}", "}"
        )
    )
    done = run_cli("sweep", str(path), "--out", str(tmp_path / "o"))
    assert done.returncode == 0, done.stderr
    table = pd.read_csv(tmp_path / "o" / "table.csv")
    assert len(table) == 3
    assert table.error.fillna("").str.contains("diverged").tolist() == [False, True, False]
    assert table.passed.tolist() == [True, False, True]


@pytest.mark.parametrize(
    ("vary", "needle"),
    [
        ('"plant.nope" = { values = [1.0] }', "nope"),
        ('"nocomp.x0" = { values = [1.0] }', "nocomp"),
        ('"plant.x0" = { range = [1.0, 2.0, 0] }', "count"),
        ('"plant.x0" = { uniform = [2.0, 1.0] }', "low <= high"),
        ('"plant.x0" = { normal = [0.0, -1.0] }', "deviation"),
        ('"plant.x0" = { gamma = [1.0] }', "gamma"),
        ('"plant.x0" = { same_as = "plant.y0" }', "same_as"),
        ('"plant.x0" = { same_as = ["plant.y0"] }\n"plant.y0" = { values = [1.0] }', "same_as"),
        ('"plant.x0" = { same_as = "plant.y0" }\n"plant.y0" = { same_as = "plant.x0" }', "same_as"),
        ('"plant.x0" = { values = [1.0] }\n[criteria.x]\n', "criteria.x"),
    ],
)
def test_bad_campaigns_fail_before_any_run(fmu_dir, tmp_path, vary, needle):
    path = tmp_path / "bad.toml"
    path.write_text(f'scenario = "{SCENARIOS / "helix.toml"}"\n[vary]\n{vary}\n')
    out = tmp_path / "o"
    done = run_cli("sweep", str(path), "--out", str(out))
    assert done.returncode == 2 and needle in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert not (out / "runs.jsonl").exists()


def test_repeated_grid_points_are_distinct_runs(tmp_path):
    path = tmp_path / "grid.toml"
    path.write_text('scenario = "helix"\nruns = 3\n[vary]\n"plant.x0" = { values = [0.0, 1.0] }\n')
    ids = [s.run_id for s in campaign.load(path).specs()]
    assert len(ids) == 6 and len(set(ids)) == 6


def test_a_campaign_whose_runs_all_fail_still_gives_its_table(fmu_dir, tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(
        f'scenario = "{SCENARIOS / "helix.toml"}"\nstop_time = 1.0\n[vary]\n'
        '"smc.k_s_u" = { values = [1e150] }\n'
    )
    done = run_cli("sweep", str(path), "--out", str(tmp_path / "o"))
    assert done.returncode == 0, done.stderr
    assert "0/1 runs passed" in done.stdout
    assert (tmp_path / "o" / "metrics.png").is_file()


def test_a_huge_but_finite_metric_still_gives_the_figure(fmu_dir, tmp_path):
    """A gain of 1e12 sends the vehicle 1e39 m away in 2 s without overflowing: the
    histogram of one such value has no 20 finite bins, and the figure must not fail."""
    path = tmp_path / "c.toml"
    path.write_text(
        f'scenario = "{SCENARIOS / "helix.toml"}"\nstop_time = 2.0\n[vary]\n'
        '"smc.k_s_u" = { values = [1e12] }\n'
    )
    done = run_cli("sweep", str(path), "--out", str(tmp_path / "o"))
    assert done.returncode == 0, done.stderr
    assert pd.read_csv(tmp_path / "o" / "table.csv").final_position_error[0] > 1e30
    assert (tmp_path / "o" / "metrics.png").is_file()


@pytest.mark.parametrize(
    ("plant", "needle"),
    [
        ('"NoSuchPlant"', "not found"),
        ("3", "replace.plant must be an FMU name or path"),
        ('"x.fmu", nobody = "y.fmu"', "no component plays the role or is called 'nobody'"),
    ],
)
def test_a_bad_campaign_plant_is_one_line_before_any_run(fmu_dir, tmp_path, plant, needle):
    path = tmp_path / "c.toml"
    path.write_text(
        f'scenario = "{SCENARIOS / "helix.toml"}"\nstop_time = 1.0\n'
        f'replace = {{ plant = {plant} }}\n[vary]\n"plant.x0" = {{ values = [0.0] }}\n'
    )
    done = run_cli("sweep", str(path), "--out", str(tmp_path / "o"))
    assert done.returncode == 2 and needle in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and not (tmp_path / "o").exists()


def test_tradeoff_campaign_is_a_grid_with_a_baseline():
    plan = campaign.load(SCENARIOS / "campaigns" / "neuron-tradeoff.toml")
    specs = plan.specs()
    assert len(specs) == 4 * 4 * 3 + 1 and specs[-1].controller == "backstepping"
    assert all(s.inputs["velocity.B"] == s.inputs["velocity.D"] for s in specs[:-1])
    assert [s.run_id for s in specs] == [s.run_id for s in plan.specs()]  # stable identity


@pytest.mark.parametrize(
    "path", sorted((SCENARIOS / "campaigns").glob("*.toml")), ids=lambda p: p.stem
)
def test_every_shipped_campaign_can_run(fmu_dir, path):
    """Each shipped campaign loads and every run of it can be prepared (before any runs)."""
    from cosim.campaigns import sweep

    plan = campaign.load(path)
    assert plan.count() >= 1
    sweep.check(plan)
