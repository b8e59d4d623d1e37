"""Where the project keeps scenarios, built FMUs and results.

Defaults are relative to the repository this package lives in; the environment variables
``COSIM_SCENARIO_DIR`` and ``COSIM_FMU_DIR`` override them.
"""

from __future__ import annotations

import os
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[2]


def scenario_dir() -> Path:
    """Folder of the named scenarios (``scenarios/``)."""
    return Path(os.environ.get("COSIM_SCENARIO_DIR", REPOSITORY / "scenarios"))


def fmu_dir() -> Path:
    """Folder of the built FMUs (``build/fmus/``, written by ``python build.py``)."""
    return Path(os.environ.get("COSIM_FMU_DIR", REPOSITORY / "build" / "fmus"))


def results_dir() -> Path:
    """Default folder of result files: ``results/`` in the working directory."""
    return Path("results")
