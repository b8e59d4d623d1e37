"""Command line of the co-simulation engine (subcommands of plugins join it).

Examples::

    python -m cosim helix                       # = python -m cosim run helix
    python -m cosim run broken-line --controller backstepping --out bl.csv
    python -m cosim run helix --replace plant=my/AUVPlant.fmu --step 0.005
    python -m cosim list

Exit status: 0 success, 1 the simulation failed, 2 bad input, 130 (143) interrupted by
SIGINT (SIGTERM): the run stops at the next step boundary, its rows so far go to the
``.incomplete.csv``; a campaign keeps every finished row. A second signal ends at once.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

from cosim import __version__, api
from cosim.base import plugins, progress
from cosim.base.errors import CosimError, InputError
from cosim.base.stop import StopToken
from cosim.cli import process_guard
from cosim.cli.commands import ENGINE
from cosim.cli.options import one_line
from cosim.config import paths
from cosim.config import scenario as scenarios

#: The engine's own subcommands (plugins add theirs: :func:`commands`).
ENGINE_COMMANDS = tuple(c.name for c in ENGINE)


def commands() -> tuple[str, ...]:
    """Every subcommand: the engine's and the registered plugins'."""
    return (*ENGINE_COMMANDS, *plugins.registry().commands)


#: The README's table of the commands lies between these lines (``build.py --interface``
#: refreshes it from :func:`command_table`; a test keeps it so).
COMMANDS_START = "<!-- commands:start -->"
COMMANDS_END = "<!-- commands:end -->"


def command_table() -> str:
    """A Markdown table of every subcommand (the engine's, then the plugins') with its help
    line, from the same :class:`~cosim.base.plugins.Command` records as the parser."""
    rows = [f"| `{c.name}` | {c.help} |" for c in (*ENGINE, *plugins.registry().commands.values())]
    return "\n".join(
        [COMMANDS_START, "| command | what it does |", "|---|---|", *rows, COMMANDS_END]
    )


def _no_typo(word: str) -> None:
    """A first word that is no scenario but close to a command is a typo of that command
    (``rnu helix``): an :class:`InputError` that says so, rather than running ``rnu``."""
    import difflib

    try:
        scenarios.resolve(word, api.catalog())
        return
    except InputError:
        pass
    close = difflib.get_close_matches(word, commands(), n=1, cutoff=0.6)
    if close:
        raise InputError(
            f"{word!r} is neither a command nor a scenario: did you mean {close[0]!r}?"
        )


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"cosim: error: {message}\n")
        raise SystemExit(2)


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="python -m cosim",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"auv-cosim {__version__}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    registry = plugins.registry()
    for command in (*ENGINE, *registry.commands.values()):
        each = sub.add_parser(command.name, help=command.help, description=command.description)
        command.configure(each)
    for option in registry.options:
        if option.command in sub.choices:
            option.configure(sub.choices[option.command])
    return parser


@contextmanager
def _interruptible() -> Iterator[StopToken]:
    """SIGINT/SIGTERM/SIGHUP only request a stop of the token this yields: the FMUs share
    this interpreter, and an exception raised inside their code would become fmi2Fatal. The
    step loop and the campaign engines stop at the next boundary; a second signal ends now.
    The same signal again within :data:`REPEAT` seconds is the same request delivered
    twice (once to the process group, once forwarded by :mod:`cosim.cli.process_guard`)."""

    token = StopToken()
    first: list[tuple[int, float]] = []

    def handler(signum, frame):
        now = time.monotonic()
        if token:
            if first and first[0][0] == signum and now - first[0][1] < REPEAT:
                return  # a copy of the first
            progress.end_line()  # the second one: the user insists
            if not process_guard.stopping_at_once():  # the guard says it, with the rows kept
                sys.stderr.write("cosim: interrupted again: stopping now\n")
                sys.stderr.flush()
            os._exit(128 + signum)
        first.append((signum, now))
        token.request(signum)

    old = {s: signal.signal(s, handler) for s in process_guard.FORWARDED}
    try:
        yield token
    finally:
        for s, h in old.items():
            signal.signal(s, h)


#: [s] how soon the same signal again counts as a copy of the first (see _interruptible)
REPEAT = 1.0


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    with _interruptible() as stop:
        try:
            code = _main(argv, stop)
        finally:
            from cosim.fmi.pool import release_shared

            release_shared()  # the command's extracted FMUs: nothing stays in TMPDIR
        if stop and code != 2:  # a command without a step loop finished anyway
            return 128 + (stop.signum or 2)
        return code


def _main(argv: list[str] | None, stop: StopToken) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and not argv[0].startswith("-") and argv[0] not in commands():
            _no_typo(argv[0])
            argv.insert(0, "run")
        args = _parser().parse_args(argv)
        args.stop_token = stop  # for the commands: ends their runs at a step boundary
        for option in plugins.registry().options:
            if option.command == args.command:
                option.apply(args)
        engine = next((c.run for c in ENGINE if c.name == args.command), None)
        with paths.fmu_dir_of(getattr(args, "fmu_dir", None)):
            return _dispatch(args, engine)
    except CosimError as exc:
        progress.end_line()
        message = one_line(str(exc))
        if stop:
            sys.stderr.write(f"cosim: {message}\n")
            return 128 + (stop.signum or 2)
        sys.stderr.write(f"cosim: error: {message}\n")
        return exc.exit_code
    except KeyboardInterrupt:
        progress.end_line()
        sys.stderr.write("cosim: interrupted\n")
        return 130


def _dispatch(args: argparse.Namespace, engine) -> int:
    """Run the parsed command: one of the engine's, or one a plugin registered."""
    if engine is not None:
        code = engine(args)
        produced = getattr(args, "produced", None)
        for option in plugins.registry().options:
            if code == 0 and option.command == args.command and option.finish and produced:
                option.finish(args, produced)
        return code
    registered = plugins.registry().commands.get(args.command)
    if registered is not None:
        return registered.run(args)
    _parser().print_help()
    return 2


def exit_with(argv: list[str] | None = None) -> None:
    """Run :func:`main` and end the process with its status, skipping interpreter teardown.

    pythonfmu 0.7 FMUs run in this interpreter; tearing it down after they were freed
    corrupted the heap in about 1 run in 100 (``corrupted double-linked list``, status 134),
    after all results were written. Results are complete and fsync'ed before this point.
    The command runs in a child process (:mod:`cosim.cli.process_guard`): a crash of an FMU's
    native code is one line, not a silent status 139.
    """
    os._exit(process_guard.run_guarded(lambda: _flushed(argv)))


def _flushed(argv: list[str] | None) -> int:
    try:
        code = main(argv)
        sys.stdout.flush()
    except BrokenPipeError:  # the reader went away (``| head``): nothing left to say
        code = 1
    with contextlib.suppress(OSError):
        sys.stderr.flush()
    return code
