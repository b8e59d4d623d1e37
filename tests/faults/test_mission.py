"""A 1-hour mission: 360,000 steps of 0.01 s with an exact time grid and flat memory."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

PEAK = """
import json, resource, sys
from cosim.api import run_to_csv
run_to_csv("helix", sys.argv[1], stop=float(sys.argv[2]))
print(json.dumps({"maxrss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
sys.stdout.flush()
import os; os._exit(0)  # no interpreter teardown after pythonfmu (cosim.cli.exit_with)
"""


def _peak_mib(out, stop: float) -> float:
    proc = subprocess.run(
        [sys.executable, "-c", PEAK, str(out), str(stop)],
        capture_output=True,
        text=True,
        timeout=1200,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])["maxrss_mib"]


@pytest.mark.slow
def test_one_hour_mission_keeps_the_grid_exact_and_memory_flat(fmu_dir, tmp_path):
    short = _peak_mib(tmp_path / "minute.csv", 60.0)
    hour = _peak_mib(tmp_path / "hour.csv", 3600.0)
    print({"peak_rss_60s_mib": short, "peak_rss_3600s_mib": hour})
    # held in memory the hour would take 121 MB of rows (and its CSV text 3 times more)
    assert hour - short < 20.0
    time = pd.read_csv(tmp_path / "hour.csv", usecols=["time"])["time"].to_numpy()
    assert len(time) == 360_001
    assert np.array_equal(time, np.arange(360_001) * 0.01)  # t_k = k h to the last bit
    assert time[-1] == 3600.0
