"""The command line's process, guarded against a crash in native code.

A single run executes its FMUs in the command's own process, so an FMU that crashes
(SIGSEGV, an abort in its C code) would end the command with status 139 and no word. The
command therefore runs in a forked child (:func:`run_guarded`); the parent only waits:

* it forwards SIGINT, SIGTERM and SIGHUP to the child, where they stop the run at a step
  boundary as before. The child stays in the parent's process group (the terminal's
  foreground: Ctrl-Z, ``stty tostop`` and job control work as for one process), so a signal
  to the whole group reaches it twice, directly and forwarded: the command line counts the
  same signal within a second once (:func:`cosim.cli._interruptible`);
* when the child dies of a signal it removes what the child left (its temporary output
  files, their locks and its extraction folders: :mod:`cosim.scratch`) and says in one
  line what happened: a crash is exit 1, any other signal (``kill -9``, the OOM killer)
  128 + its number;
* when the parent itself is killed, the child gets SIGKILL (``PR_SET_PDEATHSIG``).

``COSIM_UNGUARDED=1`` runs the command in the process itself.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable
from pathlib import Path

from . import scratch
from .supervisor import CRASHES, die_with_parent, signal_name

FORWARDED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def run_guarded(command: Callable[[], int]) -> int:
    """Run ``command`` in a forked child and return its exit status (in the child: the
    command's own)."""
    if os.environ.get("COSIM_UNGUARDED", "").lower() in ("1", "true", "yes") or not hasattr(
        os, "fork"
    ):
        return command()
    sys.stdout.flush()
    sys.stderr.flush()
    report, notes = os.pipe()  # the child names the temporary files it makes
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, FORWARDED)
    pid = os.fork()
    if pid == 0:
        os.close(report)
        for signum in FORWARDED:
            default = signal.default_int_handler if signum == signal.SIGINT else signal.SIG_DFL
            signal.signal(signum, default)
        die_with_parent()
        os.set_blocking(notes, False)
        scratch.report_temporaries(notes)
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        return command()
    os.close(notes)
    for signum in FORWARDED:
        signal.signal(signum, lambda s, frame: _forward(pid, s))
    signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
    _, status = os.waitpid(pid, 0)  # a forwarded signal interrupts it; it is retried
    with os.fdopen(report, "rb") as pipe:
        made = pipe.read().decode(errors="replace").splitlines()
    if os.WIFEXITED(status):
        return os.WEXITSTATUS(status)
    died = os.WTERMSIG(status)
    _remove_leftovers(made)
    if sys.stderr.isatty():
        sys.stderr.write("\r\033[K")  # the child's progress line
    if died in CRASHES:
        sys.stderr.write(
            f"cosim: error: the command crashed: {signal_name(-died)}, in native code (an "
            "FMU's); the result it was writing is removed\n"
        )
        return 1
    sys.stderr.write(f"cosim: error: killed by {signal_name(-died)}\n")
    return 128 + died


def _forward(pid: int, signum: int) -> None:
    try:
        os.kill(pid, signum)
    except ProcessLookupError:
        pass


def _remove_leftovers(made: list[str]) -> None:
    """Remove the temporary files beside the targets the child wrote, and the extraction
    folders it held (those of other live processes stay: they are locked)."""
    for target in dict.fromkeys(made):
        scratch.remove_stale_temporaries(Path(target))
        scratch.remove_stale_lock(Path(target))
    scratch.remove_abandoned("cosim-")
