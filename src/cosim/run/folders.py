"""Output folders a command owns: a new folder, or one it wrote before; never another
command's, never a folder of a user's files.

``sweep``, ``tune`` and ``report`` (a plugin's) write into a folder with :func:`claim`: it
is made if new, and marked as theirs with a manifest (:data:`MANIFEST`). A folder is theirs
if it holds their manifest, or the layout earlier versions wrote (:data:`LAYOUTS`, or the
one the caller names). Another command's folder, or a folder that holds anything else, is
refused in one line: nothing in it is touched. Inside their folder they replace only what
they write. :func:`locked` keeps a second command of the same folder out while one writes.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
from collections.abc import Callable, Iterator
from pathlib import Path

from cosim import __version__
from cosim.base import files
from cosim.base.errors import InputError
from cosim.run import results

#: The manifest of a folder a command owns: ``{"kind": ..., "written_by": ...}``.
MANIFEST = ".cosim-folder.json"
#: A lock file held while a command writes its folder.
LOCK = ".lock"

Layout = Callable[[Path], bool]

#: The layouts earlier versions wrote, without a manifest, by kind.
LAYOUTS: dict[str, Layout] = {
    "sweep": lambda d: (d / "runs.jsonl").is_file() and (d / "fingerprint.json").is_file(),
    "tune": lambda d: (d / "tune.db").is_file(),
}


def kind_of(folder: Path, layouts: dict[str, Layout] | None = None) -> str | None:
    """The kind of command that owns ``folder``: its manifest's, else the first layout it
    matches; None if neither."""
    try:
        found = json.loads(files.head(folder / MANIFEST) or b"null")
    except ValueError:
        found = None
    if isinstance(found, dict) and isinstance(found.get("kind"), str):
        return found["kind"]
    for kind, layout in (layouts or LAYOUTS).items():
        try:
            if layout(folder):
                return kind
        except OSError:
            continue
    return None


@contextlib.contextmanager
def owned(out: Path, kind: str, layout: Layout | None = None) -> Iterator[Path]:
    """``out`` claimed for ``kind`` (:func:`claim`) and locked (:func:`locked`) while the
    block runs; checked before the lock is taken (a folder that is not ours gets no lock
    file) and again under it (two commands of other kinds starting at once). A folder this
    made is removed again if the block fails with nothing but the manifest and lock in it."""
    new = not os.path.lexists(out)
    out = claim(out, kind, layout, mark=False)
    try:
        with locked(out, kind):
            yield claim(out, kind, layout)
    except BaseException:
        if new:
            _remove_if_bare(out)
        raise


def _remove_if_bare(folder: Path) -> None:
    """Remove ``folder`` if it holds only a manifest and a lock (a command that failed
    before it wrote anything)."""
    try:
        if {p.name for p in folder.iterdir()} <= {MANIFEST, LOCK}:
            for name in (MANIFEST, LOCK):
                (folder / name).unlink(missing_ok=True)
            folder.rmdir()
    except OSError:
        pass


def claim(out: Path, kind: str, layout: Layout | None = None, mark: bool = True) -> Path:
    """Make ``out`` the folder of ``kind`` (absolute): made if it is not there, else it must
    be of that kind (:func:`kind_of`; ``layout`` adds the layout the kind wrote before) or
    empty. Anything else is an :class:`InputError`. ``mark``: write the manifest."""
    out = Path(os.path.abspath(out))
    if out.exists() and not out.is_dir():
        raise InputError(f"output {out} is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        entries = {p.name for p in out.iterdir()}
    except OSError as exc:
        raise InputError(f"cannot write {out}: {exc.strerror or exc}") from None
    layouts = {**LAYOUTS, **({kind: layout} if layout is not None else {})}
    found = kind_of(out, layouts)
    if found is not None and found != kind:
        raise InputError(
            f"output {out} is a {found}'s folder, not a {kind}'s: give the {kind} another "
            "folder (nothing in it is touched)"
        )
    if found is None and entries - {LOCK}:
        raise InputError(
            f"output {out} holds files that are not a {kind}'s: give a new or empty folder "
            "(nothing in it is touched)"
        )
    if mark and MANIFEST not in entries:
        manifest = {"kind": kind, "written_by": f"auv-cosim {__version__}"}
        results.write_text(out / MANIFEST, json.dumps(manifest) + "\n")
    return out


@contextlib.contextmanager
def locked(out: Path, kind: str) -> Iterator[None]:
    """Hold ``out/.lock`` while the block runs: a second ``kind`` of the same folder is
    refused in one line."""
    try:  # never through a link, never truncating what is there
        fd = os.open(out / LOCK, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
    except OSError as exc:
        raise InputError(f"cannot lock {out / LOCK}: {exc.strerror or exc}") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise InputError(f"{out} is in use by another {kind}") from None
        yield
    finally:
        os.close(fd)
