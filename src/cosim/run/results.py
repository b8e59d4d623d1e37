"""What a run produced (:class:`Result`, or a :class:`RunFailed` holding the rows done),
and writing it: CSV at full precision plus a JSON sidecar, both atomically."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from cosim.base import scratch
from cosim.base.errors import InputError, SimulationError
from cosim.config.fields import is_number


@dataclass
class Result:
    """Recorded signals: ``data[:, 0]`` is time, ``columns`` names every column.

    ``data`` holds time and the Real outputs (float64); ``typed`` the columns of the other
    recorded types after them, one exact array each (int8 to uint64, bool, float32).
    ``types`` gives each column's FMI type. String and Binary outputs are not recorded.
    """

    columns: list[str]
    data: np.ndarray
    units: dict[str, str]
    metadata: dict
    complete: bool = True
    signals: list[tuple[str, str]] = field(default_factory=list)  # (component, output)
    typed: list[np.ndarray] = field(default_factory=list)
    types: dict[str, str] = field(default_factory=dict)

    def to_dataframe(self) -> Any:
        """The result as a pandas DataFrame (one column per signal, ``time`` first; the
        typed columns keep their dtypes)."""
        import pandas as pd

        width = self.data.shape[1] if self.data.ndim == 2 else 0
        frame = pd.DataFrame(self.data, columns=self.columns[:width])
        if self.typed:
            extra = dict(zip(self.columns[width:], self.typed))
            frame = pd.concat([frame, pd.DataFrame(extra, index=frame.index)], axis=1)
        return frame


class RunFailed(SimulationError):
    """The run stopped early (an FMU failed); ``result`` holds the rows completed."""

    def __init__(self, message: str, result: Result) -> None:
        super().__init__(message)
        self.result = result


class Divergence(RunFailed):
    """A recorded signal became non-finite; ``result`` holds the rows up to that point."""


class Interrupted(RunFailed):
    """A stop was requested (:class:`~cosim.base.stop.StopToken`); the run stopped at a step
    boundary."""

    exit_code = 130


_UMASK = os.umask(0)
os.umask(_UMASK)


def json_safe(value: Any) -> Any:
    """``value`` as strict JSON can hold it: a float that is not finite becomes None (JSON
    has no NaN or infinity); anything else is returned as it is."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


def json_number(value: Any) -> float | None:
    """A number for strict JSON: None for None, NaN and infinities, else a float."""
    return None if value is None else json_safe(float(value))


def json_safe_items(mapping: Mapping[str, Any]) -> dict[str, Any]:
    """:func:`json_safe` of every value."""
    return {k: json_safe(v) for k, v in mapping.items()}


#: [bytes] what the names derived from an output's add to it: the temporary file of its
#: partial result's sidecar, ``.<stem>.incomplete.json.XXXXXXXX.tmp``, is the longest
DERIVED = len("..incomplete.json.XXXXXXXX.tmp")


def check_name(path: Path) -> None:
    """Fail early if ``path``, or a name derived from it (its sidecar, partial result,
    temporary files, lock), would be longer than the file system takes."""
    path = Path(path)
    folder = next((p for p in path.parents if _is_folder(p)), Path("."))
    try:
        name_max = os.pathconf(folder, "PC_NAME_MAX")
        path_max = os.pathconf(folder, "PC_PATH_MAX")
    except (OSError, ValueError):
        name_max, path_max = 255, 4096
    for i, part in enumerate(path.parts):
        size = len(os.fsencode(part))
        # a folder's name as it is; the file's stem gets the longest derived name's additions
        most = (
            name_max
            if i < len(path.parts) - 1
            else name_max - DERIVED + size - len(os.fsencode(Path(part).stem))
        )
        if size > most:
            raise InputError(
                f"output {_shown(str(path))}: the name {_shown(part)} is {size} bytes; this "
                f"file system takes at most {most} for it (with the names derived from it)"
            )
    full = len(os.fsencode(os.path.abspath(path))) + DERIVED
    if full > path_max:
        raise InputError(
            f"output {_shown(str(path))}: the path is {full - DERIVED} bytes; with the names "
            f"derived from it, this system takes at most {path_max - DERIVED}"
        )


def _shown(text: str) -> str:
    """``text``, cut to 60 characters for a message."""
    return text if len(text) <= 60 else f"{text[:57]}..."


def _is_folder(path: Path) -> bool:
    try:
        return path.is_dir()
    except OSError:
        return False


