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
  same signal within a second once (:func:`cosim.cli.program._interruptible`);
* the child says when it has finished (:func:`finished`), or that it stops at once on a
  second interrupt (:func:`stopping_at_once`: its rows are kept, its status is its own).
  Every other end is a failure, exit 1 and one line: the child died of a
  signal (a crash, ``kill -9``, the OOM killer), it exited without saying it had finished
  (an FMU's ``os._exit``), or it ran past the deadline it gave (:func:`set_deadline`:
  ``run --run-timeout``) and was killed. The parent then keeps the rows of the CSV the child
  was writing as ``<name>.incomplete.csv`` (with a sidecar saying why) and removes what
  else it left: temporary files, locks, extraction folders (:mod:`cosim.base.scratch`);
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

from cosim.base import scratch
from cosim.base.errors import InputError
from cosim.campaigns.supervisor import CRASHES, die_with_parent, signal_name
from cosim.run import results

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
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)  # an inherited SIG_IGN would reap it for us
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
    said = _said(lines)
    if os.WIFEXITED(status) and FINISHED in said and not timed_out:
        _clean_up(lines, None)  # nothing, if the command cleaned up after itself
        return os.WEXITSTATUS(status)
    if os.WIFEXITED(status) and AT_ONCE in said and not timed_out:
        kept = _clean_up(lines, "interrupted again: stopped at once")
        rows = f"the rows so far are in {kept}" if kept else "nothing of the run is left"
        sys.stderr.write(f"cosim: interrupted again: stopped at once; {rows}\n")
        return os.WEXITSTATUS(status)
    kept = _clean_up(lines, _why(status, timed_out, said))
    if sys.stderr.isatty():
        sys.stderr.write("\r\033[K")  # the child's progress line
    rows = f"the rows so far are in {kept}" if kept else "nothing of the run is left"
    sys.stderr.write(f"cosim: error: {_why(status, timed_out, said)}; {rows}\n")
    return 1


#: The notes of a child that has finished (:func:`finished`), that stops at once on a
#: second interrupt (:func:`stopping_at_once`), and the prefix of a deadline.
FINISHED, AT_ONCE, DEADLINE = "finished", "at-once", "deadline"


def finished() -> None:
    """Tell the guard that the command has finished (its exit status is its own)."""
    scratch.note(FINISHED)


def stopping_at_once() -> bool:
    """Tell the guard that the command ends now, on a second interrupt: it keeps the rows
    and says so (exit status the child's). False without a guard: say it yourself."""
    if not _GUARDED:
        return False
    scratch.note(AT_ONCE)
    return True


def set_deadline(seconds: float, option: str) -> None:
    """Have the guard kill this command ``seconds`` from now (``option`` names the setting
    in messages); an :class:`InputError` when no guard runs it (``COSIM_UNGUARDED=1``)."""
    if not _GUARDED:
        raise InputError(f"{option} needs the guarded process: unset COSIM_UNGUARDED to use it")
    scratch.note(f"{DEADLINE} {seconds!r} {option}")


def _wait(pid: int, report: int) -> tuple[int, list[str], bool]:
    """Wait for the child while reading its notes; kill it at its deadline (none once it
    has said it finished). Its status, the lines it wrote, and whether it was killed for
    its deadline."""
    reaped: list[int] = []
    wake_read, wake_write = os.pipe()

    def reap() -> None:
        status = 1 << 8  # as exit 1 if it cannot be waited for
        try:
            status = os.waitpid(pid, 0)[1]  # a forwarded signal interrupts it; retried
        except ChildProcessError:
            pass
        finally:
            reaped.append(status)
            os.write(wake_write, b"x")

    reaper = threading.Thread(target=reap, daemon=True)
    reaper.start()
    lines: list[str] = []
    pending, deadline, timed_out, done = b"", None, False, False
    watched = [report, wake_read]
    os.set_blocking(report, False)
    while not done:
        left = None if deadline is None else max(0.0, deadline - time.monotonic())
        ready, _, _ = select.select(watched, [], [], _capped(left))
        if not ready and left is not None and left <= SLICE:  # the deadline passed
            timed_out, deadline = True, None
            _forward(pid, signal.SIGKILL)
            continue
        if report in ready:
            data, ended = _drain(report)
            if ended:  # the child (and whoever shares the pipe) closed it
                watched.remove(report)
            *whole, pending = (pending + data).split(b"\n")
            for line in (raw.decode(errors="replace") for raw in whole):
                lines.append(line)
                parts = line.split(" ")
                if parts[:2] in ([scratch.NOTE, FINISHED], [scratch.NOTE, AT_ONCE]):
                    deadline = None  # its end is its own now
                elif parts[:2] == [scratch.NOTE, DEADLINE] and FINISHED not in _said(lines):
                    if deadline is None and not timed_out:
                        deadline = time.monotonic() + float(parts[2])
        done = wake_read in ready
    reaper.join()
    data, _ = _drain(report) if report in watched else (b"", True)
    lines += [raw.decode(errors="replace") for raw in (pending + data).splitlines()]
    for fd in (report, wake_read, wake_write):
        os.close(fd)
    return reaped[0], lines, timed_out


def _said(lines: list[str]) -> list[str]:
    """The notes among the child's lines."""
    return [line[2:] for line in lines if line.startswith(scratch.NOTE + " ")]


#: [s] the longest single wait for the child (a far deadline is waited for in slices)
SLICE = 3600.0


def _capped(left: float | None) -> float | None:
    return None if left is None else min(left, SLICE)


def _drain(fd: int) -> tuple[bytes, bool]:
    """What can be read from ``fd`` now, and whether it is at its end."""
    chunks: list[bytes] = []
    while True:
        try:
            chunk = os.read(fd, 65536)
        except BlockingIOError:
            return b"".join(chunks), False
        if not chunk:
            return b"".join(chunks), True
        chunks.append(chunk)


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


def _clean_up(lines: list[str], why: str | None) -> Path | None:
    """Remove what the ended child left (the temporary files and locks beside the targets
    it named, and the extraction folders it held: those of other live processes stay,
    they are locked); if it failed (``why``), its CSV's rows go to ``<name>.incomplete.csv``
    first. The kept file, if any."""
    kept = None
    for line in dict.fromkeys(lines):
        kind, _, name = line.partition(" ")
        if kind == scratch.SALVAGE and why is not None:
            kept = results.salvage(Path(name), why) or kept
    for line in dict.fromkeys(lines):
        kind, _, name = line.partition(" ")
        if kind in (scratch.TEMPORARY, scratch.SALVAGE):
            scratch.remove_stale_temporaries(Path(name))
            scratch.remove_stale_lock(Path(name))
    scratch.remove_abandoned("cosim-")
    return kept
