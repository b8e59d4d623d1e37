"""The command line: ``python -m cosim`` (:mod:`cosim.cli.commands`), and the guard that ends
a command's worker processes with it (:mod:`cosim.cli.process_guard`)."""

from cosim.cli.commands import (
    event_option,
    exit_with,
    main,
    parameter_options,
    parameter_sets,
    progress_bar,
    scheduled,
    swaps,
)

__all__ = [
    "event_option",
    "exit_with",
    "main",
    "parameter_options",
    "parameter_sets",
    "progress_bar",
    "scheduled",
    "swaps",
]
