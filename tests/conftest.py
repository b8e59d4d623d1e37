"""Shared fixtures: one fresh build of the FMUs per test session."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
MODEL_IDS = (
    "ReferenceTrajectory",
    "NeuroVelocityController",
    "AdaptiveSMC",
    "ThrusterAllocation",
    "AUVController",
    "ThrusterHealth",
    "AUVPlant",
    "AUVPlantCurrent",
    "AUVPlantCoupled",
    "AUVPlantRealistic",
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
    return (
        'name = "helix"\n'
        'description = "Section 5.2: helix x=sin(0.5t), y=-cos(0.5t), z=0.2t, psi=0.5t; '
        '60 s"\nstop_time = 60.0\n'
        + base.replace(
            reference,
            reference + 'parameters = { path = "helix", helix_radius = 1.0, '
            "helix_omega = 0.5, helix_climb = 0.2 }\n",
        ).replace(plant, plant + "parameters = { x0 = -0.5, y0 = 0.5, z0 = 0.0, psi0 = 0.0 }\n")
    )


@pytest.fixture(autouse=True)
def own_tmpdir(tmp_path_factory, monkeypatch) -> Path:
    """Every test gets its own ``TMPDIR`` (this process's ``tempfile`` and its
    subprocesses'): what a test leaves in the temporary folder is its own, and runs beside
    it (another test session, a campaign) never show up in its counts."""
    folder = tmp_path_factory.mktemp("tmpdir")
    monkeypatch.setenv("TMPDIR", str(folder))
    monkeypatch.setattr(tempfile, "tempdir", None)  # gettempdir() reads TMPDIR again
    return folder


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """Folder with the FMUs, built by ``build.py`` for this session.

    ``COSIM_FMU_DIR`` points the master (in this process and in subprocesses) at it.
    """
    out = tmp_path_factory.mktemp("fmus")
    subprocess.run(
        [sys.executable, str(ROOT / "build.py"), "--out", str(out)], check=True, capture_output=True
    )
    os.environ["COSIM_FMU_DIR"] = str(out)
    return out


@pytest.fixture(scope="session")
def fmu3_dir(tmp_path_factory) -> Path:
    """Folder with the same FMUs built as FMI 3.0 co-simulation FMUs (``build.py
    --fmi-version 3``), for this session."""
    out = tmp_path_factory.mktemp("fmus3")
    subprocess.run(
        [sys.executable, str(ROOT / "build.py"), "--fmi-version", "3", "--out", str(out)],
        check=True,
        capture_output=True,
    )
    return out


@pytest.fixture(scope="session")
def probe_fmus(tmp_path_factory) -> Path:
    """Folder with the probe FMUs of ``tests/probes``: ``Clock`` (its output is its time),
    ``Echo`` (its outputs are the inputs and parameters it was given) and ``Sleeper`` (a
    clock whose step at ``sleep_at`` takes ``sleep_s`` longer)."""
    out = tmp_path_factory.mktemp("probes")
    for model_id in ("Clock", "Echo", "Sleeper"):
        script = ROOT / "tests" / "probes" / f"{model_id.lower()}.py"
        subprocess.run(
            [sys.executable, str(ROOT / "build.py"), "--script", str(script)]
            + ["--model-id", model_id, "--out", str(out)],
            check=True,
            capture_output=True,
        )
    return out


@pytest.fixture(scope="session")
def foreign_plants(tmp_path_factory) -> dict[str, Path]:
    """The foreign plant of ``tests/foreign_plant`` (C, Modelica-style names), built for
    this session: ``me2`` and ``me3`` offer Model Exchange only (FMI 2.0, 3.0), ``both2``
    co-simulation too (FMI 2.0)."""
    built = {}
    for key, args in {
        "me2": [],
        "me3": ["--fmi-version", "3"],
        "both2": ["--co-simulation"],
    }.items():
        out = tmp_path_factory.mktemp(f"foreign-{key}")
        subprocess.run(
            [sys.executable, str(ROOT / "tests" / "foreign_plant" / "build.py"), str(out), *args],
            check=True,
            capture_output=True,
        )
        built[key] = out / "AUV4DOF.fmu"
    return built


@dataclass
class Ran:
    """What a command printed and returned (the fields of ``subprocess.CompletedProcess``)."""

    args: list[str]
    returncode: int
    stdout: str
    stderr: str


def run_cli(
    *args: str,
    cwd: Path | None = None,
    tmpdir: Path | None = None,
    process: bool = False,
    env: dict[str, str] | None = None,
) -> Ran | subprocess.CompletedProcess:
    """Run ``python -m cosim ARGS`` and capture its output: in this process through
    :func:`cosim.cli.main` (the fast way), or with ``process=True`` in a new one (the real
    entry point: signals, exit status, interpreter start).

    With ``tmpdir`` the command gets that folder (created) as its own ``TMPDIR``, and the
    folder must be empty again when it ends: nothing temporary is left behind. ``env``
    adds environment variables (with ``process=True`` only).
    """
    assert env is None or process, "environment variables need a process of their own"
    if tmpdir is not None:
        tmpdir.mkdir(parents=True, exist_ok=True)
    if process:
        env = {**os.environ, **(env or {})}
        if tmpdir is not None:
            env["TMPDIR"] = str(tmpdir)
        done = subprocess.run(
            [sys.executable, "-m", "cosim", *args],
            capture_output=True,
            text=True,
            cwd=cwd,
            env=env,
            timeout=600,
        )
    else:
        done = _in_process(list(args), cwd, tmpdir)
    if tmpdir is not None:
        left = sorted(p.name for p in tmpdir.iterdir())
        assert not left, f"temporary files left behind: {left}"
    return done


def _in_process(args: list[str], cwd: Path | None, tmpdir: Path | None) -> Ran:
    from cosim import cli

    out, err = io.StringIO(), io.StringIO()
    here, saved = os.getcwd(), (os.environ.get("TMPDIR"), tempfile.tempdir)
    try:
        if cwd is not None:
            os.chdir(cwd)
        if tmpdir is not None:
            os.environ["TMPDIR"] = str(tmpdir)
            tempfile.tempdir = None
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = cli.main(args)
            except SystemExit as exc:  # argparse: --help, usage errors
                code = exc.code if isinstance(exc.code, int) else 1
    finally:
        os.chdir(here)
        if saved[0] is None:
            os.environ.pop("TMPDIR", None)
        else:
            os.environ["TMPDIR"] = saved[0]
        tempfile.tempdir = saved[1]
    return Ran(["cosim", *args], code, out.getvalue(), err.getvalue())


def tune_ended(done, out: Path, feasible: bool) -> None:
    """A tune of fixed seed ended as pinned: exit 0 with a feasible trial in its
    ``trials.csv``, or exit 1 with none (the runs are deterministic, so either is certain)."""
    import pandas as pd

    assert done.returncode == (0 if feasible else 1), done.stderr
    assert bool(pd.read_csv(out / "trials.csv")["feasible"].any()) == feasible


def pytest_addoption(parser):
    parser.addoption(
        "--bless",
        action="store_true",
        help="rewrite tests/goldens from this code's runs (test_goldens.py)",
    )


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
