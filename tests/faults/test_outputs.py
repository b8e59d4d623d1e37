"""Output paths that cannot surprise (issue 13, family 4): every target is a regular file
of a plain name, written by one run at a time, and nothing of a killed run stays."""

from __future__ import annotations

import fcntl
import os
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from conftest import SCENARIOS, helix_text, run_cli

from cosim.base import scratch
from faults.helpers import mount_namespace


def _one_line_2(done) -> str:
    assert done.returncode == 2, (done.returncode, done.stdout, done.stderr)
    assert "Traceback" not in done.stderr
    (line,) = done.stderr.strip().splitlines()
    return line


def test_an_output_that_is_its_own_sidecar_is_refused(fmu_dir, tmp_path):
    line = _one_line_2(run_cli("helix", "--stop", "0.05", "--out", str(tmp_path / "x.json")))
    assert "a .json file is not a run's result" in line
    assert not (tmp_path / "x.json").exists()


def test_a_trailing_slash_means_a_folder(fmu_dir, tmp_path):
    done = run_cli("helix", "--stop", "0.05", "--out", f"{tmp_path / 'new'}/")
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "new" / "helix-hybrid.csv").is_file()
    again = run_cli("helix", "--stop", "0.05", "--out", str(tmp_path / "new"))  # it exists
    assert again.returncode == 0 and again.stdout.strip() == str(
        tmp_path / "new" / "helix-hybrid.csv"
    )


@pytest.mark.parametrize("device", ["/dev/null", "/dev/full"])
def test_a_device_is_never_replaced_by_a_file(fmu_dir, device):
    if not os.path.exists(device):
        pytest.skip(f"{device} is not on this machine")
    line = _one_line_2(run_cli("helix", "--stop", "0.05", "--out", device))
    assert "is not a regular file" in line
    assert stat.S_ISCHR(os.stat(device).st_mode)


def test_a_second_writer_of_the_same_output_fails_cleanly(fmu_dir, tmp_path):
    out = tmp_path / "x.csv"
    lock = scratch.TargetLock(out)
    lock.acquire()  # another run is writing x.csv
    try:
        line = _one_line_2(run_cli("helix", "--stop", "0.05", "--out", str(out)))
    finally:
        lock.release()
    assert "is being written by another run" in line
    assert not out.exists() and not list(tmp_path.glob(".x.csv.*.tmp"))
    assert run_cli("helix", "--stop", "0.05", "--out", str(out)).returncode == 0  # free again


def test_a_second_export_to_the_same_archive_fails_cleanly(fmu_dir, tmp_path):
    out = tmp_path / "h.ssp"
    lock = scratch.TargetLock(out)
    lock.acquire()
    try:
        line = _one_line_2(run_cli("export-ssp", "helix", "--out", str(out)))
    finally:
        lock.release()
    assert "is being written by another export" in line and not out.exists()


def test_a_failed_run_leaves_only_its_incomplete_result(fmu_dir, tmp_path):
    out = tmp_path / "x.csv"
    assert run_cli("helix", "--stop", "0.05", "--out", str(out)).returncode == 0
    diverging = tmp_path / "d.toml"
    diverging.write_text(helix_text().replace("psi0 = 0.0 }", "psi0 = 0.0, m11 = 1e-300 }"))
    done = run_cli("run", str(diverging), "--stop", "1.0", "--out", str(out))
    assert done.returncode == 1, done.stderr
    assert not out.exists() and not out.with_suffix(".json").exists()
    assert (tmp_path / "x.incomplete.csv").is_file()


def test_temporaries_of_a_killed_run_are_removed_and_live_ones_kept(fmu_dir, tmp_path):
    out = tmp_path / "x.csv"
    stale = tmp_path / ".x.csv.killed.tmp"
    stale.write_text("rows of a run that was killed")
    live = tmp_path / ".x.csv.live.tmp"
    live.write_text("rows of a run still going")
    held = os.open(live, os.O_RDWR)
    fcntl.flock(held, fcntl.LOCK_EX)  # its writer is alive
    try:
        assert run_cli("helix", "--stop", "0.05", "--out", str(out)).returncode == 0
        assert not stale.exists() and live.exists()
    finally:
        os.close(held)


