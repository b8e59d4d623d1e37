"""The executor's run folders: made per executor, locked while it lives, and what a killed
one leaves removed by the next, never anything else."""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
import tempfile

from cosim.campaigns import executor


def test_only_folders_whose_lock_is_free_are_removed(tmp_path, monkeypatch):
    dead = tmp_path / "cosim-runs-dead"
    dead.mkdir()
    (dead / ".alive").write_text("")
    (dead / "x.so").write_text("left by a kill")
    live = tmp_path / "cosim-runs-live"
    live.mkdir()
    held = os.open(live / ".alive", os.O_RDWR | os.O_CREAT)
    fcntl.flock(held, fcntl.LOCK_EX)  # its executor is alive (here, in this process)
    old = tmp_path / "cosim-runs-old"  # no lock file: not ours to judge
    old.mkdir()
    strange = tmp_path / "cosim-runs-99999999999999999999-\u00b2"
    strange.mkdir()
    target = tmp_path / "elsewhere"
    target.mkdir()
    (target / ".alive").write_text("")
    (tmp_path / "cosim-runs-link").symlink_to(target)
    try:
        # the lock is per open file: a child process tries it, as the next executor would
        code = subprocess.run(
            [
                sys.executable,
                "-c",
                (
                    "import tempfile, sys; tempfile.gettempdir = lambda: sys.argv[1]; "
                    "from cosim import scratch; scratch.remove_abandoned('cosim-runs-')"
                ),
                str(tmp_path),
            ],
            capture_output=True,
            text=True,
        )
        assert code.returncode == 0, code.stderr
    finally:
        os.close(held)
    assert not dead.exists()
    assert live.is_dir() and old.is_dir() and strange.is_dir() and target.is_dir()
    assert (target / ".alive").exists()


def test_an_executor_holds_its_folder_and_removes_it(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    with executor.Executor() as ex:
        root = ex.root
        fd = os.open(os.path.join(root, ".alive"), os.O_RDWR)
        try:  # another open file of it cannot take the lock while the executor lives
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                locked = False
            except OSError:
                locked = True
        finally:
            os.close(fd)
        assert locked
    assert not os.path.exists(root)
