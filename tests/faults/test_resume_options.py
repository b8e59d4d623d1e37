"""Resume knows the engine options that decide an outcome (issue 25, item 5): rows a
run timeout decided run again when the timeout changes, with one line saying so; a tune,
which cannot run a finished trial again, refuses to mix two timeouts."""

from __future__ import annotations

import pandas as pd
from conftest import SCENARIOS, run_cli

TINY_TUNE = """
scenarios = ["helix"]
controllers = ["hybrid"]
stop_time = 0.5
trials = 2
seed = 3
startup_trials = 2

[search]
"velocity.k_v" = { log_uniform = [0.05, 5.0] }

[objective]
metric = "final_position_error"
"""


def _campaign(tmp_path, timeout: str):
    path = tmp_path / "c.toml"
    path.write_text(
        f'scenario = "{SCENARIOS / "helix.toml"}"\nstop_time = 0.5\nrun_timeout = {timeout}\n'
        '[vary]\n"smc.k_s_u" = { values = [1.0, 2.0] }\n'
    )
    return path


def test_rows_a_timeout_decided_run_again_when_it_changes(fmu_dir, tmp_path):
    campaign, out = _campaign(tmp_path, "1e-9"), tmp_path / "o"
    first = run_cli("sweep", str(campaign), "--out", str(out))
    assert first.returncode == 0, first.stderr
    table = pd.read_csv(out / "table.csv")
    assert table.error.str.contains("timed out after 1e-09 s").all()
    assert (table.run_timeout == 1e-9).all()
    same = run_cli("sweep", str(campaign), "--out", str(out))
    assert same.returncode == 0 and "rerun: another run_timeout" not in same.stderr
    again = run_cli("sweep", str(campaign), "--out", str(out), "--run-timeout", "300")
    assert again.returncode == 0, again.stderr
    assert "sweep: 2 runs rerun: another run_timeout decided them (now 300 s)" in again.stderr
    table = pd.read_csv(out / "table.csv")
    assert table.error.isna().all() and (table.run_timeout == 300).all()
    assert len(table) == 2 and table.run_id.is_unique
    kept = run_cli("sweep", str(campaign), "--out", str(out), "--run-timeout", "100")
    assert kept.returncode == 0 and "rerun: another run_timeout" not in kept.stderr
    assert "2 finished runs kept" in kept.stderr  # finished runs stay whatever the timeout


def test_a_tune_refuses_to_mix_two_timeouts_once_a_trial_timed_out(fmu_dir, tmp_path):
    spec, out = tmp_path / "t.toml", tmp_path / "o"
    spec.write_text(TINY_TUNE)
    first = run_cli("tune", str(spec), "--out", str(out), "--quiet", "--run-timeout", "1e-9")
    assert first.returncode == 1, first.stderr  # every trial timed out: none feasible
    assert "timed out after 1e-09 s (run_timeout)" in first.stderr
    line = run_cli(
        "tune", str(spec), "--out", str(out), "--quiet", "--run-timeout", "60", "--trials", "3"
    )
    assert line.returncode == 2, line.stderr
    assert "2 finished trials timed out under run_timeout 1e-09 s" in line.stderr
    assert line.stderr.count("\n") == 1
