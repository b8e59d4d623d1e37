"""The command line, ``python -m cosim``: the engine's commands, each declared once
(:mod:`cosim.cli.commands`), the options they share (:mod:`cosim.cli.options`), the parser,
signals and exit (:mod:`cosim.cli.program`), and the guard that ends a command's worker
processes with it (:mod:`cosim.cli.process_guard`)."""

from cosim.cli.options import (
    event_option,
    parameter_options,
    parameter_sets,
    progress_bar,
    run_options,
    scheduled,
    swaps,
)
from cosim.cli.program import exit_with, main

__all__ = [
    "event_option",
    "exit_with",
    "main",
    "parameter_options",
    "parameter_sets",
    "progress_bar",
    "run_options",
    "scheduled",
    "swaps",
]
