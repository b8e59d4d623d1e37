"""Progress on stderr: one line redrawn in place on a terminal, a line per update otherwise.

A line left open on a terminal is ended before anything else is written there
(:func:`end_line`), so that an error message never runs on from a progress bar.
"""

from __future__ import annotations

import sys

_OPEN = [False]  # a progress line is on the terminal, not yet ended


def show(text: str, last: bool = False) -> None:
    """Show ``text`` as the progress; ``last`` ends the line."""
    if sys.stderr.isatty():
        sys.stderr.write("\r" + text + "\033[K" + ("\n" if last else ""))
        _OPEN[0] = not last
    else:
        sys.stderr.write(text + "\n")
    sys.stderr.flush()


def end_line() -> None:
    """End a progress line left open on the terminal."""
    if _OPEN[0]:
        sys.stderr.write("\n")
        sys.stderr.flush()
        _OPEN[0] = False
