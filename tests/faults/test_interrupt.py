"""SIGINT and SIGTERM during a run or a campaign: clean stop, exit 130 / 143, rows kept."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from faults.helpers import ROOT, SCENARIOS, child_of


def _start(*args: str, cwd: Path) -> subprocess.Popen:
    """``python -m cosim ARGS`` with a temporary folder of its own (``cwd/tmp``)."""
    (cwd / "tmp").mkdir()
    # a session of its own: killpg reaches it and its workers, like Ctrl-C in a terminal
    return subprocess.Popen(
        [sys.executable, "-m", "cosim", *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "TMPDIR": str(cwd / "tmp")},
        start_new_session=True,
    )


def _wait_for(condition, timeout: float = 120.0) -> None:
    end = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.05)


@pytest.mark.parametrize("signum, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_stops_a_run_at_a_step_boundary(fmu_dir, tmp_path, signum, status):
    proc = _start("run", "helix", "--stop", "3600", "--out", "out.csv", "--quiet", cwd=tmp_path)
    _wait_for(lambda: any(tmp_path.glob(".out.csv.*.tmp")))
    time.sleep(1.0)  # some thousands of steps
    os.killpg(proc.pid, signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == status, err
    assert err.count("\n") == 1 and "interrupted at t = " in err and "Traceback" not in err
    assert not (tmp_path / "out.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "out.incomplete.csv",
        "out.incomplete.json",
        "tmp",
    ]
    df = pd.read_csv(tmp_path / "out.incomplete.csv")
    assert len(df) > 100 and np.isfinite(df.to_numpy()).all()
    assert np.array_equal(df["time"].to_numpy(), np.arange(len(df)) * 0.01)
    meta = json.loads((tmp_path / "out.incomplete.json").read_text())
    assert meta["complete"] is False and meta["rows"] == len(df)
    assert not any((tmp_path / "tmp").iterdir())  # no extraction left behind


def _campaign(tmp_path: Path, runs: int) -> Path:
    text = (SCENARIOS / "campaigns" / "helix-monte-carlo.toml").read_text()
    assert 'scenario = "../helix-controller.toml"' in text
    text = text.replace(
        'scenario = "../helix-controller.toml"',
        f'scenario = "{SCENARIOS / "helix-controller.toml"}"',
    )
    text = text.replace("runs = 20", f"runs = {runs}")
    path = tmp_path / "mc.toml"
    path.write_text(text)
    return path


@pytest.mark.slow
@pytest.mark.parametrize("workers", ["1", "2"])
def test_ctrl_c_in_a_campaign_keeps_the_finished_rows_and_resumes(fmu_dir, tmp_path, workers):
    campaign = _campaign(tmp_path, runs=12)
    log = tmp_path / "out" / "runs.jsonl"
    proc = _start(
        "sweep", str(campaign), "--out", "out", "--workers", workers, "--quiet", cwd=tmp_path
    )
    _wait_for(lambda: log.is_file() and len(log.read_text().splitlines()) >= 2)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "campaign interrupted" in err and "Traceback" not in err
    rows = [json.loads(line) for line in log.read_text().splitlines()]  # whole lines only
    assert 2 <= len(rows) < 12 and all(r["error"] == "" for r in rows)
    assert not (tmp_path / "out" / "table.csv").exists()
    assert not any((tmp_path / "tmp").iterdir())  # no extraction left, workers killed too
    resumed = subprocess.run(
        [sys.executable, "-m", "cosim", "sweep", str(campaign), "--out", "out", "--quiet"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
        env=os.environ.copy(),
    )
    assert resumed.returncode == 0, resumed.stderr
    table = pd.read_csv(tmp_path / "out" / "table.csv")
    assert len(table) == 12 and table["run_id"].is_unique
    assert ROOT.is_dir()


@pytest.mark.slow
def test_an_interrupt_while_a_large_campaigns_runs_are_made_ends_it_at_once(fmu_dir, tmp_path):
    """400000 runs take about 20 s to make: the first SIGINT ends it then, not after
    them."""
    campaign = _campaign(tmp_path, runs=400_000)
    proc = _start(
        "sweep", str(campaign), "--out", "out", "--max-runs", "400000", "--quiet", cwd=tmp_path
    )
    time.sleep(3.0)  # started, making the runs
    sent = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    took = time.monotonic() - sent
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert took < 2.0, took
    log = tmp_path / "out" / "runs.jsonl"
    assert not log.exists() or log.read_text() == ""


@pytest.mark.parametrize("how", ["hangup", "both-processes"])
def test_a_hangup_or_a_signal_to_both_processes_stops_at_a_step_boundary(fmu_dir, tmp_path, how):
    """SIGHUP (a closed terminal) stops like SIGTERM; a SIGTERM sent to the parent and its
    child at once (pkill, a cgroup kill) counts once. The child stays in the parent's
    process group, the terminal's foreground (job control, ``stty tostop``)."""
    proc = _start("run", "helix", "--stop", "3600", "--out", "out.csv", "--quiet", cwd=tmp_path)
    _wait_for(lambda: any(tmp_path.glob(".out.csv.*.tmp")))
    child = child_of(proc.pid)
    assert os.getpgid(child) == os.getpgid(proc.pid)
    time.sleep(0.5)
    if how == "hangup":
        os.kill(proc.pid, signal.SIGHUP)
        status = 128 + signal.SIGHUP
    else:
        os.kill(proc.pid, signal.SIGTERM)
        os.kill(child, signal.SIGTERM)
        status = 128 + signal.SIGTERM
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == status, err
    assert "interrupted at t = " in err and "again" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "out.incomplete.csv",
        "out.incomplete.json",
        "tmp",
    ]


