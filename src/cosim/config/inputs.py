"""Input tables: a CSV of ``time`` and input values that drives inputs of components.

A scenario names them in ``[[inputs]]`` (``file``: a CSV below the scenario's folder, ``to``:
a component or a list of them); ``run --input COMPONENT=FILE`` adds one from the working
folder. The first column is ``time`` [s], non-decreasing (one repeated time marks a jump, as
in FMPy); every other column names an input of at least one of the ``to`` components. What
needs no FMU is checked here, when the table is read: the size, the header, the time column,
NaN. What needs the FMUs (each column an unconnected input, of a type a table can set, no
event on it; each value of its input's type) is checked by :func:`cosim.run.checks.check_inputs`
before the run. The master applies a table with FMPy's own ``fmpy.simulation.Input``
(:mod:`cosim.run.input_feed`).
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
from dataclasses import dataclass
from pathlib import Path

from cosim.base import files
from cosim.base.errors import InputError
from cosim.config.fields import distinct_names

#: The key under which the scenario loader keeps a table's file as it was written (its
#: ``file`` is then the resolved path, checked against the folder of the file naming it).
SOURCE_KEY = "source"
#: The most columns an input table may have (as many as an FMU may declare variables). Its
#: size is bounded as a text file's (:mod:`cosim.base.files`: 64 MiB; a 1-hour log of 8 signals
#: at 100 Hz is about 50 MiB).
MAX_COLUMNS = 100_000


@dataclass(frozen=True)
class InputTable:
    """One table: its ``columns`` (after ``time``), its rows as text cells, and where it
    came from. The content travels with the scenario (to Dask workers, too)."""

    source: str  # the file as it was named, for messages and the sidecar
    path: Path  # the file, resolved
    to: tuple[str, ...]  # the components it drives
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]  # time first, as text (each parsed as its input's type)
    sha256: str
    layer: str  # "scenario" or "--input"

    @property
    def times(self) -> list[float]:
        return [float(row[0]) for row in self.rows]

    def describe(self) -> dict[str, object]:
        """The table as the sidecar lists it."""
        return {
            "file": self.source,
            "to": list(self.to),
            "columns": list(self.columns),
            "rows": len(self.rows),
            "sha256": self.sha256,
            "set_by": self.layer,
        }


def read_table(path: Path, to: tuple[str, ...], where: str, layer: str, source: str) -> InputTable:
    """Read and check the input table at ``path`` (``where`` starts every message)."""
    raw = files.read_bounded(path, "text", f"{where}: input table")
    what = f"{where}: input table {source}"
    lines = _lines(raw, what)
    header = _header(lines[0], what)
    rows = lines[1:]
    if not rows:
        raise InputError(f"{what} has no rows")
    _check_rows(rows, header, what)
    return InputTable(
        source=source,
        path=path.resolve(),
        to=to,
        columns=tuple(header[1:]),
        rows=tuple(tuple(row) for row in rows),
        sha256=hashlib.sha256(raw).hexdigest(),
        layer=layer,
    )


def _lines(raw: bytes, what: str) -> list[list[str]]:
    """The non-empty CSV lines of a table's bytes (UTF-8, a BOM allowed), cells stripped."""
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"{what} is not UTF-8 text") from None
    try:
        lines = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise InputError(f"{what} is not CSV: {exc}") from None
    lines = [[cell.strip() for cell in line] for line in lines if line]
    if not lines:
        raise InputError(f"{what} is empty")
    return lines


def _header(line: list[str], what: str) -> list[str]:
    """A table's header: ``time``, then at least one and at most :data:`MAX_COLUMNS` - 1
    distinct, non-empty column names."""
    header = [name.strip('"') for name in line]
    if header[0] != "time":
        raise InputError(f"{what}: the first column must be 'time'")
    if len(header) < 2:
        raise InputError(f"{what} has no column besides time")
    if len(header) > MAX_COLUMNS:
        raise InputError(f"{what} has {len(header)} columns, more than {MAX_COLUMNS}")
    seen: set[str] = set()
    for name in header:
        if not name or name in seen:
            raise InputError(f"{what}: column {name!r} is empty or twice")
        seen.add(name)
    return header


def _check_rows(rows: list[list[str]], header: list[str], what: str) -> None:
    """Every row as wide as the header, with no NaN or infinity, at finite times that never
    decrease and span less than a float can hold."""
    previous = -math.inf
    for n, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise InputError(f"{what}, line {n}: {len(row)} cells, the header has {len(header)}")
        bad = next((i for i, c in enumerate(row) if c.lower().lstrip("+-") in _NOT_FINITE), None)
        if bad is not None:
            raise InputError(f"{what}, line {n}: {header[bad]} is {row[bad]}")
        t = _time(row[0], f"{what}, line {n}")
        if t < previous:
            raise InputError(
                f"{what}, line {n}: time {t!r} is before the row above ({previous!r}); "
                "times must not decrease"
            )
        previous = t
    first, last = float(rows[0][0]), float(rows[-1][0])
    if not math.isfinite(last - first):
        raise InputError(
            f"{what}: its times span {first!r} to {last!r}, too far apart to interpolate"
        )


_NOT_FINITE = ("nan", "inf", "infinity")


def _time(cell: str, where: str) -> float:
    """A row's time: a finite number."""
    try:
        t = float(cell)
    except ValueError:
        raise InputError(f"{where}: time {cell!r} is not a number") from None
    if not math.isfinite(t):
        raise InputError(f"{where}: time {cell} is infinite")
    return t


def components_of(value: object, where: str) -> tuple[str, ...]:
    """``to``: one component's name or a non-empty list of them."""
    names = [value] if isinstance(value, str) else value
    if not distinct_names(names):
        raise InputError(f"{where}: give a component's name or a list of distinct names to feed")
    assert isinstance(names, list)
    return tuple(names)


def from_scenario(specs: object, where: str) -> tuple[InputTable, ...]:
    """The ``[[inputs]]`` of a scenario, each ``file`` resolved by the loader (below the
    folder of the scenario file that names it)."""
    if not isinstance(specs, list):
        raise InputError(f"{where}: inputs must be an array of tables ([[inputs]])")
    tables = []
    for i, spec in enumerate(specs):
        w = f"{where}: inputs[{i}]"
        if not isinstance(spec, dict):
            raise InputError(f"{w} must be a table")
        unknown = sorted(set(spec) - {"file", "to", SOURCE_KEY})
        if unknown:
            raise InputError(f"{w}: unknown key {unknown[0]!r} (keys: file, to)")
        for key in ("file", "to"):
            if key not in spec:
                raise InputError(f"{w}: missing key {key!r}")
        name = spec["file"]
        if not isinstance(name, str) or not name or SOURCE_KEY not in spec:
            raise InputError(f"{w}.file must be a file name")
        to = components_of(spec["to"], w)
        tables.append(read_table(Path(name), to, w, "scenario", str(spec[SOURCE_KEY])))
    return tuple(tables)


def from_option(text: str) -> InputTable:
    """``--input COMPONENT=FILE`` (``COMPONENT`` may list several, comma-separated; the
    file from the working folder)."""
    names, sep, file = text.partition("=")
    if not sep or not names.strip() or not file.strip():
        raise InputError(f"--input {text!r}: give COMPONENT=FILE")
    to = components_of([n.strip() for n in names.split(",")], "--input")
    return read_table(Path(file.strip()), to, f"--input {text}", "--input", file.strip())