def check_writable(path: Path) -> None:
    """Fail early, before a run, if ``path`` cannot become a regular file (a folder, a
    device, a pipe are refused: writing would replace them), or its name is too long."""
    path = Path(path)
    check_name(path)
    if path.is_dir():
        raise InputError(f"output {path} is a folder, not a file")
    if path.exists() and not path.is_file():
        raise InputError(f"output {path} is not a regular file (a device, a pipe?): give a file")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise InputError(f"output {path}: {parent} is not a folder")
            break


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (temporary file in the same folder, then rename)."""
    write_bytes(path, text.encode("utf-8"))


def write_table(stem: Path, table: Any, table_format: str = "csv") -> Path:
    """Write the DataFrame ``table`` atomically as ``stem.csv`` (numbers in shortest
    round-trip form) or ``stem.parquet`` (pyarrow, zstd); return the path."""
    if table_format == "parquet":
        import io

        path = stem.with_suffix(".parquet")
        buffer = io.BytesIO()
        _numeric_where_possible(table).to_parquet(buffer, index=False, compression="zstd")
        write_bytes(path, buffer.getvalue())
        return path
    path = stem.with_suffix(".csv")
    write_text(path, table.to_csv(index=False))
    return path


def _numeric_where_possible(table: Any) -> Any:
    """``table`` with its object columns of numbers and None (a metric missing from some
    rows, or from all) as float columns, None as NaN: what reading the CSV back gives."""
    import pandas as pd

    out = table.copy()
    for name in out.columns:
        column = out[name]
        if column.dtype == object and all(v is None or is_number(v) for v in column):
            out[name] = pd.to_numeric(column).astype(float)
    return out


def write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, then
    rename): a full disk or an interrupt leaves nothing half-written."""
    check_writable(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = scratch.temporary_file(path)
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
            os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; results are ordinary files
            os.replace(tmp, path)  # while still open, so still locked: never judged stale
    except OSError as exc:  # a full disk, say: nothing half-written stays
        Path(tmp).unlink(missing_ok=True)
        raise InputError(f"cannot write {path}: {exc.strerror or exc}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def csv_rows(rows: np.ndarray, typed: Sequence[np.ndarray] = ()) -> str:
    """CSV lines of ``rows`` and then the ``typed`` columns: numbers in shortest round-trip
    form (a Float32 in its own), integers exact, Booleans 0 and 1."""
    if not len(typed):
        return "".join([",".join(map(repr, row)) + "\n" for row in rows.tolist()])
    texts = [_column_text(column) for column in typed]
    return "".join(
        [
            ",".join(map(repr, row)) + "," + ",".join(extra) + "\n"
            for row, extra in zip(rows.tolist(), zip(*texts))
        ]
    )


def _column_text(column: np.ndarray) -> list[str]:
    if column.dtype == np.bool_:
        return ["1" if v else "0" for v in column.tolist()]
    if column.dtype == np.float32:
        return [str(v) for v in column]  # numpy's shortest form of a float32
    return list(map(str, column.tolist()))


class CsvStream:
    """A CSV result written while it is produced, into a temporary file beside ``path``.

    :meth:`finish` renames it into place with its sidecar (also to the ``.incomplete.csv``
    of a failed run); :meth:`discard` removes it. Header: the exact variable names.
    """

    #: whether the rows written so far are kept if the process dies (a CSV's lines are
    #: whole once flushed; a Parquet file without its footer is nothing)
    salvage = True

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        check_writable(self.path)  # now; the file itself comes with the first rows
        if sidecar_path(self.path) == self.path:
            raise InputError(
                f"output {self.path} would be overwritten by its own sidecar "
                "(name.json beside name.csv): give a .csv name"
            )
        self.handle: TextIO | None = None
        self.rows = 0
        self.lock = scratch.TargetLock(self.path)  # taken with the file, held until close

    def _open(self, columns: list[str]) -> TextIO:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.lock.acquire()
            fd, self.tmp = scratch.temporary_file(self.path, self.salvage)
        except BlockingIOError:
            raise InputError(f"output {self.path} is being written by another run") from None
        except OSError as exc:
            raise InputError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        return self._start(fd, columns)

    def _start(self, fd: int, columns: list[str]) -> Any:
        """The open file of descriptor ``fd``, its header written."""
        handle = os.fdopen(fd, "w", encoding="utf-8", newline="\n")
        handle.write(",".join(columns) + "\n")
        return handle

    def write(self, columns: list[str], rows: np.ndarray, typed: Sequence[np.ndarray] = ()) -> None:
        """Append ``rows`` and their ``typed`` columns (the file and its header come with
        the first call)."""
        if self.handle is None:
            self.handle = self._open(columns)
        try:
            self.handle.write(csv_rows(rows, typed))
            self.handle.flush()  # whole rows in the file: kept if the process dies
        except OSError as exc:
            self.discard()
            raise InputError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        self.rows += len(rows)

    def finish(self, result: Result, target: Path | None = None) -> Path:
        """Close, rename to ``target`` (default: the path given) and write the sidecar."""
        target = Path(target) if target is not None else self.path
        if self.handle is None:
            self.handle = self._open(result.columns)
        sidecar = sidecar_path(target)
        try:
            self.handle.flush()
            os.fsync(self.handle.fileno())
            os.chmod(self.tmp, 0o666 & ~_UMASK)
            try:  # the sidecar first: a CSV never stays without it
                write_text(sidecar, json.dumps(_sidecar(result, self.rows), indent=2) + "\n")
            except InputError:
                self.discard()
                raise
            try:
                os.replace(self.tmp, target)  # while still open, so still locked
            except OSError:
                sidecar.unlink(missing_ok=True)
                raise
            self.handle.close()
        except OSError as exc:  # a full disk, say: nothing half-written stays
            self.discard()
            raise InputError(f"cannot write {target}: {exc.strerror or exc}") from None
        return target

    def discard(self) -> None:
        """Remove the temporary file (nothing written stays)."""
        if self.handle is not None:
            self.handle.close()
            Path(self.tmp).unlink(missing_ok=True)

    def close(self) -> None:
        """Let other writers of this path go on (after :meth:`finish` or :meth:`discard`)."""
        self.lock.release()


class ParquetStream(CsvStream):
    """The same result as Parquet (pyarrow, zstd): one row group per block of rows, float64
    columns under the CSV's headers; the sidecar is the CSV's. Smaller and faster to read
    than the CSV."""

    salvage = False

    def _start(self, fd: int, columns: list[str]) -> Any:
        handle = os.fdopen(fd, "wb")
        self.columns = columns
        self.writer: Any = None  # with the first block: its typed columns give the schema
        return handle

    def write(self, columns: list[str], rows: np.ndarray, typed: Sequence[np.ndarray] = ()) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        if self.handle is None:
            self.handle = self._open(columns)
        try:
            arrays = [pa.array(rows[:, i]) for i in range(rows.shape[1])]
            arrays += [pa.array(column) for column in typed]
            if self.writer is None:
                self.schema = pa.schema(
                    [(c, a.type) for c, a in zip(self.columns, arrays)]
                    + [(c, pa.float64()) for c in self.columns[len(arrays) :]]
                )
                self.writer = pq.ParquetWriter(self.handle, self.schema, compression="zstd")
            table = pa.Table.from_arrays(arrays, schema=self.schema)
            self.writer.write_table(table)
        except OSError as exc:
            self.discard()
            raise InputError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        self.rows += len(rows)

    def discard(self) -> None:
        if self.handle is not None and self.writer is not None:
            try:
                self.writer.close()  # else its finalizer writes to the closed file
            except (OSError, ValueError):
                pass
        super().discard()

    def finish(self, result: Result, target: Path | None = None) -> Path:
        if self.handle is None:
            self.handle = self._open(result.columns)
        try:
            if self.writer is None:  # no rows came: an empty file of the result's columns
                self.write(result.columns, result.data.reshape(0, -1), result.typed)
            assert self.writer is not None
            self.writer.close()  # the footer; the file stays open, and locked
        except OSError as exc:
            self.discard()
            raise InputError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        return super().finish(result, target)


#: The result formats of a run, by name: (writer, file suffix).
FORMATS: dict[str, tuple[type[CsvStream], str]] = {
    "csv": (CsvStream, ".csv"),
    "parquet": (ParquetStream, ".parquet"),
}


def sidecar_path(csv_path: Path) -> Path:
    """``name.json`` beside ``name.csv``."""
    return csv_path.with_suffix(".json")


def _sidecar(result: Result, rows: int) -> dict:
    return {
        **result.metadata,
        "complete": result.complete,
        "rows": rows,
        "units": result.units,
        "types": result.types,
    }


def remove(csv_path: Path) -> None:
    """Delete ``csv_path`` and its sidecar if they exist."""
    Path(csv_path).unlink(missing_ok=True)
    sidecar_path(Path(csv_path)).unlink(missing_ok=True)


def salvage(target: Path, why: str) -> Path | None:
    """Keep the rows of the CSV a dead process was writing to ``target`` (its abandoned
    temporary file, cut after the last whole line) as ``<name>.incomplete.csv``, with a
    sidecar saying ``why``; None if it had written no row (see :mod:`cosim.cli.process_guard`)."""
    lock = scratch.TargetLock(Path(target))
    try:
        lock.acquire()  # a new writer of the target owns what is beside it now
    except OSError:
        return None
    try:
        return _salvage(Path(target), why)
    finally:
        lock.release()


def _salvage(target: Path, why: str) -> Path | None:
    found = scratch.stale_temporaries(target)
    if not found:
        return None
    tmp, partial = found[0], incomplete_path(target)
    try:
        with open(tmp, "r+b") as handle:
            lines = sum(chunk.count(b"\n") for chunk in iter(lambda: handle.read(2**20), b""))
            end = handle.tell()
            while end > 0:  # back to the end of the last whole line
                start = max(0, end - 2**16)
                handle.seek(start)
                cut = handle.read(end - start).rfind(b"\n")
                if cut >= 0:
                    end = start + cut + 1
                    break
                end = start
            handle.truncate(end)
        rows = lines - 1  # after the header
        if rows < 1:
            return None
        sidecar = {"complete": False, "rows": rows, "failure": why, "salvaged": True}
        write_text(sidecar_path(partial), json.dumps(sidecar, indent=2) + "\n")
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, partial)
        remove(target)  # as after a failed run: an earlier result does not stay beside it
    except (OSError, InputError):
        return None
    return partial


def incomplete_path(csv_path: Path) -> Path:
    """``name.incomplete.csv`` beside the requested ``name.csv`` (``.parquet``: the same)."""
    csv_path = Path(csv_path)
    suffix = csv_path.suffix if csv_path.suffix in (".csv", ".parquet") else ".csv"
    return csv_path.with_name(f"{csv_path.stem}.incomplete{suffix}")
