"""Reading a file a user names, safely: a regular file or a pipe, never past a size bound.

Every reader of a user-named file (scenario, parameter set, contract, campaign, tune spec,
input table, a run's CSV or Parquet file and its sidecar) goes through :func:`read_bounded`
or :func:`open_bounded`, so that ``/dev/zero``, a link to a device or a growing file is one
line and exit 2, never the machine's memory. A pipe (``--parameters <(...)``) is read up to
the bound. The bounds, by kind, and the environment variable that overrides each (in MiB):

* ``text`` (contract, SSV, TOML, names file, input table, sidecar): 64 MiB,
  ``COSIM_MAX_TEXT_MIB``. These are parsed whole into Python objects.
* ``result`` (a run's CSV or Parquet file, read for figures, animations and reports):
  2 GiB, ``COSIM_MAX_RESULT_MIB`` (a 1-hour mission at 100 Hz is about 300 MB).
"""

from __future__ import annotations

import hashlib
import io
import os
import stat
from pathlib import Path
from typing import BinaryIO

from cosim.base.errors import InputError, ResourceError

#: The default bound of each kind, in bytes, and the variable that overrides it (MiB).
LIMITS: dict[str, tuple[int, str]] = {
    "text": (64 * 2**20, "COSIM_MAX_TEXT_MIB"),
    "result": (2 * 2**30, "COSIM_MAX_RESULT_MIB"),
}


def limit(kind: str) -> int:
    """The bound of ``kind`` in bytes, the override's if set (a positive number of MiB)."""
    default, variable = LIMITS[kind]
    return size_from_environment(variable, default, "MiB")


def size_from_environment(variable: str, default: int, unit: str) -> int:
    """The size in bytes the environment variable ``variable`` gives as a positive number of
    ``unit`` (``"MiB"`` or ``"GiB"``), or ``default`` if it is not set; any other value is an
    :class:`InputError`."""
    raw = os.environ.get(variable, "").strip()
    if not raw:
        return default
    try:
        amount = float(raw)
    except ValueError:
        amount = -1.0
    scale = {"MiB": 2**20, "GiB": 2**30}[unit]
    if not 0 < amount < 2**60 / scale:
        raise InputError(f"{variable}={raw!r}: give a positive number of {unit}")
    return int(amount * scale)


def _mib(size: int) -> str:
    return f"{size / 2**20:g} MiB"


def checked(path: Path, kind: str, what: str, pipes: bool = True) -> tuple[int, bool]:
    """The bound of ``kind``, and whether ``path`` is a pipe; anything but a regular file
    (links followed) or a pipe (unless ``pipes`` is False: a command's own files), or a
    regular file beyond the bound, is an :class:`InputError` naming ``what`` and the
    variable that raises the bound."""
    bound = limit(kind)
    try:
        info = os.stat(path)
    except FileNotFoundError:  # of the machine or the files, as an unreadable one
        raise ResourceError(f"{what} {path} not found") from None
    except (OSError, ValueError) as exc:
        raise ResourceError(f"{what} {path} cannot be read: {_reason(exc)}") from None
    pipe = pipes and stat.S_ISFIFO(info.st_mode)
    if not (pipe or stat.S_ISREG(info.st_mode)):
        kinds = "a regular file or a pipe" if pipes else "a regular file"
        raise InputError(f"{what} {path} is not {kinds}")
    if info.st_size > bound:
        raise InputError(_too_large(path, kind, what, bound))
    return bound, pipe


def _too_large(path: Path, kind: str, what: str, bound: int) -> str:
    return f"{what} {path} is larger than {_mib(bound)}; refused (raise it with {LIMITS[kind][1]})"


def _reason(exc: BaseException) -> str:
    return getattr(exc, "strerror", None) or str(exc)


def read_bounded(path: Path, kind: str, what: str, pipes: bool = True) -> bytes:
    """The bytes of ``path`` (see :func:`checked`), never reading past the bound."""
    path = Path(path)
    bound, _ = checked(path, kind, what, pipes)
    try:
        with open(path, "rb") as handle:
            data = handle.read(bound + 1)
    except OSError as exc:
        raise ResourceError(f"{what} {path} cannot be read: {_reason(exc)}") from None
    if len(data) > bound:
        raise InputError(_too_large(path, kind, what, bound))
    return data


def read_text(path: Path, kind: str, what: str) -> str:
    """:func:`read_bounded`, decoded as UTF-8 (a BOM dropped); other bytes are bad input."""
    try:
        return read_bounded(path, kind, what).decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"{what} {path} is not UTF-8 text") from None


class _Bounded(io.RawIOBase):
    """A raw reader that raises :class:`InputError` once more than ``bound`` bytes pass."""

    def __init__(self, handle: io.FileIO, bound: int, message: str) -> None:
        self._handle, self._left, self._message = handle, bound, message
        self.tail = b""  # the last byte read so far: b"\n" if the text read ends a line

    def readable(self) -> bool:
        return True

    def readinto(self, buffer) -> int:
        view = memoryview(buffer).cast("B")
        got = self._handle.readinto(view[: min(len(view), self._left + 1)])
        got = got or 0
        self._left -= got
        if got:
            self.tail = bytes(view[got - 1 : got])
        if self._left < 0:
            raise InputError(self._message)
        return got

    def close(self) -> None:
        self._handle.close()
        super().close()


def open_bounded(path: Path, kind: str, what: str) -> BinaryIO:
    """A buffered binary reader of ``path`` (see :func:`checked`) that raises
    :class:`InputError` as soon as more than the bound has been read (for parsers that
    stream, such as pandas' CSV reader). The caller closes it; once read to its end,
    :func:`ends_a_line` tells whether the text's last line is whole."""
    path = Path(path)
    bound, _ = checked(path, kind, what)
    try:
        handle = open(path, "rb", buffering=0)
    except OSError as exc:
        raise ResourceError(f"{what} {path} cannot be read: {_reason(exc)}") from None
    raw = _Bounded(handle, bound, _too_large(path, kind, what, bound))
    return io.BufferedReader(raw)


def ends_a_line(handle: BinaryIO) -> bool:
    """Whether what a reader of :func:`open_bounded` has read is empty or ends with a
    newline (a file cut by a crash or a full disk ends mid-line)."""
    tail = handle.raw.tail  # type: ignore[attr-defined]
    return tail in (b"", b"\n")


def head(path: Path, size: int = 4096) -> bytes | None:
    """The first ``size`` bytes of ``path`` if it is a regular file (no link followed, a
    FIFO never waited for); None otherwise: for a look at a file in a folder a user names."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return None
        return os.read(fd, size)
    except OSError:
        return None
    finally:
        os.close(fd)


def ends_with_newline(path: Path) -> bool:
    """Whether the regular file ``path`` is empty or ends with a newline (a log whose last
    line a crash cut does not)."""
    with open(path, "rb") as handle:
        if handle.seek(0, os.SEEK_END) == 0:
            return True
        handle.seek(-1, os.SEEK_END)
        return handle.read(1) == b"\n"


def digest(path: Path) -> str:
    """The SHA-256 of a file's content, read in chunks (any size: nothing is kept)."""
    found = hashlib.sha256()
    try:
        with open(path, "rb") as handle:
            for chunk in iter(lambda: handle.read(2**20), b""):
                found.update(chunk)
    except OSError as exc:
        raise ResourceError(f"{path} cannot be read: {_reason(exc)}") from None
    return found.hexdigest()
