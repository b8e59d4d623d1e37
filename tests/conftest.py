"""Shared fixtures: one fresh build of the FMUs per test session."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
MODEL_IDS = (
    "ReferenceTrajectory", "NeuroVelocityController", "AdaptiveSMC", "ThrusterAllocation",
    "AUVPlant", "AUVPlantCurrent", "AUVPlantCoupled", "AUVPlantRealistic",
)
PLANTS = ("AUVPlant", "AUVPlantCurrent", "AUVPlantCoupled", "AUVPlantRealistic")


def helix_text() -> str:
    """The helix scenario as one self-contained file (``helix.toml`` extends
    ``_paper.toml``): for tests that copy it and change its text. A test checks it loads
    to the same scenario as ``helix.toml``."""
    base = (SCENARIOS / "_paper.toml").read_text()
    reference = 'role = "reference"\n'
    plant = 'role = "plant"\n'
    assert reference in base and plant in base
    return ('name = "helix"\n'
            'description = "Section 5.2: helix x=sin(0.5t), y=-cos(0.5t), z=0.2t, psi=0.5t; '
            '60 s"\nstop_time = 60.0\n' + base
            .replace(reference, reference + 'parameters = { path = "helix", helix_radius = 1.0, '
                     'helix_omega = 0.5, helix_climb = 0.2 }\n')
            .replace(plant, plant + "parameters = { x0 = -0.5, y0 = 0.5, z0 = 0.0, psi0 = 0.0 }\n"))


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """Folder with the FMUs, built by ``build.py`` for this session.

    ``COSIM_FMU_DIR`` points the master (in this process and in subprocesses) at it.
    """
    out = tmp_path_factory.mktemp("fmus")
    subprocess.run([sys.executable, str(ROOT / "build.py"), "--out", str(out)], check=True,
                   capture_output=True)
    os.environ["COSIM_FMU_DIR"] = str(out)
    return out


def run_cli(*args: str, cwd: Path | None = None,
            tmpdir: Path | None = None) -> subprocess.CompletedProcess:
    """Run ``python -m cosim ARGS`` and capture its output.

    With ``tmpdir`` the command gets that folder (created) as its own ``TMPDIR``, and the
    folder must be empty again when it ends: nothing temporary is left behind.
    """
    env = os.environ.copy()
    if tmpdir is not None:
        tmpdir.mkdir(parents=True, exist_ok=True)
        env["TMPDIR"] = str(tmpdir)
    done = subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=600)
    if tmpdir is not None:
        left = sorted(p.name for p in tmpdir.iterdir())
        assert not left, f"temporary files left behind: {left}"
    return done


def pytest_addoption(parser):
    parser.addoption("--bless", action="store_true",
                     help="rewrite tests/goldens from this code's runs (test_goldens.py)")


_EXIT_STATUS = [0]


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS[0] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """End the test process without interpreter teardown (see cosim.cli.exit_with).

    The tests load pythonfmu FMUs into this interpreter; its teardown can corrupt the heap
    after every result is reported. The reported exit status is kept.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_EXIT_STATUS[0])
