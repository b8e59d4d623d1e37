"""One policy for every abnormal end of the guarded child (issue 25, items 2 and 8): a
crash, a kill, an FMU that ends the process with status 0 and a run past ``--run-timeout``
are each exit 1 and one line; the rows already written are kept as
``<name>.incomplete.csv``, and nothing else is left (no lock, no temporary file, no
extraction folder)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from faults.helpers import child_of, scenario_with

#: A fault late enough that rows are in the file before it: the recorder hands a block over
#: when it is full (4096 rows) or, checked every 256 rows, once a second has passed.
LATE = 45.0


def _start(tmp_path: Path, faulty_plant: Path, fault: str, *extra: str, fault_time=LATE):
    shutil.copy(faulty_plant, tmp_path / "FaultyPlant.fmu")
    sc = scenario_with(
        tmp_path,
        {
            'fmu = "AUVPlant"': 'fmu = "FaultyPlant.fmu"',
            "psi0 = 0.0 }": f'psi0 = 0.0, fault = "{fault}", fault_time = {fault_time} }}',
        },
    )
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    command = [sys.executable, "-m", "cosim", "run", str(sc), "--stop", "60", "--quiet"]
    return subprocess.Popen(
        [*command, "--out", "out.csv", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "TMPDIR": str(tmp)},
    )


def _ended(proc) -> tuple[str, str]:
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 1, (proc.returncode, err)
    assert "Traceback" not in err
    (line,) = err.strip().splitlines()
    return out, line


def _left(tmp_path: Path) -> list[str]:
    assert list((tmp_path / "tmp").iterdir()) == [], "extraction folders left"
    return sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(("out", ".out")))


def _kept_rows(tmp_path: Path, why: str) -> int:
    partial = tmp_path / "out.incomplete.csv"
    lines = partial.read_text().splitlines()
    assert lines[0].startswith("time,x,y,z,psi")
    width = len(lines[0].split(","))
    assert all(len(row.split(",")) == width for row in lines[1:]), "a cut row was kept"
    times = [float(row.split(",")[0]) for row in lines[1:]]
    assert times == sorted(times) and times[-1] < LATE
    sidecar = json.loads((tmp_path / "out.incomplete.json").read_text())
    assert sidecar["complete"] is False and sidecar["rows"] == len(times)
    assert why in sidecar["failure"]
    return len(times)


@pytest.mark.parametrize(
    "fault, why",
    [
        ("exit0", "the command ended without finishing (exit status 0): an FMU ended the process"),
        ("segfault", "the command crashed: signal 11 (SIGSEGV), in native code"),
    ],
)
def test_a_process_that_ends_itself_or_crashes_keeps_its_rows(faulty_plant, tmp_path, fault, why):
    (tmp_path / "out.csv").write_text("an earlier result\n")  # removed, as after a failed run
    (tmp_path / "out.json").write_text("{}\n")
    out, line = _ended(_start(tmp_path, faulty_plant, fault))
    assert line.startswith(f"cosim: error: {why}"), line
    assert line.endswith(f"the rows so far are in {tmp_path / 'out.incomplete.csv'}"), line
    assert out == ""  # no CSV path is printed: there is no CSV
    assert _left(tmp_path) == ["out.incomplete.csv", "out.incomplete.json"]
    assert _kept_rows(tmp_path, why) >= 256


def test_an_early_end_before_any_row_leaves_nothing(faulty_plant, tmp_path):
    _, line = _ended(_start(tmp_path, faulty_plant, "exit0", fault_time=0.05))
    assert line.endswith("nothing of the run is left"), line
    assert _left(tmp_path) == []


def test_a_kill_of_the_child_is_a_failure_with_its_rows(faulty_plant, tmp_path):
    proc = _start(tmp_path, faulty_plant, "hang")
    deadline = time.monotonic() + 120
    while not (tmp_path / "FaultyPlant.fmu").exists() or not _child_has_rows(tmp_path):
        assert time.monotonic() < deadline, "no rows came"
        time.sleep(0.2)
    time.sleep(1.5)  # the hang: at LATE
    child = child_of(proc.pid)
    os.kill(child, signal.SIGKILL)
    _, line = _ended(proc)
    assert line.startswith("cosim: error: the command was killed by signal 9 (SIGKILL)"), line
    assert _left(tmp_path) == ["out.incomplete.csv", "out.incomplete.json"]
    assert _kept_rows(tmp_path, "killed by signal 9") >= 256


def test_a_second_interrupt_ends_a_hung_run_at_once_and_keeps_its_rows(faulty_plant, tmp_path):
    proc = _start(tmp_path, faulty_plant, "hang")
    deadline = time.monotonic() + 120
    while not _child_has_rows(tmp_path):
        assert time.monotonic() < deadline, "no rows came"
        time.sleep(0.2)
    time.sleep(1.5)  # the hang: at LATE
    os.kill(proc.pid, signal.SIGINT)  # forwarded: a stop at the next step boundary, never
    time.sleep(1.5)  # more than REPEAT: not a copy of the first
    os.kill(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    (line,) = err.strip().splitlines()
    assert line == (
        "cosim: interrupted again: stopped at once; the rows so far are in "
        f"{tmp_path / 'out.incomplete.csv'}"
    )
    assert _left(tmp_path) == ["out.incomplete.csv", "out.incomplete.json"]
    assert _kept_rows(tmp_path, "interrupted again") >= 256


def test_run_timeout_ends_a_hung_run_and_keeps_its_rows(faulty_plant, tmp_path):
    start = time.monotonic()
    proc = _start(tmp_path, faulty_plant, "hang", "--run-timeout", "8")
    _, line = _ended(proc)
    assert time.monotonic() - start >= 8
    why = "the run took longer than --run-timeout 8 s: stopped"
    assert line.startswith(f"cosim: error: {why}"), line
    assert _left(tmp_path) == ["out.incomplete.csv", "out.incomplete.json"]
    assert _kept_rows(tmp_path, why) >= 256


@pytest.mark.parametrize("seconds", ["600", "1e300"])  # 1e300: beyond what select() takes
def test_run_timeout_leaves_a_run_that_ends_in_time_alone(fmu_dir, tmp_path, seconds):
    done = subprocess.run(
        [sys.executable, "-m", "cosim", "run", "helix", "--stop", "1", "--quiet"]
        + ["--run-timeout", seconds, "--out", "r.csv"],
        capture_output=True, text=True, cwd=tmp_path, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0 and done.stderr == "", done.stderr
    assert done.stdout.strip().splitlines()[-1].endswith("r.csv")


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf"])
def test_a_bad_run_timeout_is_one_line(fmu_dir, tmp_path, value):
    done = subprocess.run(
        [sys.executable, "-m", "cosim", "run", "helix", "--run-timeout", value],
        capture_output=True, text=True, cwd=tmp_path, timeout=300,
    )  # fmt: skip
    assert done.returncode == 2 and "--run-timeout" in done.stderr, done.stderr
    assert done.stderr.count("\n") == 1 and not list(tmp_path.iterdir())


def test_run_timeout_needs_the_guard(fmu_dir, tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "cosim", "run", "helix", "--run-timeout", "5"],
        capture_output=True, text=True, cwd=tmp_path, timeout=300,
        env={**os.environ, "COSIM_UNGUARDED": "1"},
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip() == (
        "cosim: error: --run-timeout needs the guarded process: unset COSIM_UNGUARDED to use it"
    )


def _child_has_rows(tmp_path: Path) -> bool:
    for tmp in tmp_path.glob(".out.csv.*.tmp"):
        if tmp.stat().st_size > 0:
            return True
    return False
