"""Attacks on the FMU build (``python -m cosim build``, ``python build.py``): bad input is one
line and exit 2 with nothing built; a build killed midway or two builds into one folder at
once never leave a partial FMU or contract file under its name."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from faults.helpers import ROOT, cosim

BUILD = [sys.executable, str(ROOT / "build.py")]
PLANT = ROOT / "fmus" / "auv_plant.py"


def _whole(fmu: Path) -> bool:
    """A complete FMU of the build: a sound zip whose description has the build's units."""
    with zipfile.ZipFile(fmu) as archive:
        return archive.testzip() is None and b"<UnitDefinitions>" in archive.read(
            "modelDescription.xml"
        )


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--script", "nosuch.py", "--model-id", "X"], "--script nosuch.py: no such file"),
        (["--script", str(PLANT)], "--script and --model-id go together"),
        (["--script", str(PLANT), "--model-id", "Nope"], "has no class 'Nope' (it has: AUVPlant)"),
        (["--script", "bad.py", "--model-id", "X"], "--script bad.py: not Python"),
        ([], "--out afile: not a folder"),
    ],
    ids=["missing", "no-model-id", "no-such-class", "not-python", "out-a-file"],
)
def test_bad_input_to_the_build_is_one_line(tmp_path, args, needle):
    (tmp_path / "bad.py").write_text("x = (\n")
    (tmp_path / "afile").write_text("")
    out = "afile" if not args else "o"
    done = cosim("build", *args, "--out", out, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith("cosim: error: ") and needle in line, line
    assert not list(tmp_path.rglob("*.fmu")) and not (tmp_path / "o").exists()


def test_two_builds_into_one_folder_at_once_leave_whole_fmus(tmp_path):
    out = tmp_path / "fmus"
    both = [
        subprocess.Popen(
            [*BUILD, "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
        for _ in range(2)
    ]
    for proc in both:
        _, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err.decode()
    fmus = sorted(out.glob("*.fmu"))
    assert len(fmus) == 10 and all(_whole(f) for f in fmus)
    assert json.loads((out / "contracts.json").read_text())["format"] == "cosim-contracts/1"
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == []


def test_a_build_killed_midway_leaves_no_partial_fmu(tmp_path):
    out = tmp_path / "fmus"
    proc = subprocess.Popen([*BUILD, "--out", str(out)], start_new_session=True)
    deadline = time.monotonic() + 300  # a safety net only: the kill comes at the first FMU
    while not any(out.glob(".build-*")) and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.005)
    time.sleep(0.02)  # inside the first FMU's build
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    assert all(_whole(f) for f in out.glob("*.fmu"))  # what is there under a name is whole
    assert not (out / "contracts.json").exists() or json.loads((out / "contracts.json").read_text())
    again = subprocess.run([*BUILD, "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert len(list(out.glob("*.fmu"))) == 10 and all(_whole(f) for f in out.glob("*.fmu"))