@pytest.mark.slow
def test_a_dask_campaign_keeps_rows_while_it_sends_runs_and_on_interrupt(fmu_dir, tmp_path):
    """20000 short runs take about 30 s to send to Dask: rows are recorded as they finish
    meanwhile, and an interrupt keeps every finished one."""
    campaign = _campaign(tmp_path, runs=20_000)
    short = campaign.read_text().replace("runs = ", "stop_time = 0.05\nruns = ")
    # a criterion taken after 20 s could judge no run of 0.05 s: refused, so not asked
    campaign.write_text(short.replace("rms_position_error_after = { max = 0.05 }\n", ""))
    log = tmp_path / "out" / "runs.jsonl"
    proc = _start(
        "sweep",
        str(campaign),
        "--out",
        "out",
        "--dask",
        "local",
        "--workers",
        "2",
        "--quiet",
        cwd=tmp_path,
    )
    try:
        _wait_for(lambda: log.is_file() and len(log.read_text().splitlines()) >= 5, timeout=25)
        os.kill(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    rows = log.read_text().splitlines()
    assert f"campaign interrupted: {len(rows)} of 20000 runs" in err, err
    assert len(rows) >= 5 and all(json.loads(r)["error"] == "" for r in rows)


def test_a_signal_stops_a_table_driven_run_and_leaves_its_table(tmp_path):
    """A Reference FMU driven by an input table, interrupted mid-run: exit 130, the rows done
    in the .incomplete.csv, the table untouched, no temporary file left."""
    shutil.copy(ROOT / "tests" / "reference_fmus" / "3.0" / "Feedthrough.fmu", tmp_path)
    table = tmp_path / "in.csv"
    table.write_text("time,Int32_input,Float64_continuous_input\n0,1,0\n1000,7,1\n")
    before = table.read_bytes()
    (tmp_path / "ft.toml").write_text(
        'stop_time = 1000.0\nstep_size = 0.001\n[components.m]\nfmu = "Feedthrough.fmu"\n'
        '[[inputs]]\nfile = "in.csv"\nto = "m"\n'
    )
    proc = _start("run", "ft.toml", "--out", "out.csv", "--quiet", cwd=tmp_path)
    _wait_for(lambda: any(tmp_path.glob(".out.csv.*.tmp")))
    time.sleep(1.0)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.count("\n") == 1 and "interrupted at t = " in err
    assert sorted(p.name for p in tmp_path.iterdir() if p.name != "tmp") == [
        "Feedthrough.fmu", "ft.toml", "in.csv", "out.incomplete.csv", "out.incomplete.json"
    ]  # fmt: skip
    rows = pd.read_csv(tmp_path / "out.incomplete.csv")
    assert len(rows) > 1 and (rows["Int32_output"] == 1).all()  # 7 only from t = 1000
    assert table.read_bytes() == before


@pytest.mark.parametrize("signum, status", [(signal.SIGINT, 130), (signal.SIGKILL, 1)])
def test_a_model_exchange_run_stopped_or_killed_keeps_its_rows(
    foreign_plants, tmp_path, signum, status
):
    """The C plant as Model Exchange (CVode inside the step): Ctrl-C stops at a step
    boundary, a kill of the child ends it in one line; either way the rows stay."""
    names = ROOT / "tests" / "foreign_plant" / "names.toml"
    proc = _start(
        "run", "helix", "--plant", str(foreign_plants["me2"]), "--names", f"plant={names}",
        "--stop", "3600", "--out", "out.csv", "--quiet", cwd=tmp_path,
    )  # fmt: skip
    _wait_for(lambda: any(tmp_path.glob(".out.csv.*.tmp")))
    time.sleep(2.0)  # past the first block of rows handed over
    if signum == signal.SIGKILL:
        os.kill(child_of(proc.pid), signum)  # the guarded child, as the OOM killer would
    else:
        os.killpg(proc.pid, signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == status, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert not (tmp_path / "out.csv").exists()
    df = pd.read_csv(tmp_path / "out.incomplete.csv")
    assert len(df) > 100 and np.isfinite(df[["x", "y", "z"]].to_numpy()).all()
    assert list(df.columns[:8]) == ["time", "x", "y", "z", "psi", "u", "w", "r"]
