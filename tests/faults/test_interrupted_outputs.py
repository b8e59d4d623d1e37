"""Parquet runs, animations and convergence studies interrupted, killed or written twice at
once: nothing half-written stays under a name."""

from __future__ import annotations

import os
import signal
import time

import pandas as pd
import pytest
from conftest import run_cli

from cosim.base import scratch
from faults.test_interrupt import _start, _wait_for


@pytest.mark.slow
def test_an_interrupted_parquet_run_keeps_a_readable_incomplete_parquet(fmu_dir, tmp_path):
    proc = _start("run", "helix", "--stop", "3600", "--out", "o.parquet", "--quiet", cwd=tmp_path)
    _wait_for(lambda: any(tmp_path.glob(".o.parquet.*.tmp")))
    time.sleep(1.0)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert not (tmp_path / "o.parquet").exists()
    rows = pd.read_parquet(tmp_path / "o.incomplete.parquet")  # its footer was written
    assert len(rows) > 100 and list(rows.columns[:3]) == ["time", "x", "y"]
    assert not list(tmp_path.glob(".o.parquet.*.tmp"))


@pytest.mark.slow
def test_a_killed_parquet_run_leaves_nothing_under_its_name(fmu_dir, tmp_path):
    proc = _start("run", "helix", "--stop", "3600", "--out", "o.parquet", "--quiet", cwd=tmp_path)
    _wait_for(lambda: any(tmp_path.glob(".o.parquet.*.tmp")))
    time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    assert not (tmp_path / "o.parquet").exists() and not (tmp_path / "o.json").exists()
    done = run_cli("run", "helix", "--stop", "0.5", "--out", str(tmp_path / "o.parquet"))
    assert done.returncode == 0, done.stderr
    assert not list(tmp_path.glob(".o.parquet.*.tmp"))  # the killed run's temporary is gone
    assert len(pd.read_parquet(tmp_path / "o.parquet")) == 51


def test_a_second_writer_of_one_parquet_fails_cleanly(fmu_dir, tmp_path):
    out = tmp_path / "o.parquet"
    lock = scratch.TargetLock(out)
    lock.acquire()  # another run is writing o.parquet
    try:
        done = run_cli("run", "helix", "--stop", "0.05", "--out", str(out))
    finally:
        lock.release()
    assert done.returncode == 2
    assert done.stderr.strip() == f"cosim: error: output {out} is being written by another run"
    assert not out.exists() and not list(tmp_path.glob(".o.parquet.*.tmp"))


@pytest.mark.slow
def test_an_interrupted_animation_leaves_no_video(fmu_dir, tmp_path):
    csv = tmp_path / "h.csv"
    assert run_cli("run", "helix", "--stop", "60", "--out", str(csv), "--quiet").returncode == 0
    proc = _start("animate", "h.csv", "--out", "h.gif", "--fps", "20", "--quiet", cwd=tmp_path)
    time.sleep(4.0)  # rendering 1201 frames: Pillow writes the file only at the end
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)  # the next frame ends it, not the last
    assert proc.returncode == 130, err
    assert "cosim: animation interrupted at frame" in err and "Traceback" not in err
    assert not (tmp_path / "h.gif").exists() and not list(tmp_path.glob(".h.partial*"))


@pytest.mark.slow
def test_an_interrupted_converge_writes_nothing(fmu_dir, tmp_path):
    proc = _start("converge", "helix", "--stop", "600", "--quiet", "--out", "cv", cwd=tmp_path)
    time.sleep(3.0)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted at t = " in err and "Traceback" not in err
    assert not (tmp_path / "cv").exists()
