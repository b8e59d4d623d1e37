"""Hostile numbers, names and options (issue 25, part): each is one line, exit 2, and nothing
written. Grids that float64 cannot represent, event times and delays that overflow or
outlast the run, duplicate keys, an infinite real-time factor, port 0, bounds no run can
meet, a base that is its own file, an XML that is no FMI model description, an output that
would replace the scenario itself."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest
from conftest import helix_text, run_cli


def _refused(done, *needles: str) -> None:
    assert done.returncode == 2, (done.returncode, done.stderr)
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr, done.stderr
    for needle in needles:
        assert needle in done.stderr, done.stderr


def _helix(tmp_path: Path, extra: str = "", replace: tuple[str, str] = ("", "")) -> Path:
    path = tmp_path / "h.toml"
    path.write_text(helix_text().replace(*replace) + extra)
    return path


def test_a_grid_float64_cannot_represent_is_refused(fmu_dir, tmp_path):
    """1e15 + k 0.01: float64's spacing there is 0.125, so times would repeat."""
    sc = _helix(tmp_path, replace=("stop_time = 60.0", "stop_time = 1000000000000010.0"))
    sc.write_text("start_time = 1e15\n" + sc.read_text())
    done = run_cli("run", str(sc), "--out", str(tmp_path / "o.csv"))
    _refused(done, "the grid t0 + k h cannot be represented", "spacing 0.125")
    assert not list(tmp_path.glob("o*"))


@pytest.mark.parametrize(
    "event, message",
    [
        ("at=1e308,target=plant.X_ext,set=1", "outside any run"),
        ("at=1,target=allocation.T1 -> plant.T1,delay=1e300", "outside any run"),
        ("at=1,target=allocation.T1 -> plant.T1,delay=1e6", "is not shorter than the run"),
        ("at=1,target=allocation.T1 -> plant.T1,delay=2", "is not shorter than the run"),
        ("at=1,target=plant.X_ext,set=1,set=2", "set is given twice"),
        ("at=1,target=a.b -> c.d,noise.sd=1,noise.sd=2", "noise.sd is given twice"),
    ],
)
def test_an_event_that_overflows_or_outlasts_the_run_is_one_line(event, message, fmu_dir, tmp_path):
    out = tmp_path / "o.csv"
    done = run_cli("run", "helix", "--stop", "2", "--event", event, "--out", str(out))
    _refused(done, message)
    assert not list(tmp_path.glob("o*"))


def test_a_scenario_delay_of_a_billion_seconds_is_one_line(fmu_dir, tmp_path):
    sc = _helix(
        tmp_path,
        '[[events]]\nname = "late"\nat = 1.0\ntarget = "allocation.T1 -> plant.T1"\ndelay = 1e9\n',
    )
    _refused(run_cli("run", str(sc), "--out", str(tmp_path / "o.csv")), "outside any run")


@pytest.mark.parametrize(
    "option, message",
    [
        (["--realtime", "inf"], "give a finite factor > 0"),
        (["--stream", "udp://127.0.0.1:0"], "port 0 names no listener"),
    ],
)
def test_run_options_without_a_meaning_are_refused(option, message, fmu_dir, tmp_path):
    done = run_cli("run", "helix", "--stop", "0.1", *option, "--out", str(tmp_path / "o.csv"))
    _refused(done, message)


def test_bounds_no_run_can_meet_are_refused(fmu_dir, tmp_path):
    (tmp_path / "c.toml").write_text(
        'scenario = "helix"\nstop_time = 1.0\n[criteria]\n'
        "final_position_error = { max = 1.0, min = 2.0 }\n"
    )
    done = run_cli("sweep", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"))
    _refused(done, "min = 2.0 is above max = 1.0: no run can meet it")
    assert not (tmp_path / "o").exists()


def test_a_base_that_is_its_own_file_is_named_a_cycle(tmp_path):
    (tmp_path / "self.toml").write_text('base = "self.toml"\nstop_time = 1.0\n')
    _refused(run_cli("run", str(tmp_path / "self.toml")), "is this file itself, and no scenario")


def test_an_xml_that_is_no_model_description_is_one_line(fmu_dir, tmp_path):
    bad = tmp_path / "Bad.fmu"
    with zipfile.ZipFile(bad, "w") as archive:
        archive.writestr("modelDescription.xml", "<?xml version='1.0'?><notFmi/>")
    done = run_cli("run", "helix", "--replace", f"plant={bad}", "--out", str(tmp_path / "o.csv"))
    _refused(done, "no FMI 2.0 or 3.0 model description")
    assert "NoneType" not in done.stderr


def test_a_run_never_writes_over_its_own_scenario_or_fmu(fmu_dir, tmp_path):
    sc = _helix(tmp_path)
    before = sc.read_bytes()
    _refused(run_cli("run", str(sc), "--out", str(sc)), "a .toml file is not a run's result")
    fmu = fmu_dir / "AUVPlant.fmu"
    size = fmu.stat().st_size
    _refused(run_cli("run", str(sc), "--out", str(fmu)), "a .fmu file is not a run's result")
    assert sc.read_bytes() == before and fmu.stat().st_size == size
    plain = tmp_path / "sub" / "helix"  # a scenario named without a suffix: its own path
    plain.parent.mkdir()
    plain.write_bytes(before)
    _refused(run_cli("run", str(plain), "--out", str(plain)), "would replace the scenario")
    assert plain.read_bytes() == before
