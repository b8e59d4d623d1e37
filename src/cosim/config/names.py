"""Name maps: an FMU whose variables are named otherwise, seen under the scenario's names.

A map is flat: a name the scenario uses for the component = the FMU's variable name
(``x = "eta[1]"``, ``T1 = "cmd[1]"``, ``Tm = "thrusters.Tmax"``); ``name = ""`` says the FMU
has no such variable (one of its own of that name is then hidden). Unmapped names pass
through. Everything the user sees or writes keeps the scenario's names: connections,
``record``, parameters, ``--set``, events, inputs, metrics and the CSV header; only the
value references are the FMU's. Given as a scenario component's ``names = { ... }`` (or a
file name), or on the command line as ``--names NAME=FILE.toml``.
"""

from __future__ import annotations

import copy
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from fmpy.model_description import ModelDescription

from cosim.base import files
from cosim.base.errors import InputError

#: The most entries a map may have (an FMU may declare 100,000 variables).
MAX_ENTRIES = 100_000
#: What a name on either side may be: printable, no spaces at its ends, at most 1000 chars.
_NAME = re.compile(r"\S(?:[^\x00-\x1f\x7f]{0,998}\S)?")
#: What a name the scenario gives may not hold: it becomes a CSV column (the FMU's own
#: name, on the right, may: ``A[1,2]`` stays the FMU's).
_HEADER_BREAKING = re.compile('[,"\x80-\x9f\u2028\u2029]')


def read(path: Path, where: str) -> dict[str, str]:
    """The map in the TOML file ``path`` (read with the text bound)."""
    return parse(files.read_text(Path(path), "text", f"{where}: names file"), f"{where}: {path}")


def parse(text: str, where: str) -> dict[str, str]:
    """The map in TOML ``text``."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{where} is not TOML: {exc}") from None
    except RecursionError:
        raise InputError(f"{where} is not valid TOML: nested too deeply") from None
    return checked(data, where)


def checked(value: Any, where: str) -> dict[str, str]:
    """A map given as a table: every key a name that can head a CSV column, every value a
    name or ""."""
    if not isinstance(value, Mapping):
        raise InputError(
            f'{where} must be a table of name = "FMU variable" (or the name of such a file)'
        )
    if len(value) > MAX_ENTRIES:
        raise InputError(f"{where} has {len(value)} entries, more than {MAX_ENTRIES}")
    out: dict[str, str] = {}
    for key, target in value.items():
        if not isinstance(target, str):
            dotted = (
                ' (a name with a dot is quoted: "a.b" = ...)' if isinstance(target, dict) else ""
            )
            raise InputError(
                f'{where}: {key} must be the FMU\'s variable name as a string (or "": it has '
                f"none), not {type(target).__name__}{dotted}"
            )
        if not _NAME.fullmatch(key) or (target and not _NAME.fullmatch(target)):
            raise InputError(f"{where}: {key!r} = {target!r} is not a variable name")
        if _HEADER_BREAKING.search(key) or key == "time":
            raise InputError(
                f"{where}: {key!r} cannot name a column (no comma, quote or line break; not 'time')"
            )
        out[key] = target
    return out


def renamed(md: ModelDescription, names: Mapping[str, str], label: str) -> ModelDescription:
    """``md`` with its variables under the scenario's names (a copy; ``md`` is unchanged).
    Refused: a target the FMU lacks, one variable mapped twice, and a name the FMU has
    itself while the map gives that name to another variable (two columns of one name)."""
    if not names:
        return md
    by_name = {v.name: v for v in md.modelVariables}
    targets: dict[str, str] = {}
    for ours, theirs in names.items():
        if not theirs:
            continue
        if theirs not in by_name:
            close = [n for n in by_name if n.lower() == theirs.lower()]
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise InputError(
                f"{label}: names map {ours} = {theirs!r}, but the FMU has no variable "
                f"{theirs!r}{hint}"
            )
        if theirs in targets:
            raise InputError(
                f"{label}: names map both {targets[theirs]} and {ours} to {theirs!r}; "
                "a variable has one name"
            )
        targets[theirs] = ours
    seen: dict[str, str] = {}
    variables = []
    for var in md.modelVariables:
        new = targets.get(var.name)
        if new is None and var.name in names:
            if names[var.name]:  # the map gives this name to another of its variables
                raise InputError(
                    f"{label}: names map {var.name} = {names[var.name]!r}, but the FMU "
                    f"has a variable {var.name!r} too: map that one to another name "
                    f"(e.g. {var.name}_fmu = {var.name!r}) or the columns would clash"
                )
            continue  # name = "": hidden, the FMU has no such variable as far as runs know
        new = var.name if new is None else new
        if new in seen:
            raise InputError(
                f"{label}: names map gives {new!r} to {var.name!r}, and the FMU has "
                f"{seen[new]!r} under that name"
            )
        seen[new] = var.name
        if new != var.name:
            var = copy.copy(var)
            var.name = new
        variables.append(var)
    out = copy.copy(md)
    out.modelVariables = variables
    return out


def theirs(names: Mapping[str, str], ours: str) -> str:
    """The FMU's name of the variable the scenario calls ``ours``."""
    return names.get(ours) or ours


def inverse(names: Mapping[str, str]) -> dict[str, str]:
    """The FMU's name -> the scenario's, for the mapped variables."""
    return {fmu: ours for ours, fmu in names.items() if fmu}
