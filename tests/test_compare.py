"""``python -m cosim compare``: files, figures, metrics, and the paper's comparison."""

from __future__ import annotations

import json
import math

import pandas as pd
import pytest
from conftest import run_cli

from auv_study.metrics import metrics

FIGURES = ("trajectory.png", "errors.png", "velocities.png", "thrusters.png")


@pytest.fixture(scope="module")
def compared(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("compare") / "bl"
    done = run_cli("compare", "broken-line", "--stop", "12", "--out", str(out))
    return done, out


def test_compare_writes_csvs_metrics_and_figures(compared):
    done, out = compared
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == str(out)
    for ctrl in ("backstepping", "hybrid"):
        assert (out / f"broken-line-{ctrl}.csv").is_file()
    for name in FIGURES:
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    table = json.loads((out / "metrics.json").read_text())
    assert set(table) == {"backstepping", "hybrid"}
    # metrics.json is the one metrics function applied to the CSVs
    df = pd.read_csv(out / "broken-line-hybrid.csv")
    expected = metrics(df)
    assert table["hybrid"].keys() == expected.keys()
    for key, value in expected.items():
        got = math.nan if table["hybrid"][key] is None else table["hybrid"][key]  # JSON null
        assert got == pytest.approx(value, nan_ok=True), key
    assert "peak_u_c_start" in done.stdout  # the printed table


def test_compare_names_scenario_and_controller_on_failure(fmu_dir, tmp_path):
    done = run_cli(
        "compare",
        "helix",
        "--controllers",
        "hybrid,nosuch",
        "--stop",
        "1",
        "--out",
        str(tmp_path / "c"),
    )
    assert done.returncode == 2
    line = done.stderr.strip()
    assert "nosuch" in line and "helix" in line and len(line.splitlines()) == 1


def test_compare_plants_runs_one_controller_against_each_plant(fmu_dir, tmp_path):
    plants = [str(fmu_dir / f"{p}.fmu") for p in ("AUVPlant", "AUVPlantCoupled")]
    out = tmp_path / "plants"
    done = run_cli(
        "compare-plants",
        "helix",
        "--plant",
        plants[0],
        "--plant",
        plants[1],
        "--stop",
        "20",
        "--out",
        str(out),
    )
    assert done.returncode == 0, done.stderr
    table = json.loads((out / "metrics.json").read_text())
    assert set(table) == {"AUVPlant", "AUVPlantCoupled"}
    # the unmodelled sway of the coupled plant costs tracking accuracy
    assert (
        table["AUVPlantCoupled"]["final_position_error"]
        > 10 * table["AUVPlant"]["final_position_error"]
    )
    for name in FIGURES:
        assert (out / name).is_file()
    assert "fraction_over_limit" in done.stdout
