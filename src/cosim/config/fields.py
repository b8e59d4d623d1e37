"""The field validators every loader uses (scenarios, SSP, events, inputs, campaigns, tunes).

Each takes the value read and ``where`` (the file and key, for the message) and returns the
value checked and typed, or raises an :class:`~cosim.base.errors.InputError` that names the
key: one line, the user's to fix. A boolean is never a number (TOML's ``true`` is not 1).
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any

from cosim.base import files
from cosim.base.errors import InputError


def short_repr(value: Any) -> str:
    """``repr(value)``, cut to 40 characters (a message never quotes a whole file)."""
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:37]}..."


def is_number(value: Any) -> bool:
    """Whether ``value`` is an int or a float, and not a boolean."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def finite(value: Any, where: str) -> float:
    """A finite number (not a boolean) as float."""
    if not is_number(value):
        raise InputError(f"{where} must be a number, not {short_repr(value)}")
    try:
        number = float(value)
    except OverflowError:
        raise InputError(f"{where} is too large: {short_repr(value)}") from None
    if not math.isfinite(number):
        raise InputError(f"{where} must be finite, not {short_repr(value)}")
    return number


def positive(value: Any, where: str) -> float:
    """A finite number > 0, as float."""
    number = finite(value, where)
    if number <= 0.0:
        raise InputError(f"{where} must be positive, not {value!r}")
    return number


def whole(value: Any, where: str, low: int, high: int | None = None) -> int:
    """A whole number from ``low`` to ``high`` (None: no bound), an int and not a boolean."""
    if (
        not isinstance(value, int)
        or isinstance(value, bool)
        or value < low
        or (high is not None and value > high)
    ):
        span = f">= {low}" if high is None else f"from {low} to {high}"
        raise InputError(f"{where} must be a whole number {span}")
    return value


def choice(value: Any, where: str, allowed: Collection[str]) -> str:
    """One of ``allowed``."""
    if value not in allowed:
        raise InputError(f"{where} must be one of {', '.join(allowed)}")
    return value


_CONTROL = re.compile("[\x00-\x1f\x7f]")  # not in a name: newlines and tabs neither
_ILLEGAL = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f\ufffe\uffff]")


def valid_text(value: str, where: str) -> str:
    """A string that XML (SSV, SSD) and FMI can carry: UTF-8, no control characters."""
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        raise InputError(f"{where}: {short_repr(value)} is not valid UTF-8 text") from None
    if _ILLEGAL.search(value):
        raise InputError(f"{where}: {short_repr(value)} holds a control character")
    return value


def has_control(value: str) -> bool:
    """Whether ``value`` holds a control character (newlines and tabs too): no name does."""
    return _CONTROL.search(value) is not None


def printable(value: str) -> str:
    """``value`` with what XML cannot carry replaced by ``?`` (for descriptions)."""
    return _ILLEGAL.sub("?", value.encode("utf-8", "replace").decode("utf-8"))


def text(value: Any, where: str) -> str:
    """Any string XML can carry (empty too)."""
    if not isinstance(value, str):
        raise InputError(f"{where} must be a string, not {value!r}")
    return valid_text(value, where)


def string(value: Any, where: str) -> str:
    """A non-empty string XML can carry."""
    if not isinstance(value, str) or not value:
        raise InputError(f"{where} must be a non-empty string, not {value!r}")
    return valid_text(value, where)


def strings(value: Any, where: str) -> tuple[str, ...]:
    """A non-empty list of non-empty strings."""
    if not isinstance(value, list) or not value:
        raise InputError(f"{where} must be a non-empty list of strings")
    return tuple(string(v, f"{where}[{i}]") for i, v in enumerate(value))


def distinct_names(value: object) -> bool:
    """Whether ``value`` is a non-empty list of distinct, non-empty strings."""
    return (
        isinstance(value, list)
        and bool(value)
        and all(isinstance(v, str) and v for v in value)
        and len(set(value)) == len(value)
    )


def names(value: Any, where: str) -> tuple[str, ...]:
    """A non-empty list of distinct, non-empty names."""
    if not distinct_names(value):
        raise InputError(f"{where} must be a non-empty list of distinct names")
    return tuple(value)


def table(value: Any, where: str, allowed: Collection[str] | None = None) -> dict[str, Any]:
    """A table (TOML's dict), whose keys are among ``allowed`` if given."""
    if not isinstance(value, dict):
        raise InputError(f"{where} must be a table, not {value!r}")
    if allowed is not None:
        unknown = sorted(set(value) - set(allowed))
        if unknown:
            raise InputError(f"{where}: unknown key {unknown[0]!r}")
    return value


def required(data: Mapping[str, Any], keys: Collection[str], where: str) -> None:
    """Every one of ``keys`` is in ``data`` (the first missing one is named)."""
    for key in keys:
        if key not in data:
            raise InputError(f"{where}: missing key {key!r}")


_PLAIN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]{0,99}")
_COMPONENT = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_+-]{0,99}")


def named(value: Any, where: str, pattern: re.Pattern, what: str) -> str:
    """A string that ``pattern`` matches whole; else an error saying it must be ``what``
    (its value cut short)."""
    checked = string(value, where)
    if not pattern.fullmatch(checked):
        raise InputError(f"{where} {short_repr(checked)} must be {what}, at most 100 characters)")
    return checked


def plain_name(value: Any, where: str) -> str:
    """A name that is also a plain file name (results are named after scenarios and
    controllers): letters, digits and ``. _ + -``, not starting with a dot or a dash."""
    return named(value, where, _PLAIN, "a plain name (letters, digits, . _ + -; no path")


def component_name(value: Any, where: str) -> str:
    """A component's name: a plain file name without a dot (its parameters are named
    ``component.parameter``; an SSP archive keeps ``<component>.ssv``), at most 100
    characters."""
    return named(
        value, where, _COMPONENT, "a component name (letters, digits, _ + -; no dot, no path"
    )


def read_toml(path: Path, what: str, keys: Collection[str]) -> dict[str, Any]:
    """The table of the TOML data file ``path`` (a ``what``, read with a size bound), whose
    top-level keys must be among ``keys``."""
    data = parse_toml(files.read_text(path, "text", what), path)
    table(data, str(path), keys)
    return data


def parse_toml(source: str, path: Path) -> dict[str, Any]:
    """The TOML document ``source`` (of the file ``path``)."""
    try:
        return tomllib.loads(source)
    except (tomllib.TOMLDecodeError, ValueError) as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise InputError(f"{path}: not valid TOML: nested too deeply") from None


def distribution(
    key: str, spec: Any, where: str, grammar: str, others: Collection[str], what: str
) -> tuple[str, Any]:
    """The ``(kind, args)`` of an entry ``key = { kind = args }`` of a campaign's ``vary``
    or a tune's ``search`` (``where`` names it; ``grammar`` lists its kinds for the message).
    ``same_as`` must name another of ``others`` (the ``what`` parameters); the caller checks
    the other kinds' arguments."""
    if not isinstance(spec, dict) or len(spec) != 1:
        raise InputError(f"{where} must be one of {{ {grammar} | same_as = ... }}")
    kind, args = next(iter(spec.items()))
    if kind == "same_as" and (not isinstance(args, str) or args not in others or args == key):
        raise InputError(f"{where}: same_as must name another {what} parameter")
    return kind, args
