"""The memory budget: what a user's number may make the engine hold in memory.

A run's length, its step and an event's delay decide how much some parts keep in memory:
a run recorded in memory (no file), an event's delay line, the step times of ``timing`` and
``--realtime``. Each asks :func:`require` before it allocates, so that an absurd number is
one line and exit 2, never the machine's memory. The budget is 2 GiB per such part;
``COSIM_MEMORY_GIB`` overrides it (a positive number of GiB).
"""

from __future__ import annotations

from cosim.base import files
from cosim.base.errors import InputError

#: [bytes] the default budget, and the variable that overrides it (GiB)
BUDGET, VARIABLE = 2 * 2**30, "COSIM_MEMORY_GIB"


def budget() -> int:
    """The budget in bytes (:data:`VARIABLE` if set)."""
    return files.size_from_environment(VARIABLE, BUDGET, "GiB")


def require(nbytes: float, what: str, instead: str) -> None:
    """Refuse ``what`` if it needs more than the budget: an :class:`InputError` saying
    how much, the budget, and what to do ``instead``."""
    limit = budget()
    if nbytes > limit:
        raise InputError(
            f"{what} needs {nbytes / 2**30:.3g} GiB of memory, more than the budget of "
            f"{limit / 2**30:g} GiB: {instead} (or raise {VARIABLE})"
        )
