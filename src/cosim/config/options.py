"""How to run a scenario beyond what its file says: the run options, declared once.

The command line builds them once from its arguments (:func:`cosim.cli.options.run_options`),
the Python API from keyword arguments (:func:`merged`), and :func:`cosim.api.prepare` applies
them to a scenario.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from cosim.config.events import Event
from cosim.config.inputs import InputTable
from cosim.config.parameters import ParameterSet


@dataclass(frozen=True)
class RunOptions:
    """What is applied to a scenario before it runs.

    ``controller``: one of its controller tables; ``replace``: a role (or a component's
    name) -> the FMU that plays it instead; ``names``: a role or component -> a names file
    (:mod:`cosim.config.names`) for its FMU; ``step``, ``stop`` [s]; ``algorithm``
    (``gauss-seidel`` or ``jacobi``) over the scenario's coupling; ``parameter_sets``
    (``--parameters`` files, then ``--set``) on top of the scenario's and the controller's
    values, in order; ``events`` (``--event``) and ``inputs`` (``--input`` tables) join the
    scenario's.
    """

    controller: str | None = None
    replace: Mapping[str, str | Path] = field(default_factory=dict)
    names: Mapping[str, str | Path] = field(default_factory=dict)
    step: float | None = None
    stop: float | None = None
    algorithm: str | None = None
    parameter_sets: Sequence[ParameterSet] = ()
    events: Sequence[Event] = ()
    inputs: Sequence[InputTable] = ()


def merged(options: RunOptions | None, keywords: Mapping[str, Any]) -> RunOptions:
    """``options`` (default: none) with the API's keyword arguments over them; a keyword
    that is no run option is a TypeError naming it."""
    base = options if options is not None else RunOptions()
    return replace(base, **keywords) if keywords else base
