"""A lost worker or a hung FMU costs one row, never the campaign (issue 13, family 2)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from faults.helpers import scenario_with


def _campaign(
    tmp_path: Path, faulty_plant: Path, fault: str, times: list[float], extra: str = ""
) -> Path:
    """A campaign of 1 s runs of the faulty plant, ``fault`` hitting at each of ``times``
    (a time past the stop time: that run is fine)."""
    shutil.copy(faulty_plant, tmp_path / "FaultyPlant.fmu")
    sc = scenario_with(
        tmp_path,
        {
            'fmu = "AUVPlant"': 'fmu = "FaultyPlant.fmu"',
            "psi0 = 0.0 }": f'psi0 = 0.0, fault = "{fault}" }}',
        },
    )
    spec = tmp_path / "c.toml"
    spec.write_text(
        f'scenario = "{sc.name}"\nstop_time = 1.0\n{extra}'
        f'[vary]\n"plant.fault_time" = {{ values = {times} }}\n'
    )
    return spec


def _sweep(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cosim", "sweep", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
    )


def _rows(out: Path) -> pd.DataFrame:
    return pd.read_csv(out / "table.csv").sort_values("plant.fault_time")


@pytest.mark.slow
@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_segfaulting_run_is_one_row_after_one_retry(faulty_plant, tmp_path, workers):
    spec = _campaign(tmp_path, faulty_plant, "segfault", [0.5, 5.0, 6.0])
    done = _sweep(str(spec), "--out", str(tmp_path / "o"), "--workers", workers, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    table = _rows(tmp_path / "o")
    crashed = table.iloc[0]
    assert crashed.error == "the run crashed its worker twice: signal 11 (SIGSEGV)"
    assert crashed.error_kind == "run" and not crashed.passed
    assert table.iloc[1:].error.isna().all()  # the others ran
    again = _sweep(str(spec), "--out", str(tmp_path / "o"), cwd=tmp_path)  # a run failure
    assert "3 finished runs kept, 0 retried" in again.stderr  # is a permanent row


@pytest.mark.slow
def test_a_hung_run_ends_at_its_timeout_and_the_others_go_on(faulty_plant, tmp_path):
    spec = _campaign(tmp_path, faulty_plant, "hang", [0.5, 5.0, 6.0], "run_timeout = 8.0\n")
    start = time.monotonic()
    done = _sweep(str(spec), "--out", str(tmp_path / "o"), "--workers", "2", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert time.monotonic() - start < 60
    table = _rows(tmp_path / "o")
    assert table.iloc[0].error == "timed out after 8 s (run_timeout)"
    assert table.iloc[1:].error.isna().all()


@pytest.mark.slow
def test_a_worker_killed_from_outside_is_one_row_retried_on_resume(faulty_plant, tmp_path):
    """kill -9 on the worker of a hung run: its row says so, the campaign ends, a resume
    runs it again (it could not run: the OOM killer does the same)."""
    spec = _campaign(tmp_path, faulty_plant, "hang", [0.5, 5.0, 6.0])
    out = tmp_path / "o"
    env = {**os.environ}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cosim",
            "sweep",
            str(spec),
            "--out",
            str(out),
            "--workers",
            "2",
            "--quiet",
        ],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # the two fine runs finish, the hung one hangs
            log = out / "runs.jsonl"
            if log.is_file() and len(log.read_text().splitlines()) == 2:
                break
            time.sleep(0.2)
        else:
            pytest.fail("the fine runs did not finish")
        workers = _children(proc.pid)
        assert workers, "no worker process found"
        for pid in workers:
            os.kill(pid, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, stderr  # the table is written; one run is still to do
    assert "1 runs could not run here" in stderr and "to retry them" in stderr
    rows = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    lost = [r for r in rows if r["error"]]
    assert len(lost) == 1 and lost[0]["error"] == "worker lost: signal 9 (SIGKILL)"
    assert lost[0]["error_kind"] == "environment"
    again = _sweep(str(spec), "--out", str(out), "--run-timeout", "5", cwd=tmp_path)
    assert "2 finished runs kept, 1 retried" in again.stderr, again.stderr
    assert _rows(out).iloc[0].error == "timed out after 5 s (run_timeout)"


@pytest.mark.slow
def test_the_first_interrupt_stops_a_hung_campaign_within_a_second(faulty_plant, tmp_path):
    spec = _campaign(tmp_path, faulty_plant, "hang", [0.5, 0.6])
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cosim",
            "sweep",
            str(spec),
            "--out",
            str(tmp_path / "o"),
            "--workers",
            "2",
            "--quiet",
        ],
        cwd=tmp_path,
        env={**os.environ, "TMPDIR": str(tmp)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while len(_children(proc.pid)) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(3.0)  # both runs are hanging in do_step now
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=30)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert took < 3.0, took  # about POLL + the workers' kill
    assert "campaign interrupted: 0 of 2 runs" in stderr
    assert list(tmp.iterdir()) == []  # nothing left behind


def _children(pid: int) -> list[int]:
    """The worker processes below ``pid`` (spawned processes running cosim's worker; the
    command itself runs in a child of ``pid``, :mod:`cosim.cli.process_guard`)."""
    parents, commands = {}, {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        parents[int(entry.name)] = int(stat.rpartition(")")[2].split()[1])
        commands[int(entry.name)] = cmdline

    def below(child: int) -> bool:
        while child in parents and child != pid:
            child = parents[child]
        return child == pid

    return [
        p
        for p, cmdline in commands.items()
        if below(p) and "multiprocessing.spawn" in cmdline and "resource_tracker" not in cmdline
    ]


@pytest.mark.parametrize("fault", ["segfault", "none"])
def test_a_segfault_in_a_single_run_is_one_line_and_leaves_nothing(faulty_plant, tmp_path, fault):
    """The command runs in a child of its process: a crash is a message and exit 1, and
    neither its temporary CSV nor its extraction folders stay (a fine run is unchanged)."""
    shutil.copy(faulty_plant, tmp_path / "FaultyPlant.fmu")
    sc = scenario_with(
        tmp_path,
        {
            'fmu = "AUVPlant"': 'fmu = "FaultyPlant.fmu"',
            "psi0 = 0.0 }": f'psi0 = 0.0, fault = "{fault}", fault_time = 0.5 }}',
        },
    )
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    done = subprocess.run(
        [sys.executable, "-m", "cosim", "run", str(sc), "--stop", "1", "--out", "out.csv"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "TMPDIR": str(tmp)},
        timeout=120,
    )
    left = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(("out", ".out")))
    assert list(tmp.iterdir()) == []
    if fault == "none":
        assert done.returncode == 0, done.stderr
        assert left == ["out.csv", "out.json"]
        return
    assert done.returncode == 1, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith("cosim: error: the command crashed: signal 11 (SIGSEGV)"), line
    assert left == []
