"""Criteria relative to an event (issue 14, part 2): a window after it, a recovery time
from it, at the event time each run samples."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import ROOT, helix_text, run_cli

from auv_study.metrics import metrics, position_error

PUSH = '[[events]]\nname = "push"\nat = 20.0\ntarget = "plant.X_ext"\nset = 15.0\n'


@pytest.fixture
def pushed(fmu_dir, tmp_path):
    """The helix with a surge force step at 20 s, and a campaign moving it to 20 s or 30 s."""
    (tmp_path / "h.toml").write_text(helix_text() + PUSH)
    (tmp_path / "c.toml").write_text(
        'scenario = "h.toml"\nruns = 1\n[vary]\n"events.push.at" = { values = [20.0, 30.0] }\n'
        "[criteria]\n"
        'max_position_error = { max = 0.5, after_event = "push", window = 10.0 }\n'
        'recovery_time = { max = 8.0, event = "push", within = 0.05 }\n'
        "final_position_error = { max = 0.5 }\n"
    )
    return tmp_path


@pytest.mark.slow
def test_event_criteria_are_measured_from_each_runs_event(pushed):
    done = run_cli("sweep", str(pushed / "c.toml"), "--out", str(pushed / "o"), "--quiet")
    assert done.returncode == 0, done.stderr
    table = pd.read_csv(pushed / "o" / "table.csv").sort_values("events.push.at")
    for _, row in table.iterrows():
        at = row["events.push.at"]
        single = pushed / f"run{at:g}.csv"
        ran = run_cli(
            "run",
            str(pushed / "h.toml"),
            "--out",
            str(single),
            "--quiet",
            "--set",
            f"events.push.at={at}",
        )
        assert ran.returncode == 0, ran.stderr
        df = pd.read_csv(single)
        window = df[(df.time >= at - 1e-9) & (df.time <= at + 10.0 + 1e-9)]
        assert row["max_position_error@push"] == pytest.approx(position_error(window).max())
        expected = metrics(df, event_time=at, within=0.05)["recovery_time"]
        assert row["recovery_time@push"] == pytest.approx(expected, nan_ok=True)
        assert row["max_position_error@push"] > metrics(df)["final_position_error"]
        assert row.passed == (
            row["max_position_error@push"] <= 0.5
            and math.isfinite(row["recovery_time@push"])
            and row["recovery_time@push"] <= 8.0
            and row["final_position_error"] <= 0.5
        )


def test_recovery_time_counts_from_the_event_until_the_error_stays_small():
    from auv_study.metrics import recovery_time

    t = np.arange(0.0, 10.0, 1.0)
    err = np.array([0.0, 0.0, 0.0, 0.9, 0.7, 0.3, 0.1, 0.6, 0.05, 0.01])
    assert recovery_time(t, err, 3.0, 0.5) == 5.0  # below 0.5 for good from t = 8
    assert recovery_time(t, err, 3.0, 1.0) == 0.0  # never above 1.0
    assert math.isnan(recovery_time(t, np.r_[err[:-1], 0.8], 3.0, 0.5))  # never back
    assert math.isnan(recovery_time(t, err, math.nan, 0.5))  # no event


@pytest.mark.parametrize(
    ("criteria", "message"),
    [
        ('recovery_time = { max = 8.0, event = "nosuch" }', "no event 'nosuch' in the scenario"),
        ("max_position_error = { max = 1.0, window = 5.0 }", "window needs after_event"),
        (
            'max_position_error = { max = 1.0, after_event = "push", event = "push" }',
            "give after_event or event, not both",
        ),
        ('recovery_time = { max = 8.0, event = "push", wihtin = 0.1 }', "unknown key 'wihtin'"),
        (
            "settling_time = { max = 8.0, tol = 0.05 }",
            "tol applies to a criterion tied to an event",
        ),
    ],
)
def test_a_bad_event_criterion_is_one_line(pushed, criteria, message):
    bad = pushed / "bad.toml"
    bad.write_text(
        f'scenario = "h.toml"\n[vary]\n"plant.x0" = {{ values = [0.0] }}\n[criteria]\n{criteria}\n'
    )
    done = run_cli("sweep", str(bad), "--out", str(pushed / "b"))
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert message in line, line


@pytest.fixture(scope="module")
def quitter(tmp_path_factory) -> Path:
    """The Quitter probe (FMI 2.0): its step to ``quit_at`` asks to end the run."""
    out = tmp_path_factory.mktemp("quitter")
    script = Path(__file__).parent / "probes" / "quitter.py"
    subprocess.run(
        [sys.executable, str(ROOT / "build.py"), "--script", str(script)]
        + ["--model-id", "Quitter", "--out", str(out)],
        check=True,
        capture_output=True,
    )
    return out / "Quitter.fmu"


def test_a_run_an_fmu_ends_early_is_marked_and_its_late_window_not_judged(
    fmu_dir, quitter, tmp_path
):
    shutil.copy(quitter, tmp_path / "Quitter.fmu")
    (tmp_path / "h.toml").write_text(
        helix_text().replace("stop_time = 60.0", "stop_time = 40.0")
        + '[components.q]\nfmu = "Quitter.fmu"\nparameters = { quit_at = 100.0 }\n'
        + PUSH
    )
    (tmp_path / "c.toml").write_text(
        'scenario = "h.toml"\nruns = 1\n[vary]\n"q.quit_at" = { values = [25.0, 100.0] }\n'
        "[criteria]\n"
        'max_position_error = { max = 5.0, after_event = "push", window = 10.0 }\n'
        "final_position_error = { max = 5.0 }\n"
    )
    done = run_cli("sweep", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"), "--quiet")
    assert done.returncode == 0, done.stderr
    table = pd.read_csv(tmp_path / "o" / "table.csv").set_index("q.quit_at")
    early, full = table.loc[25.0], table.loc[100.0]
    end = 2499 * 0.01  # t_k of the step that asked (not taken): the grid's 24.99
    assert early["ended_early"] == f"q at t = {end!r}"
    assert early["not_judged"] == (
        f"max_position_error@push: its window to t = 30.0 lies past the run's end at t = {end!r}"
    )
    assert math.isnan(early["max_position_error@push"]) and bool(early["passed"])
    assert early["final_position_error"] <= 5.0  # judged on the run as it ended
    assert pd.isna(full["ended_early"]) and pd.isna(full["not_judged"])
    assert full["max_position_error@push"] <= 5.0 and bool(full["passed"])
