"""Names, paths and memory sized by a user's number are checked before the run (issue 25,
item 4): each is one line and exit 2, with nothing written."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

from cosim.base import memory
from cosim.base.errors import InputError

DAHLQUIST = ROOT / "tests" / "reference_fmus" / "2.0" / "Dahlquist.fmu"
FEEDTHROUGH = DAHLQUIST.with_name("Feedthrough.fmu")


def _scenario(tmp_path: Path, component: str = "d", extra: str = "") -> Path:
    shutil.copy(DAHLQUIST, tmp_path / "Dahlquist.fmu")
    path = tmp_path / "s.toml"
    path.write_text(
        f'name = "s"\nstop_time = 1.0\nstep_size = 0.1\n[components.{component}]\n'
        f'fmu = "Dahlquist.fmu"\n{extra}'
    )
    return path


def _cosim(*args: str, cwd: Path, env: dict[str, str] | None = None):
    return subprocess.run(
        [sys.executable, "-m", "cosim", *args],
        capture_output=True, text=True, cwd=cwd, timeout=300,
        env={**os.environ, "TMPDIR": str(cwd), **(env or {})},
    )  # fmt: skip


def _one_line_2(done) -> str:
    assert done.returncode == 2, (done.returncode, done.stderr[-2000:])
    assert "Traceback" not in done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert len(line) < 400, "the message echoes the whole name"
    return line


def _files(tmp_path: Path) -> list[str]:
    return sorted(p.name for p in tmp_path.iterdir())


def test_an_output_name_too_long_for_the_file_system(tmp_path):
    _scenario(tmp_path)
    line = _one_line_2(_cosim("run", "s.toml", "--out", "x" * 300 + ".csv", cwd=tmp_path))
    assert "is 304 bytes; this file system takes at most" in line
    assert _files(tmp_path) == ["Dahlquist.fmu", "s.toml"]


def test_the_longest_name_that_fits_works_with_all_it_derives(tmp_path):
    """255 bytes at most (ext4): the partial result's temporary sidecar adds 30 to the stem."""
    _scenario(tmp_path)
    name = "x" * (os.pathconf(tmp_path, "PC_NAME_MAX") - 30) + ".csv"
    done = _cosim("run", "s.toml", "--quiet", "--out", name, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / name).is_file()
    longer = "x" + name
    line = _one_line_2(_cosim("run", "s.toml", "--out", longer, cwd=tmp_path))
    assert "this file system takes at most" in line


def test_an_output_path_too_long_for_the_system(tmp_path):
    _scenario(tmp_path)
    line = _one_line_2(_cosim("run", "s.toml", "--out", "d/" * 3000 + "o.csv", cwd=tmp_path))
    assert "the path is" in line and "this system takes at most" in line
    assert _files(tmp_path) == ["Dahlquist.fmu", "s.toml"]


@pytest.mark.parametrize("name", ["c" * 5000, '"a.b"', '"../up"'])
def test_a_bad_component_name_is_one_short_line(tmp_path, name):
    _scenario(tmp_path, component=name)
    line = _one_line_2(_cosim("run", "s.toml", "--out", "o.csv", cwd=tmp_path))
    assert "must be a component name" in line
    assert "o.csv" not in _files(tmp_path)


def test_a_delay_line_beyond_the_memory_budget(tmp_path):
    shutil.copy(FEEDTHROUGH, tmp_path / "Feedthrough.fmu")
    wiring = (
        '[components.f]\nfmu = "Feedthrough.fmu"\n[components.g]\nfmu = "Feedthrough.fmu"\n'
        '[[connections]]\nfrom = "f"\nto = "g"\nvariables = ["Float64_continuous_output"]\n'
        'to_variables = ["Float64_continuous_input"]\n'
        '[[events]]\nname = "lag"\n'
        'target = "f.Float64_continuous_output -> g.Float64_continuous_input"\n'
        "at = 0.0\ndelay = 0.5\n"
    )
    _scenario(tmp_path, extra=wiring)
    env = {"COSIM_MEMORY_GIB": str(32 / 2**30)}  # 32 bytes: 4 values
    line = _one_line_2(_cosim("run", "s.toml", "--out", "o.csv", cwd=tmp_path, env=env))
    assert "its delay line with the others' (5 values) needs" in line and "COSIM_MEMORY_GIB" in line
    assert "o.csv" not in _files(tmp_path)


def test_the_budget_and_its_override(monkeypatch):
    memory.require(memory.BUDGET, "a part", "less")
    with pytest.raises(InputError, match=r"needs 2 GiB .* budget of 1 GiB: less \(or raise"):
        monkeypatch.setenv("COSIM_MEMORY_GIB", "1")
        memory.require(2 * 2**30, "a part", "less")
    for bad in ("0", "-2", "x", "inf"):
        monkeypatch.setenv("COSIM_MEMORY_GIB", bad)
        with pytest.raises(InputError, match="COSIM_MEMORY_GIB"):
            memory.budget()
