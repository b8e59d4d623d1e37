"""A request to stop a run at the next step boundary, passed in by whoever may ask for it.

The command line makes one per command and its SIGINT/SIGTERM handler calls
:meth:`StopToken.request`: the FMUs share this interpreter, and an exception raised inside
their code would become ``fmi2Fatal``, so a handler only records. The step loop and the
campaign engines look at the token at each boundary.
"""

from __future__ import annotations


class StopToken:
    """Set by :meth:`request` (a signal number, or 0 from code); true once set."""

    def __init__(self) -> None:
        self._signals: list[int] = []

    def request(self, signum: int = 0) -> None:
        """Ask the run to stop (safe in a signal handler: it only appends)."""
        self._signals.append(signum)

    @property
    def signum(self) -> int | None:
        """The first request's signal number, or None if nobody asked."""
        return self._signals[0] if self._signals else None

    def __bool__(self) -> bool:
        return bool(self._signals)
