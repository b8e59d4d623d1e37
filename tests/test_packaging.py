"""Packaging: a non-editable install runs from any folder; user scenarios extend shipped ones."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest
from conftest import ROOT

from cosim.config import scenario as scenarios


@pytest.mark.slow
def test_a_non_editable_install_runs_helix_from_another_folder(fmu_dir, tmp_path):
    target, elsewhere, source = tmp_path / "site", tmp_path / "elsewhere", tmp_path / "src"
    elsewhere.mkdir()
    # a copy of the tracked files: pip's build leaves build/ and egg-info beside the source
    tracked = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    for name in tracked:
        (source / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, source / name)
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--target",
            str(target),
            str(source),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    assert (target / "auv_study" / "scenarios" / "helix.toml").is_file()
    env = {**os.environ, "PYTHONPATH": str(target), "COSIM_FMU_DIR": str(fmu_dir)}

    def cosim(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "cosim", *args],
            capture_output=True,
            text=True,
            cwd=elsewhere,
            env=env,
            timeout=300,
        )

    where = subprocess.run(
        [sys.executable, "-c", "import cosim; print(cosim.__file__)"],
        capture_output=True,
        text=True,
        cwd=elsewhere,
        env=env,
    )
    assert where.stdout.strip().startswith(str(target)), where.stdout  # not the checkout
    listed = cosim("list")
    assert listed.returncode == 0 and "helix " in listed.stdout, listed.stderr
    run = cosim("helix", "--stop", "0.5", "--quiet")
    assert run.returncode == 0, run.stderr
    assert (elsewhere / "results" / "helix-hybrid.csv").is_file()
    replay = cosim("helix-replay", "--stop", "0.5", "--quiet")  # its log is installed too
    assert replay.returncode == 0, replay.stderr


def test_a_user_scenario_extends_the_shipped_helix_from_its_own_folder(fmu_dir, tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "slow-helix.toml").write_text(
        'base = "helix.toml"\nname = "slow-helix"\nstop_time = 2.0\n'
        "[components.reference]\nparameters = { helix_omega = 0.25 }\n"
    )
    sc = scenarios.load(mine / "slow-helix.toml")
    shipped = scenarios.load("helix")
    assert sc.stop_time == 2.0 and sc.connections == shipped.connections
    reference = sc.component("reference").parameters
    assert reference["helix_omega"] == 0.25 and reference["path"] == "helix"
    assert [c.role for c in sc.components] == [c.role for c in shipped.components]


def test_a_user_file_of_the_same_name_extends_the_shipped_one_not_itself(tmp_path, monkeypatch):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "helix.toml").write_text('base = "helix.toml"\nstop_time = 3.0\n')
    monkeypatch.setenv("COSIM_SCENARIO_DIR", str(mine))
    sc = scenarios.load("helix")  # the user's folder comes first
    assert sc.path == mine / "helix.toml" and sc.stop_time == 3.0
    assert sc.component("plant").parameters["x0"] == -0.5  # from the shipped helix
    assert "helix" in scenarios.available() and "_paper" not in scenarios.available()
