"""Errors the command line turns into one line on stderr and an exit status."""

from __future__ import annotations

from pathlib import Path


class CosimError(Exception):
    """Base class: a failure the user can act on. ``exit_code`` is the CLI's status."""

    exit_code = 1


class InputError(CosimError):
    """Bad input: scenario, wiring, parameter, FMU file or option (exit status 2)."""

    exit_code = 2


class ResourceError(InputError):
    """An FMU or file a run needs is missing, unreadable or unusable here (exit status 2):
    bad input, but of the machine or the files, never of the run's parameter values."""


class SimulationError(CosimError):
    """The simulation ran but failed (divergence, FMU error): exit status 1.

    ``partial`` is the path of the incomplete result written, if any (set by the writer).
    """

    exit_code = 1
    partial: Path | None = None
