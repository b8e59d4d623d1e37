"""Temporary folders and files that a killed process cannot leave behind for long.

Whoever makes one holds an ``flock`` on it for as long as it lives: a folder through its
``.alive`` file, a temporary result file on the file itself. The kernel drops a lock when
its process dies, in any PID namespace, so the next run can tell an abandoned one from one
in use: if it can take the lock, nobody holds it, and it is removed. Only real folders
and files of this user that match our own patterns are ever judged; anything else is left
alone.
"""

from __future__ import annotations

import fcntl
import glob
import os
import shutil
import stat
import tempfile
from pathlib import Path

ALIVE = ".alive"


class Folder:
    """A temporary folder ``<prefix>XXXX`` below the temporary folder, locked while open;
    :meth:`close` removes it. Abandoned ones of the same prefix are removed first."""

    def __init__(self, prefix: str) -> None:
        remove_abandoned(prefix)
        self.path = Path(tempfile.mkdtemp(prefix=prefix))
        self._fd = os.open(self.path / ALIVE, os.O_RDWR | os.O_CREAT, 0o600)
        fcntl.flock(self._fd, fcntl.LOCK_EX)

    def close(self) -> None:
        """Remove the folder and release it."""
        shutil.rmtree(self.path, ignore_errors=True)
        os.close(self._fd)


#: Folders made with :func:`hold`, by path, until :func:`release`: their lock must live as
#: long as they do, and the object that owns them (a scenario) is plain data.
_HELD: dict[Path, Folder] = {}


def hold(prefix: str) -> Path:
    """A new locked temporary folder (as :class:`Folder`), released by :func:`release`."""
    folder = Folder(prefix)
    _HELD[folder.path] = folder
    return folder.path


def release(path: Path) -> None:
    """Remove a folder made with :func:`hold` (or any folder: removed)."""
    folder = _HELD.pop(Path(path), None)
    if folder is not None:
        folder.close()
    else:
        shutil.rmtree(path, ignore_errors=True)


def _free(fd: int) -> bool:
    """Whether nobody holds the lock on ``fd`` (it is taken and released to find out)."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    fcntl.flock(fd, fcntl.LOCK_UN)
    return True


def remove_abandoned(prefix: str) -> None:
    """Remove the folders ``<prefix>*`` of the temporary folder that killed processes left:
    real folders of this user whose ``.alive`` lock nobody holds."""
    for folder in Path(tempfile.gettempdir()).glob(f"{prefix}*"):
        try:
            info = folder.lstat()
            if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.getuid():
                continue
            fd = os.open(folder / ALIVE, os.O_RDWR | os.O_NOFOLLOW)
        except OSError:
            continue
        try:
            abandoned = _free(fd)
        finally:
            os.close(fd)
        if abandoned:
            shutil.rmtree(folder, ignore_errors=True)


def temporary_file(target: Path, salvage: bool = False) -> tuple[int, Path]:
    """A new temporary file beside ``target`` (``.<name>.XXXX.tmp``), locked by this
    process: its open descriptor and path. Abandoned ones of the same target are removed.
    ``salvage``: the file is a CSV written row by row, whose rows the guard keeps if this
    process dies (:mod:`cosim.cli.process_guard`)."""
    remove_stale_temporaries(target)
    # made under a name the stale check does not match, locked, then renamed into it: no
    # other process ever sees it unlocked
    fd, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".new")
    fcntl.flock(fd, fcntl.LOCK_EX)
    path = Path(name).with_suffix(".tmp")
    os.rename(name, path)
    _report(target, SALVAGE if salvage else TEMPORARY)
    return fd, path


_REPORTS: list[int] = []
_REPORTED: set[str] = set()
#: The kinds of line :func:`report_temporaries` writes: a target with temporary files or a
#: lock beside it, a target whose temporary CSV keeps its rows, and a note.
TEMPORARY, SALVAGE, NOTE = "T", "K", "N"


def report_temporaries(fd: int) -> None:
    """Write to ``fd`` the target of every temporary file and lock made from now on, once
    each, one per line after its kind (:mod:`cosim.cli.process_guard` cleans up after this
    process if it dies)."""
    _REPORTS[:] = [fd]
    _REPORTED.clear()


def _report(target: Path, kind: str = TEMPORARY) -> None:
    line = f"{kind} {Path(target).resolve()}"
    if not _REPORTS or line in _REPORTED:
        return
    _REPORTED.add(line)
    try:
        os.write(_REPORTS[0], f"{line}\n".encode())
    except OSError:  # a full pipe: that target's leftovers wait for its next writer
        pass


def note(text: str) -> None:
    """Write one note line to the guard, waiting if its pipe is full (the guard reads it
    as it comes); nothing without a guard."""
    if not _REPORTS:
        return
    fd = _REPORTS[0]
    os.set_blocking(fd, True)
    try:
        os.write(fd, f"{NOTE} {text}\n".encode())
    except OSError:
        pass
    finally:
        os.set_blocking(fd, False)


def remove_stale_lock(target: Path) -> None:
    """Remove the lock beside ``target`` if nobody holds it (its writer is gone)."""
    lock = TargetLock(target)
    try:
        lock.acquire()
    except OSError:
        return
    lock.release()


def remove_stale_temporaries(target: Path) -> None:
    """Remove the ``.<name>.*.tmp`` files beside ``target`` whose writer is gone."""
    for path in stale_temporaries(target):
        path.unlink(missing_ok=True)


def stale_temporaries(target: Path) -> list[Path]:
    """The ``.<name>.*.tmp`` files beside ``target`` whose writer is gone (real files of
    this user that nobody holds locked), newest first."""
    try:
        candidates = list(target.parent.glob(f".{glob.escape(target.name)}.*.tmp"))
    except OSError:
        return []
    found: list[tuple[float, Path]] = []
    for path in candidates:
        try:
            info = path.lstat()
            if not stat.S_ISREG(info.st_mode) or info.st_uid != os.getuid():
                continue
            fd = os.open(path, os.O_RDWR | os.O_NOFOLLOW)
        except OSError:
            continue
        try:
            stale = _free(fd)
        finally:
            os.close(fd)
        if stale:
            found.append((info.st_mtime, path))
    return [path for _, path in sorted(found, reverse=True)]


class TargetLock:
    """An exclusive lock on writing ``target``, held through ``.<name>.lock`` beside it.

    A second writer of the same target fails at once with :class:`BlockingIOError`. The
    lock file is removed on release; a taker checks that the file it locked is still the
    one at the path (another may have removed it in between) and tries again if not.
    """

    def __init__(self, target: Path) -> None:
        self.target = target
        self.path = target.with_name(f".{target.name}.lock")
        self._fd: int | None = None

    def acquire(self) -> None:
        """Take the lock, or raise :class:`BlockingIOError` if another process has it."""
        for _ in range(10):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o600)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise BlockingIOError(f"{self.path} is held") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self._fd = fd
                _report(self.target)
                return
            os.close(fd)  # removed by its last holder in between: take the new one
        raise BlockingIOError(f"{self.path} keeps changing")

    def release(self) -> None:
        """Remove the lock file and drop the lock."""
        if self._fd is not None:
            self.path.unlink(missing_ok=True)
            os.close(self._fd)
            self._fd = None
