"""Packaging: a non-editable install runs from any folder; user scenarios extend shipped ones."""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import tomllib

import pytest
from conftest import ROOT

from cosim import api
from cosim.config import scenario as scenarios


def test_every_package_of_the_source_is_installed():
    """pyproject.toml lists the packages (scenarios/ installs as one of the study's): every
    folder of src/ with an ``__init__.py`` must be among them."""
    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    found = {
        ".".join(p.parent.relative_to(ROOT / "src").parts)
        for p in (ROOT / "src").rglob("__init__.py")
    }
    assert found <= listed, sorted(found - listed)


@pytest.mark.slow
def test_a_non_editable_install_builds_its_fmus_and_runs_helix_from_another_folder(tmp_path):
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
    # -S: no site module, so no .pth file of this checkout's editable install (its finder
    # would serve any module the installed copy lacks); the dependencies come after it
    path = os.pathsep.join([str(target), *site.getsitepackages(), site.getusersitepackages()])
    env = {k: v for k, v in os.environ.items() if k != "COSIM_FMU_DIR"} | {"PYTHONPATH": path}

    def cosim(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-S", "-m", "cosim", *args],
            capture_output=True,
            text=True,
            cwd=elsewhere,
            env=env,
            timeout=300,
        )

    where = subprocess.run(
        [sys.executable, "-S", "-c", "import cosim.run.master as m; print(m.__file__)"],
        capture_output=True,
        text=True,
        cwd=elsewhere,
        env=env,
    )
    assert where.stdout.strip().startswith(str(target)), where.stdout  # not the checkout
    unbuilt = cosim("helix", "--stop", "0.5", "--quiet")  # the message says what to do
    assert unbuilt.returncode == 2, unbuilt.stderr
    assert "python -m cosim build" in unbuilt.stderr and "COSIM_FMU_DIR" in unbuilt.stderr
    built = cosim("build")  # from the installed wrappers, where the engine looks
    assert built.returncode == 0, built.stderr
    assert len(list((elsewhere / "build" / "fmus").glob("*.fmu"))) == 10
    assert (elsewhere / "build" / "fmus" / "contracts.json").is_file()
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
    sc = api.load(mine / "slow-helix.toml")
    shipped = api.load("helix")
    assert sc.stop_time == 2.0 and sc.connections == shipped.connections
    reference = sc.component("reference").parameters
    assert reference["helix_omega"] == 0.25 and reference["path"] == "helix"
    assert [c.role for c in sc.components] == [c.role for c in shipped.components]


def test_a_user_file_of_the_same_name_extends_the_shipped_one_not_itself(tmp_path, monkeypatch):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "helix.toml").write_text('base = "helix.toml"\nstop_time = 3.0\n')
    monkeypatch.setenv("COSIM_SCENARIO_DIR", str(mine))
    sc = api.load("helix")  # the user's folder comes first
    assert sc.path == mine / "helix.toml" and sc.stop_time == 3.0
    assert sc.component("plant").parameters["x0"] == -0.5  # from the shipped helix
    assert "helix" in scenarios.available(api.catalog()) and "_paper" not in scenarios.available(
        api.catalog()
    )
