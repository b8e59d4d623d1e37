"""Soak: 1,000 cycles of the five FMUs in one process.

Each figure comes from ``soak.py`` run in a fresh process (its numbers go to the docs).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SOAK = Path(__file__).with_name("soak.py")
#: What the master may add to pythonfmu's own growth over the soak (noise of the allocator).
MASTER_MARGIN_MIB = 2.0


def _soak(mode: str, cycles: int = 1000, warmup: int = 100) -> dict:
    proc = subprocess.run(
        [sys.executable, str(SOAK), mode, str(cycles), str(warmup)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


def _no_leak_but_memory(f: dict) -> None:
    assert f["fds_after"] == f["fds_before"]
    assert f["sys_path_after"] == f["sys_path_before"]
    assert f["temp_folders_left"] == []


@pytest.mark.slow
def test_1000_cycles_with_reset_instances_keep_memory_flat(fmu_dir):
    f = _soak("reset")
    print(f)
    _no_leak_but_memory(f)
    assert f["instances_made"] == 5
    assert f["growth_mib"] < 5.0


@pytest.mark.slow
def test_1000_instantiate_free_cycles_grow_only_by_what_pythonfmu_keeps(fmu_dir):
    """pythonfmu 0.7.0 keeps about 10-20 KiB per fmi2Instantiate, which fmi2FreeInstance
    never releases (docs/reliability.md): the same cycle in plain fmpy calls shows it. The
    master must add nothing to it."""
    ours, raw = _soak("new"), _soak("raw")
    print(ours, raw)
    _no_leak_but_memory(ours)
    _no_leak_but_memory(raw)
    assert ours["instances_made"] == raw["instances_made"] == 5000
    assert raw["growth_mib"] > 5.0  # the upstream leak is there (else: tighten the test)
    assert ours["growth_mib"] < raw["growth_mib"] + MASTER_MARGIN_MIB
