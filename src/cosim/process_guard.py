"""The command line's process, guarded against a crash in native code, a process that
ends itself and a run that hangs.

A single run executes its FMUs in the command's own process, so an FMU that crashes
(SIGSEGV, an abort in its C code), calls ``os._exit`` or hangs would end the command with
status 139, end it "successfully" with no result, or never end. The command therefore runs
in a forked child (:func:`run_guarded`); the parent only waits:

* it forwards SIGINT, SIGTERM and SIGHUP to the child, where they stop the run at a step
  boundary as before. The child stays in the parent's process group (the terminal's
  foreground: Ctrl-Z, ``stty tostop`` and job control work as for one process), so a signal
  to the whole group reaches it twice, directly and forwarded: the command line counts the
  same signal within a second once (:func:`cosim.cli._interruptible`);
* the child says when it has finished (:func:`finished`, also before the exit of a second
  interrupt). Every other end is a failure, exit 1 and one line: the child died of a
  signal (a crash, ``kill -9``, the OOM killer), it exited without saying it had finished
  (an FMU's ``os._exit``), or it ran past the deadline it gave (:func:`set_deadline`:
  ``run --run-timeout``) and was killed. The parent then keeps the rows of the CSV the child
  was writing as ``<name>.incomplete.csv`` (with a sidecar saying why) and removes what
  else it left: temporary files, locks, extraction folders (:mod:`cosim.scratch`);
* when the parent itself is killed, the child gets SIGKILL (``PR_SET_PDEATHSIG``).

``COSIM_UNGUARDED=1`` runs the command in the process itself: then nothing can judge a
process that ends itself, and a deadline is refused.
"""

from __future__ import annotations

import os
import select
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from . import results, scratch
from .errors import InputError
from .supervisor import CRASHES, die_with_parent, signal_name

FORWARDED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


_GUARDED: list[bool] = []  # [True] in the guarded child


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
        _GUARDED[:] = [True]
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        try:
            return command()
        finally:
            finished()
    os.close(notes)
    for signum in FORWARDED:
        signal.signal(signum, lambda s, frame: _forward(pid, s))
    signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
    status, lines, timed_out = _wait(pid, report)
    said = [line[2:] for line in lines if line.startswith(scratch.NOTE + " ")]
    if os.WIFEXITED(status) and FINISHED in said and not timed_out:
        return os.WEXITSTATUS(status)
    kept = _clean_up(lines, _why(status, timed_out, said))
    if sys.stderr.isatty():
        sys.stderr.write("\r\033[K")  # the child's progress line
    rows = f"the rows so far are in {kept}" if kept else "nothing of the run is left"
    sys.stderr.write(f"cosim: error: {_why(status, timed_out, said)}; {rows}\n")
    return 1


#: The note of a child that has finished (:func:`finished`), and the prefix of a deadline.
FINISHED, DEADLINE = "finished", "deadline"


def finished() -> None:
    """Tell the guard that the command has finished (its exit status is its own)."""
    scratch.note(FINISHED)


def set_deadline(seconds: float, option: str) -> None:
    """Have the guard kill this command ``seconds`` from now (``option`` names the setting
    in messages); an :class:`InputError` when no guard runs it (``COSIM_UNGUARDED=1``)."""
    if not _GUARDED:
        raise InputError(f"{option} needs the guarded process: unset COSIM_UNGUARDED to use it")
    scratch.note(f"{DEADLINE} {seconds!r} {option}")


def _wait(pid: int, report: int) -> tuple[int, list[str], bool]:
    """Wait for the child while reading its notes; kill it at its deadline. Its status,
    the lines it wrote, and whether it was killed for its deadline."""
    reaped: list[int] = []
    wake_read, wake_write = os.pipe()

    def reap() -> None:
        reaped.append(os.waitpid(pid, 0)[1])  # a forwarded signal interrupts it; retried
        os.write(wake_write, b"x")

    threading.Thread(target=reap, daemon=True).start()
    lines: list[str] = []
    pending, deadline, timed_out = b"", None, False
    os.set_blocking(report, False)
    while not reaped:
        left = None if deadline is None else max(0.0, deadline - time.monotonic())
        ready, _, _ = select.select([report, wake_read], [], [], left)
        if not ready:  # the deadline passed
            timed_out, deadline = True, None
            _forward(pid, signal.SIGKILL)
            continue
        *whole, pending = (pending + _drain(report)).split(b"\n")
        for line in whole:
            lines.append(line.decode(errors="replace"))
            parts = lines[-1].split(" ")
            if parts[:2] == [scratch.NOTE, DEADLINE] and deadline is None and not timed_out:
                deadline = time.monotonic() + float(parts[2])
    lines += [line.decode(errors="replace") for line in (pending + _drain(report)).splitlines()]
    for fd in (report, wake_read, wake_write):
        os.close(fd)
    return reaped[0], lines, timed_out


def _drain(fd: int) -> bytes:
    chunks = []
    while True:
        try:
            chunk = os.read(fd, 65536)
        except BlockingIOError:
            break
        if not chunk:
            break
        chunks.append(chunk)
    return b"".join(chunks)


def _why(status: int, timed_out: bool, said: list[str]) -> str:
    """What ended the child, in words."""
    if timed_out:
        option = next((s.split(" ", 2)[2] for s in said if s.startswith(DEADLINE + " ")), "")
        seconds = next(s.split(" ", 2)[1] for s in said if s.startswith(DEADLINE + " "))
        return f"the run took longer than {option} {float(seconds):g} s: stopped"
    if os.WIFEXITED(status):
        return (
            f"the command ended without finishing (exit status {os.WEXITSTATUS(status)}): "
            "an FMU ended the process"
        )
    died = os.WTERMSIG(status)
    if died in CRASHES:
        return f"the command crashed: {signal_name(-died)}, in native code (an FMU's)"
    return f"the command was killed by {signal_name(-died)}"


def _forward(pid: int, signum: int) -> None:
    try:
        os.kill(pid, signum)
    except ProcessLookupError:
        pass


def _clean_up(lines: list[str], why: str) -> Path | None:
    """Remove what the dead child left (the temporary files and locks beside the targets
    it named, and the extraction folders it held: those of other live processes stay,
    they are locked); its CSV's rows go to ``<name>.incomplete.csv`` first. The kept file,
    if any."""
    kept = None
    for line in dict.fromkeys(lines):
        kind, _, name = line.partition(" ")
        if kind == scratch.SALVAGE:
            kept = results.salvage(Path(name), why) or kept
    for line in dict.fromkeys(lines):
        kind, _, name = line.partition(" ")
        if kind in (scratch.TEMPORARY, scratch.SALVAGE):
            scratch.remove_stale_temporaries(Path(name))
            scratch.remove_stale_lock(Path(name))
    scratch.remove_abandoned("cosim-")
    return kept
