"""Helpers of the fault-injection tests."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"


def cosim(*args: str, cwd: Path | None = None, timeout: float = 600,
          **popen) -> subprocess.CompletedProcess:
    """``python -m cosim ARGS``, output captured."""
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True,
                          text=True, cwd=cwd, env=os.environ.copy(), timeout=timeout, **popen)


def scenario_with(tmp_path: Path, replace: dict[str, str], name: str = "faulty.toml") -> Path:
    """A copy of the helix scenario in ``tmp_path`` with text replaced (each must occur)."""
    text = (SCENARIOS / "helix.toml").read_text()
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / name
    path.write_text(text)
    return path
