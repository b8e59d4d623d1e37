"""Fixtures of the fault-injection tests: the FaultyPlant FMU, built once per session."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

FAULTS = Path(__file__).resolve().parent
ROOT = FAULTS.parents[1]


@pytest.fixture(scope="session")
def faulty_plant(tmp_path_factory, fmu_dir) -> Path:
    """``FaultyPlant.fmu``: the AUVPlant contract with injectable faults."""
    out = tmp_path_factory.mktemp("faulty")
    subprocess.run(
        [
            sys.executable,
            str(ROOT / "build.py"),
            "--script",
            str(FAULTS / "faulty_plant.py"),
            "--model-id",
            "FaultyPlant",
            "--out",
            str(out),
        ],
        check=True,
        capture_output=True,
    )
    return out / "FaultyPlant.fmu"
