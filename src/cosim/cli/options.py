"""Options several commands share (engine, parameters, events, inputs, swaps), what they
read back from the parsed arguments, and the progress bar."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosim.base import progress
from cosim.base.errors import InputError
from cosim.campaigns.options import EngineOptions
from cosim.config import scenario as scenarios
from cosim.config.options import RunOptions


def engine_arguments(parser: argparse.ArgumentParser) -> None:
    """``--workers``, ``--dask`` | ``--scheduler`` and ``--quiet`` (:func:`engine_of`)."""
    parser.add_argument("--workers", type=int, default=1, help="local processes (default 1)")
    engine = parser.add_mutually_exclusive_group()
    engine.add_argument(
        "--dask", choices=("local",), help="run on a Dask LocalCluster of --workers processes"
    )
    engine.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the Dask cluster at ADDRESS (tcp://host:port)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress")


def parameter_options(parser: argparse.ArgumentParser) -> None:
    """The options that say what a scenario runs with: FMU folder, parameter sets, --set."""
    parser.add_argument(
        "--fmu-dir",
        type=Path,
        metavar="DIR",
        help="take the FMUs a scenario names (e.g. AUVPlant) from DIR, not the build folder "
        "(e.g. build/fmus3, the FMI 3.0 builds); as COSIM_FMU_DIR",
    )
    parser.add_argument(
        "--parameters",
        type=Path,
        action="append",
        default=[],
        metavar="FILE.ssv",
        help="SSP parameter set (component.parameter "
        "names) on top of the scenario's values; repeatable, later wins",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        dest="assignments",
        metavar="COMPONENT.PARAMETER=VALUE",
        help='set one parameter (TOML value: 0.5, true, "text"); '
        "repeatable, wins over --parameters",
    )


def algorithm_option(parser: argparse.ArgumentParser) -> None:
    """``--algorithm gauss-seidel|jacobi`` on ``parser``: the coupling, over the scenario's."""
    parser.add_argument(
        "--algorithm",
        choices=scenarios.ALGORITHMS,
        help="co-simulation coupling (default: the scenario's algorithm): Gauss-Seidel "
        "steps the components in order, each fed the newest outputs; Jacobi feeds every "
        "component the outputs at the start of the step",
    )


def event_option(parser: argparse.ArgumentParser) -> None:
    """``--event 'at=20,target=plant.X_ext,set=30'`` (repeatable) on ``parser``."""
    parser.add_argument(
        "--event",
        action="append",
        default=[],
        dest="events",
        metavar="'at=T,target=TARGET,ACTION=V'",
        help="schedule an event on top of the scenario's (fields as in [[events]]: at, "
        "until, target 'comp.var' or 'src.out -> dst.in', one action; noise.sd=, "
        "noise.seed=); repeatable",
    )


def scheduled(args: argparse.Namespace) -> list:
    """The ``--event`` arguments as events."""
    from cosim.config.events import from_assignment

    return [from_assignment(text, i + 1) for i, text in enumerate(getattr(args, "events", []))]


def parameter_sets(args: argparse.Namespace) -> list:
    """The ``--parameters`` files, then the ``--set`` assignments, as parameter sets."""
    from cosim.config.parameters import from_assignments, read_ssv

    sets = [read_ssv(path) for path in getattr(args, "parameters", [])]
    if getattr(args, "assignments", None):
        sets.append(from_assignments(args.assignments))
    return sets


def input_option(parser: argparse.ArgumentParser) -> None:
    """``--input COMPONENT=FILE`` (repeatable) on ``parser``."""
    parser.add_argument(
        "--input",
        action="append",
        default=[],
        dest="inputs",
        metavar="COMPONENT=FILE",
        help="drive inputs of COMPONENT (or of several, comma-separated) from a CSV of "
        "time and input columns, as FMPy's Input does (continuous Reals linear, the rest "
        "held); the file from the working folder; repeatable",
    )


def input_tables(args: argparse.Namespace) -> list:
    """The ``--input`` arguments as input tables."""
    from cosim.config.inputs import from_option

    return [from_option(text) for text in getattr(args, "inputs", [])]


def replace_option(parser: argparse.ArgumentParser) -> None:
    """``--replace NAME=FMU`` and ``--names NAME=FILE`` (repeatable) on ``parser``."""
    parser.add_argument(
        "--replace",
        action="append",
        default=[],
        metavar="NAME=FMU",
        help="swap FMU in for the component NAME, or for the components "
        "playing the role NAME; repeatable",
    )
    parser.add_argument(
        "--names",
        action="append",
        default=[],
        metavar="NAME=FILE",
        help="see the FMU of the component (or role) NAME through the names map FILE "
        '(TOML: scenario name = "FMU variable"); repeatable',
    )


def swaps(args: argparse.Namespace) -> dict[str, dict[str, Path]]:
    """The ``--replace NAME=FMU`` and ``--names NAME=FILE`` arguments, as the options
    ``replace`` and ``names`` ({name: path})."""
    return {
        "replace": _pairs(getattr(args, "replace", []), "--replace", "FMU"),
        "names": _pairs(getattr(args, "names", []), "--names", "FILE"),
    }


def _pairs(items: list[str], option: str, what: str) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name.strip() or not path.strip():
            raise InputError(f"{option} {item!r}: give NAME={what}")
        if name.strip() in out:
            raise InputError(
                f"{option} {name.strip()} is given twice (options of plugins may give "
                f"it too): give one {what} per name"
            )
        out[name.strip()] = Path(path.strip())
    return out


def progress_bar(label: str):
    """A progress bar on stderr (when it is a terminal) labelled ``label``, or None."""
    if not sys.stderr.isatty():
        return None

    def show(done: int, total: int) -> None:
        width = 30
        filled = width * done // total
        progress.show(
            f"{label} [{'#' * filled}{' ' * (width - filled)}] {100 * done // total:3d}%",
            last=done == total,
        )

    return show


def one_line(message: str) -> str:
    """A message as one line: its line breaks written as ``\\n``."""
    return message.replace("\r", "\\r").replace("\n", "\\n")


def run_options(args: argparse.Namespace) -> RunOptions:
    """The run options of a command's parsed arguments, built once (those its parser has
    not are left at their defaults; files and assignments read and checked here)."""
    swapped = swaps(args)
    return RunOptions(
        controller=getattr(args, "controller", None),
        replace=swapped["replace"],
        names=swapped["names"],
        step=getattr(args, "step", None),
        stop=getattr(args, "stop", None),
        algorithm=getattr(args, "algorithm", None),
        parameter_sets=tuple(parameter_sets(args)),
        events=tuple(scheduled(args)),
        inputs=tuple(input_tables(args)),
    )


def engine_of(args: argparse.Namespace) -> EngineOptions:
    """The engine options of ``sweep`` and ``tune``, built once from their arguments."""
    from cosim.campaigns.campaign import run_timeout  # (numpy: not before a command needs it)

    if args.workers < 1:
        raise InputError("--workers must be at least 1")
    timeout = None
    if args.run_timeout is not None:
        timeout = run_timeout(args.run_timeout, "--run-timeout")
    return EngineOptions(args.workers, args.dask, args.scheduler, timeout, args.quiet)