def test_extraction_folders_of_a_killed_run_are_removed_by_the_next(fmu_dir, tmp_path):
    left = Path(tempfile.gettempdir()) / "cosim-run-killed"
    left.mkdir()
    (left / scratch.ALIVE).write_text("")
    (left / "AUVPlant.so").write_text("an extraction")
    assert run_cli("helix", "--stop", "0.05", "--out", str(tmp_path / "x.csv")).returncode == 0
    assert not left.exists()
    assert not list(Path(tempfile.gettempdir()).glob("cosim-*"))  # and nothing of its own


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ('name = "helix"', 'name = "../../ESCAPED"', "must be a plain name"),
        ('name = "helix"', 'name = "/tmp/absolute"', "must be a plain name"),
        ("[controllers.hybrid]", '[controllers."../../../CTRL"]', "must be a plain name"),
    ],
)
def test_names_that_are_not_plain_file_names_are_refused(fmu_dir, tmp_path, old, new, needle):
    path = tmp_path / "s.toml"
    path.write_text(helix_text().replace(old, new, 1))
    line = _one_line_2(run_cli("run", str(path), "--stop", "0.05", cwd=tmp_path))
    assert needle in line
    assert not (tmp_path / "results").exists() and not (tmp_path.parent / "ESCAPED").exists()


def test_a_live_temporary_is_never_judged_stale_and_odd_names_are_cleaned(tmp_path):
    import subprocess
    import sys

    target = tmp_path / "run[1].csv"
    fd, live = scratch.temporary_file(target)  # locked by this process from its first name
    stale = tmp_path / ".run[1].csv.old.tmp"
    stale.write_text("left by a kill")
    try:
        done = subprocess.run(
            [
                sys.executable,
                "-c",
                "import sys, pathlib; from cosim import scratch; "
                "scratch.remove_stale_temporaries(pathlib.Path(sys.argv[1]))",
                str(target),
            ],
            capture_output=True,
            text=True,
        )
        assert done.returncode == 0, done.stderr
        assert live.exists() and not stale.exists()
        assert live.suffix == ".tmp" and not list(tmp_path.glob("*.new"))
    finally:
        os.close(fd)


def test_extraction_folders_of_a_killed_ssp_run_are_removed_by_the_next(fmu_dir, tmp_path):
    ssp = tmp_path / "h.ssp"
    assert run_cli("export-ssp", "helix", "--out", str(ssp)).returncode == 0
    left = Path(tempfile.gettempdir()) / "cosim-ssp-killed"
    left.mkdir()
    (left / scratch.ALIVE).write_text("")
    assert run_cli(str(ssp), "--stop", "0.05", "--out", str(tmp_path / "x.csv")).returncode == 0
    assert not left.exists() and not list(Path(tempfile.gettempdir()).glob("cosim-*"))


def test_a_full_disk_while_the_sidecar_is_written_leaves_neither_file(
    fmu_dir, tmp_path, monkeypatch
):
    """The sidecar's temporary file is ``/dev/full`` (the kernel's ENOSPC on flush): the
    run fails in one line, and its CSV does not stay without its sidecar."""
    real = scratch.temporary_file

    def full_for_sidecars(target: Path, salvage: bool = False):
        fd, path = real(target, salvage)
        if target.suffix == ".json":
            os.dup2(os.open("/dev/full", os.O_WRONLY), fd)
        return fd, path

    monkeypatch.setattr(scratch, "temporary_file", full_for_sidecars)
    line = _one_line_2(run_cli("helix", "--stop", "0.05", "--out", str(tmp_path / "x.csv")))
    assert "cannot write" in line and "x.json: No space left on device" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", ["sweep", "tune"])
def test_a_campaign_into_a_read_only_folder_is_one_line(fmu_dir, tmp_path, command):
    """The result folder is a read-only tmpfs (a mount namespace of the command's own:
    permissions alone do not stop root)."""
    prefix = mount_namespace()
    if prefix is None:
        pytest.skip("no mount namespace here (unshare --mount is not permitted)")
    spec = {
        "sweep": SCENARIOS / "campaigns" / "helix-monte-carlo.toml",
        "tune": SCENARIOS / "tunes" / "paper.toml",
    }[command]
    out = tmp_path / "ro"
    out.mkdir()
    cosim = f"{sys.executable} -m cosim {command} '{spec}' --out '{out}' --quiet"
    done = subprocess.run(
        [*prefix, "sh", "-c", f"mount -t tmpfs -o ro none '{out}' && exec {cosim}"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 2, (done.returncode, done.stderr)
    assert "Traceback" not in done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert "Read-only file system" in line, line
