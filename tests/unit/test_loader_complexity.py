"""The scenario loader stays in parts a reader can hold: each under a McCabe complexity of
10 (the rest of src/ under 15: ruff's C901 in pyproject.toml)."""

from __future__ import annotations

import subprocess
import sys

from conftest import ROOT


def test_every_part_of_the_scenario_loader_is_under_10():
    done = subprocess.run(
        [sys.executable, "-m", "ruff", "check", "--no-cache", "--select", "C901"]
        + ["--config", "lint.mccabe.max-complexity = 9", "--output-format", "concise"]
        + [str(ROOT / "src" / "cosim" / "config" / "scenario.py")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stdout + done.stderr
