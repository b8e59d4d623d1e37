"""Resume never mixes inputs (issue 13, family 1): runs are fingerprinted by the scenario's
content, the FMUs and the engine; runs that could not run are retried."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pandas as pd
import pytest
from conftest import ROOT, helix_text, run_cli

from cosim.fmi import fingerprint


def _campaign(folder, radius: float = 1.0, plant: str | None = None):
    """A 3-run campaign of a 1 s helix copied into ``folder`` (its radius, its plant)."""
    folder.mkdir(parents=True, exist_ok=True)
    text = helix_text().replace("stop_time = 60.0", "stop_time = 1.0")
    text = text.replace("helix_radius = 1.0", f"helix_radius = {radius}")
    if plant is not None:
        text = text.replace('fmu = "AUVPlant"', f'fmu = "{plant}"')
    (folder / "h.toml").write_text(text)
    (folder / "c.toml").write_text(
        'scenario = "h.toml"\nruns = 3\nseed = 1\n'
        '[vary]\n"plant.x0" = { uniform = [-1.0, 0.0] }\n'
        "[criteria]\nfinal_position_error = { max = 10.0 }\n"
    )
    return folder / "c.toml"


def _rows(out):
    return [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]


def test_a_changed_scenario_is_refused_then_rerun_on_request(fmu_dir, tmp_path):
    spec, out = _campaign(tmp_path / "c"), tmp_path / "out"
    assert run_cli("sweep", str(spec), "--out", str(out)).returncode == 0
    before = pd.read_csv(out / "table.csv")
    _campaign(tmp_path / "c", radius=1.5)  # the scenario's content changes, its path not
    refused = run_cli("sweep", str(spec), "--out", str(out))
    assert refused.returncode == 2, refused.stderr
    (line,) = refused.stderr.strip().splitlines()
    assert "3 finished runs were made with other inputs (scenario h.toml changed)" in line
    assert "--rerun-changed" in line
    assert pd.read_csv(out / "table.csv").equals(before)  # untouched
    again = run_cli("sweep", str(spec), "--out", str(out), "--rerun-changed")
    assert again.returncode == 0, again.stderr
    assert "0 finished runs kept, 0 retried (could not run there), 3 rerun" in again.stderr
    after = pd.read_csv(out / "table.csv")
    assert (after.final_position_error != before.final_position_error).all()
    assert len(_rows(out)) == 6 and len(after) == 3  # appended; the table has the new ones


@pytest.mark.slow
def test_an_unchanged_resume_runs_nothing_and_says_so(fmu_dir, tmp_path):
    spec, out = _campaign(tmp_path / "c"), tmp_path / "out"
    assert run_cli("sweep", str(spec), "--out", str(out)).returncode == 0
    again = run_cli("sweep", str(spec), "--out", str(out))
    assert again.returncode == 0, again.stderr
    assert "3 finished runs kept, 0 retried" in again.stderr and len(_rows(out)) == 3


def test_a_run_that_could_not_run_is_retried_and_a_failed_run_is_kept(fmu_dir, tmp_path):
    spec, out = _campaign(tmp_path / "c"), tmp_path / "out"
    assert run_cli("sweep", str(spec), "--out", str(out)).returncode == 0
    rows = _rows(out)
    rows[0].update(
        error="cannot write x: No space left on device", error_kind="environment", passed=False
    )
    rows[1].update(error="plant: fmi2DoStep failed", error_kind="run", passed=False)
    (out / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    again = run_cli("sweep", str(spec), "--out", str(out))
    assert again.returncode == 0, again.stderr
    assert "2 finished runs kept, 1 retried" in again.stderr
    table = pd.read_csv(out / "table.csv").set_index("run_id")
    assert pd.isna(table.loc[rows[0]["run_id"], "error"])  # ran again, fine this time
    assert table.loc[rows[1]["run_id"], "error"] == "plant: fmi2DoStep failed"  # kept


def _build_plant(out):
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "build.py"),
            "--script",
            str(ROOT / "fmus" / "auv_plant.py"),
            "--model-id",
            "AUVPlant",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return out / "AUVPlant.fmu"


def test_an_fmu_rebuilt_from_the_same_code_has_the_same_fingerprint(fmu_dir, tmp_path):
    a, b = _build_plant(tmp_path / "a"), _build_plant(tmp_path / "b")
    assert a.read_bytes() != b.read_bytes()  # a new GUID and date each build
    assert (
        fingerprint.fmu_digest(a)
        == fingerprint.fmu_digest(b)
        == fingerprint.fmu_digest(fmu_dir / "AUVPlant.fmu")
    )
    assert fingerprint.fmu_digest(a) != fingerprint.fmu_digest(fmu_dir / "AUVPlantCurrent.fmu")


@pytest.mark.slow
def test_another_fmu_under_the_same_name_is_refused_naming_it(fmu_dir, tmp_path):
    spec, out = _campaign(tmp_path / "c", plant="My.fmu"), tmp_path / "out"
    shutil.copy(fmu_dir / "AUVPlant.fmu", tmp_path / "c" / "My.fmu")
    assert run_cli("sweep", str(spec), "--out", str(out)).returncode == 0
    shutil.copy(fmu_dir / "AUVPlantCurrent.fmu", tmp_path / "c" / "My.fmu")
    refused = run_cli("sweep", str(spec), "--out", str(out))
    assert refused.returncode == 2
    assert "My.fmu (plant) changed" in refused.stderr


@pytest.mark.slow
def test_results_of_an_older_version_without_fingerprints_are_refused(fmu_dir, tmp_path):
    spec, out = _campaign(tmp_path / "c"), tmp_path / "out"
    assert run_cli("sweep", str(spec), "--out", str(out)).returncode == 0
    rows = _rows(out)
    for row in rows:
        del row["fingerprint"]
    (out / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    (out / "fingerprint.json").unlink()
    refused = run_cli("sweep", str(spec), "--out", str(out))
    assert refused.returncode == 2 and "an older version" in refused.stderr


@pytest.mark.slow
def test_a_tune_refuses_a_folder_made_with_another_fmu(fmu_dir, tmp_path):
    folder = tmp_path / "t"
    _campaign(folder, plant="My.fmu")
    shutil.copy(fmu_dir / "AUVPlant.fmu", folder / "My.fmu")
    (folder / "t.toml").write_text(
        'scenarios = ["h.toml"]\ncontrollers = ["hybrid"]\ntrials = 2\nseed = 1\n'
        '[search]\n"velocity.k_v" = { uniform = [0.5, 1.5] }\n'
        '[objective]\nmetric = "final_position_error"\naggregate = "max"\n'
    )
    first = run_cli("tune", str(folder / "t.toml"), "--out", str(tmp_path / "o"), "--quiet")
    assert first.returncode == 0, first.stderr
    shutil.copy(fmu_dir / "AUVPlantCurrent.fmu", folder / "My.fmu")
    again = run_cli("tune", str(folder / "t.toml"), "--out", str(tmp_path / "o"), "--quiet")
    assert again.returncode == 2 and "My.fmu (plant) changed" in again.stderr


def test_an_input_changed_while_the_campaign_runs_is_not_run_with(fmu_dir, tmp_path):
    """A run checks, before it starts, that its scenario and FMUs are still what the
    campaign was fingerprinted with; if not, it could not run (environment): retried."""
    from cosim.campaigns import campaign as campaigns
    from cosim.campaigns import sweep
    from cosim.campaigns.jobs import evaluate

    spec = _campaign(tmp_path / "c")
    plan = campaigns.load(spec)
    depends = sweep.check(plan)
    first = plan.specs()[0]
    _campaign(tmp_path / "c", radius=1.5)  # edited after the campaign started
    row = evaluate(sweep.job(plan, first, depends))
    assert row["error_kind"] == "environment"
    assert row["error"] == "inputs changed during the campaign: scenario h.toml changed"


@pytest.mark.slow
def test_an_interrupted_rerun_of_changed_runs_still_names_what_changed(fmu_dir, tmp_path):
    spec, out = _campaign(tmp_path / "c"), tmp_path / "out"
    assert run_cli("sweep", str(spec), "--out", str(out)).returncode == 0
    old = _rows(out)[0]["fingerprint"]
    _campaign(tmp_path / "c", radius=1.5)
    assert run_cli("sweep", str(spec), "--out", str(out), "--rerun-changed").returncode == 0
    rows = _rows(out)[-3:]
    rows[0]["fingerprint"] = old  # as if the rerun had been interrupted before this one
    (out / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    refused = run_cli("sweep", str(spec), "--out", str(out))
    assert refused.returncode == 2
    assert "1 finished runs were made with other inputs (scenario h.toml changed)" in (
        refused.stderr
    )


@pytest.mark.slow
def test_a_run_timeout_counts_the_run_not_the_start_of_its_worker(fmu_dir, tmp_path):
    spec = _campaign(tmp_path / "c")
    spec.write_text(spec.read_text().replace("runs = 3", "runs = 3\nrun_timeout = 3.0"))
    done = run_cli("sweep", str(spec), "--out", str(tmp_path / "o"), "--workers", "2")
    assert done.returncode == 0, done.stderr
    assert pd.read_csv(tmp_path / "o" / "table.csv").error.isna().all()


@pytest.mark.slow
def test_a_campaign_on_an_ssp_archive_resumes_with_the_same_fingerprint(fmu_dir, tmp_path):
    """An archive is extracted anew for every run: its FMUs are named inside the archive."""
    ssp = tmp_path / "h.ssp"
    assert run_cli("export-ssp", "helix", "--out", str(ssp)).returncode == 0
    spec = tmp_path / "c.toml"
    spec.write_text(
        'scenario = "h.ssp"\nstop_time = 0.2\n[vary]\n"plant.x0" = { values = [0.0, -0.5] }\n'
    )
    out = tmp_path / "o"
    first = run_cli("sweep", str(spec), "--out", str(out))
    assert first.returncode == 0, first.stderr
    again = run_cli("sweep", str(spec), "--out", str(out))
    assert again.returncode == 0 and "2 finished runs kept, 0 retried" in again.stderr
    parts = json.loads((out / "fingerprint.json").read_text())
    (stamp,) = parts
    assert any(k.startswith("FMU h.ssp:resources/") for k in parts[stamp])


@pytest.mark.parametrize("gone", ["parameter set", "scenario file"])
def test_a_file_gone_while_the_campaign_runs_is_an_environment_row(fmu_dir, tmp_path, gone):
    """A controller's SSP parameter set or the scenario itself missing when the run starts
    (a network share away for a moment): the run could not run here, and is retried."""
    from cosim.campaigns.jobs import Job, evaluate
    from cosim.config.parameters import ssv_bytes

    _campaign(tmp_path)
    scenario = tmp_path / "h.toml"
    (tmp_path / "gains.ssv").write_bytes(ssv_bytes({"velocity.k_v": 1.5}, "gains"))
    scenario.write_text(
        scenario.read_text() + '\n[controllers.tuned]\nparameter_set = "gains.ssv"\n'
    )
    job = Job("r1", scenario, controller="tuned")
    assert evaluate(job)["error"] == ""
    (tmp_path / "gains.ssv" if gone == "parameter set" else scenario).unlink()
    row = evaluate(job)
    assert f"{gone} {tmp_path}" in row["error"] and "not found" in row["error"]
    assert row["error_kind"] == "environment"
