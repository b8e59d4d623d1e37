"""The README's first command and its quick start, run in order in a copy of the checkout (the
install steps skipped: this process's packages serve): every command succeeds, none
overwrites another's output, and each writes what the README says."""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys

import pytest
from conftest import ROOT

INSTALL = ("python3 -m venv", ". .venv/bin/activate", "python -m pip install")


def _commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    first = next(line for line in text.splitlines() if "python -m cosim helix" in line)
    setup = [c.strip() for c in first.split("&&") if not c.strip().startswith(INSTALL)]
    quick = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    lines = [line.strip() for line in quick.splitlines() if line.startswith("    python")]
    return setup + [line.split("  #", 1)[0].strip() for line in lines]


def test_the_quick_start_is_what_the_test_runs():
    commands = _commands()
    assert commands[:2] == ["python build.py", "python -m cosim helix"]
    assert len(commands) >= 8 and all(c.startswith("python ") for c in commands)


@pytest.mark.slow
def test_the_readmes_quick_start_runs_in_order_without_collisions(tmp_path):
    copy = tmp_path / "checkout"
    tracked = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    for name in tracked:
        (copy / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, copy / name)
    env = {k: v for k, v in os.environ.items() if k not in ("COSIM_FMU_DIR", "COSIM_SCENARIO_DIR")}
    env["PYTHONPATH"] = str(copy / "src")  # the copy's packages, before any installed ones
    where = subprocess.run(
        [sys.executable, "-c", "import cosim.run.master, auv_study.plugin as p; print(p.__file__)"],
        cwd=copy,
        env=env,
        capture_output=True,
        text=True,
    )
    assert where.stdout.startswith(str(copy / "src")), where.stdout + where.stderr
    for command in _commands():
        argv = [sys.executable, *shlex.split(command)[1:]]
        done = subprocess.run(argv, cwd=copy, env=env, capture_output=True, text=True, timeout=900)
        assert done.returncode == 0, (command, done.stderr[-2000:])
    assert len(list((copy / "build" / "fmus").glob("*.fmu"))) == 10  # built in the copy
    for output in (
        "results/helix-hybrid.csv",
        "qs/bl.csv",
        "qs/helix-kv.csv",
        "qs/helix.parquet",
        "qs/helix.json",
        "qs/compare/metrics.json",
        "qs/mc/table.csv",
        "qs/report/index.html",
    ):
        assert (copy / output).is_file(), output
    assert not (ROOT / "qs").exists()
