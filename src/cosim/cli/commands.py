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
import json
import os
import signal
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from cosim import __version__, api
from cosim.base import plugins, progress
from cosim.base.errors import CosimError, InputError
from cosim.base.stop import StopToken
from cosim.cli import process_guard
from cosim.config import paths
from cosim.config import scenario as scenarios

#: The engine's own subcommands (plugins add theirs: :func:`commands`).
ENGINE_COMMANDS = plugins.ENGINE_COMMANDS


def commands() -> tuple[str, ...]:
    """Every subcommand: the engine's and the registered plugins'."""
    return (*ENGINE_COMMANDS, *plugins.registry().commands)


def _no_typo(word: str) -> None:
    """A first word that is no scenario but close to a command is a typo of that command
    (``rnu helix``): an :class:`InputError` that says so, rather than running ``rnu``."""
    import difflib

    try:
        scenarios.resolve(word)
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


def _engine_options(parser: argparse.ArgumentParser) -> None:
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

    return [from_assignment(text, i + 1) for i, text in enumerate(args.events)]


def parameter_sets(args: argparse.Namespace) -> list:
    """The ``--parameters`` files, then the ``--set`` assignments, as parameter sets."""
    from cosim.config.parameters import from_assignments, read_ssv

    sets = [read_ssv(path) for path in args.parameters]
    if args.assignments:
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


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="python -m cosim",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"auv-cosim {__version__}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    run = sub.add_parser(
        "run",
        help="run a scenario and write a CSV",
        description="Run a scenario (a name in the scenario folders, or a .toml or .ssp path).",
    )
    run.add_argument("scenario", help="scenario name or path")
    run.add_argument("--controller", help="a controller table of the scenario")
    replace_option(run)
    run.add_argument(
        "--out",
        help="CSV to write, or a folder to write it into (an existing one, or ending in /); "
        "default results/<scenario>-<controller>.csv",
    )
    run.add_argument("--step", type=float, help="communication step size [s]")
    run.add_argument(
        "--max-output",
        type=float,
        metavar="GIB",
        default=10.0,
        help="refuse a run whose CSV would exceed GIB GiB (default 10)",
    )
    run.add_argument("--stop", type=float, help="stop time [s]")
    run.add_argument(
        "--run-timeout",
        type=float,
        metavar="S",
        help="end the run as a failure (exit 1) if it takes longer than S seconds of wall "
        "time (an FMU that hangs); the rows so far go to the .incomplete.csv",
    )
    run.add_argument(
        "--realtime",
        type=float,
        metavar="FACTOR",
        help="pace the communication points to the wall clock, FACTOR times real time "
        "(1: real time); the sidecar and one line report misses, lateness, step times",
    )
    run.add_argument(
        "--stream",
        metavar="udp://HOST:PORT",
        help="send each communication point as a UDP datagram of flat JSON (PlotJuggler)",
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument(
        "--format",
        choices=("csv", "parquet"),
        help="result file format (default: the --out suffix's, else csv); Parquet "
        "(pyarrow, zstd) is smaller and faster to read; the sidecar is the same",
    )
    algorithm_option(run)
    parameter_options(run)
    event_option(run)
    input_option(run)
    lst = sub.add_parser("list", help="list the scenarios of the scenario folders")
    lst.add_argument(
        "--controllers",
        action="store_true",
        help="each scenario's controllers instead of its description (* the default)",
    )
    tim = sub.add_parser(
        "timing",
        help="each FMU's step time against h, and a chain's (unpaced)",
        description="Run SCENARIO unpaced, time every doStep and print each FMU's "
        "step-time distribution (p50, p99, p99.9, max) against the step size h, and that "
        "of a chain of components (default: all but the one playing the role plant).",
    )
    tim.add_argument("scenario", help="scenario name or path")
    tim.add_argument("--runs", type=int, default=3, help="runs to time (default 3)")
    tim.add_argument("--components", help="the chain: component names, comma-separated")
    tim.add_argument("--controller", help="a controller table of the scenario")
    tim.add_argument("--stop", type=float, help="stop time [s]")
    tim.add_argument("--out", type=Path, help="also write the figures as JSON to this file")
    algorithm_option(tim)
    parameter_options(tim)
    cvg = sub.add_parser(
        "converge",
        help="is the step small enough? runs at h, h/2, h/4 and with the other coupling",
        description="Run SCENARIO at its step h, h/2 and h/4, and at h with the other "
        "coupling; print per recorded signal the differences, the observed order and the "
        "Richardson estimate of the error at h, as a table; write converge.json and "
        "converge.png into --out. Exit 1 if a signal's estimate is above --tol.",
    )
    cvg.add_argument("scenario", help="scenario name or path")
    cvg.add_argument("--controller", help="a controller table of the scenario")
    cvg.add_argument(
        "--tol", type=float, help="the largest error at h allowed, in each signal's own unit"
    )
    cvg.add_argument("--signals", help="judge only these signals (comma-separated names)")
    cvg.add_argument("--step", type=float, help="h [s] (default: the scenario's)")
    cvg.add_argument("--stop", type=float, help="stop time [s]")
    cvg.add_argument(
        "--out",
        type=Path,
        help="folder for converge.json and converge.png (default results/<scenario>-converge)",
    )
    cvg.add_argument("--quiet", action="store_true", help="no progress")
    algorithm_option(cvg)
    replace_option(cvg)
    parameter_options(cvg)
    chk = sub.add_parser(
        "check",
        help="does an FMU honour a role's interface contract?",
        description="Name every missing or mistyped variable of FMU for "
        "ROLE; exit 0 if it honours the contract, 1 if not.",
    )
    chk.add_argument("fmu", type=Path, help="FMU file")
    chk.add_argument("--role", required=True, help="a role of the contract file")
    chk.add_argument(
        "--names",
        type=Path,
        metavar="FILE",
        help='see the FMU through this names map (scenario name = "FMU variable")',
    )
    chk.add_argument(
        "--contract",
        type=Path,
        help="contract file (default: contracts.json in the FMU folder, written by build.py)",
    )
    for name, what in (
        ("export-ssp", "an SSP 1.0 archive (FILE.ssp)"),
        ("export-osp", "a folder with the FMUs and OspSystemStructure.xml"),
    ):
        exp = sub.add_parser(
            name,
            help=f"write the scenario as {what}",
            description=f"Write SCENARIO, with its FMUs, as {what}.",
        )
        exp.add_argument("scenario", help="scenario name or path")
        exp.add_argument("--out", type=Path, required=True, help="file or folder to write")
        exp.add_argument("--controller", help="controller variant (default: the scenario's)")
        replace_option(exp)
        if name == "export-ssp":  # the archive keeps it; an OSP structure has no place for it
            algorithm_option(exp)
        parameter_options(exp)
        event_option(exp)
    swp = sub.add_parser(
        "sweep",
        help="run a validation campaign (resumable)",
        description="Run every run of CAMPAIGN.toml into DIR (runs.jsonl as they finish; "
        "table.csv, summary.json, metrics.png at the end). Re-running into the same DIR "
        "skips the runs already finished.",
    )
    swp.add_argument("campaign", type=Path, help="campaign file")
    swp.add_argument("--out", type=Path, required=True, help="result folder")
    swp.add_argument("--runs", type=int, help="override the campaign's runs per grid point")
    swp.add_argument(
        "--max-runs",
        type=int,
        default=100_000,
        help="refuse a campaign of more runs than this (default 100000)",
    )
    swp.add_argument(
        "--run-timeout",
        type=float,
        metavar="S",
        help="end a run that takes longer than S seconds as an error row (the campaign's "
        "run_timeout otherwise)",
    )
    swp.add_argument(
        "--rerun-changed",
        action="store_true",
        help="rerun the finished runs of DIR that were made with other inputs "
        "(scenario content, FMUs, engine version) instead of refusing them",
    )
    swp.add_argument(
        "--format",
        choices=("csv", "parquet"),
        default="csv",
        help="the table's format: table.csv (default) or table.parquet (pyarrow)",
    )
    _engine_options(swp)
    parameter_options(swp)
    tun = sub.add_parser(
        "tune",
        help="constrained optimization of FMU parameters (resumable)",
        description="Search the parameters of SPEC.toml on the co-simulation (Optuna TPE, "
        "constrained) into DIR: tune.db as trials finish; trials.csv, best.ssv, "
        "summary.json and tune.png at the end. Re-running into the same DIR resumes. Exit 1 "
        "if no trial meets every constraint.",
    )
    tun.add_argument("spec", type=Path, help="tune spec (TOML)")
    tun.add_argument("--out", type=Path, required=True, help="result folder")
    tun.add_argument("--trials", type=int, help="trials in all (default: the spec's)")
    tun.add_argument("--seed", type=int, help="sampler seed (default: the spec's)")
    tun.add_argument(
        "--run-timeout",
        type=float,
        metavar="S",
        help="end a run that takes longer than S seconds as an error (the spec's run_timeout "
        "otherwise)",
    )
    _engine_options(tun)
    parameter_options(tun)
    registry = plugins.registry()
    for command in registry.commands.values():
        extra = sub.add_parser(command.name, help=command.help, description=command.description)
        command.configure(extra)
    for option in registry.options:
        if option.command in sub.choices:
            option.configure(sub.choices[option.command])
    return parser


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


def _run(args: argparse.Namespace) -> int:
    from cosim.run.pacing import Pacing, summary
    from cosim.run.stream import UdpStream

    label = Path(str(args.scenario)).stem
    if args.run_timeout is not None:
        seconds = scenarios.positive(args.run_timeout, "--run-timeout")
        process_guard.set_deadline(seconds, "--run-timeout")
    watching: list = []
    pacing = Pacing(args.realtime, args.stop_token) if args.realtime is not None else None
    if pacing is not None:
        watching.append(pacing)
    if args.stream is not None:
        watching.append(UdpStream(args.stream))
    path, warnings = api.run_to_csv(
        args.scenario,
        args.out,
        controller=args.controller,
        **swaps(args),
        step=args.step,
        stop=args.stop,
        algorithm=args.algorithm,
        result_format=args.format,
        progress=None if args.quiet else progress_bar(label),
        parameter_sets=parameter_sets(args),
        events=scheduled(args),
        inputs=input_tables(args),
        stop_token=args.stop_token,
        max_output=scenarios.positive(args.max_output, "--max-output") * 2**30,
        observers=watching,
    )
    for line in warnings:
        sys.stderr.write(line + "\n")
    if pacing is not None:
        sys.stderr.write(summary(pacing.figures) + "\n")
    args.produced = path
    print(path)
    return 0


def _export(args: argparse.Namespace) -> int:
    from cosim.interop import export as exports

    export = exports.export_ssp if args.command == "export-ssp" else exports.export_osp
    warnings: list[str] = []
    path = export(
        args.scenario,
        args.out,
        warnings,
        controller=args.controller,
        **swaps(args),
        algorithm=getattr(args, "algorithm", None),  # export-ssp only
        parameter_sets=parameter_sets(args),
        events=scheduled(args),
    )
    for line in warnings:
        sys.stderr.write(line + "\n")
    args.produced = path
    print(path)
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from cosim.campaigns import campaign, sweep

    plan = campaign.load(args.campaign)
    if args.runs is not None:
        if args.runs < 1:
            raise InputError("--runs must be at least 1")
        plan = replace(plan, runs=args.runs)
    if args.workers < 1:
        raise InputError("--workers must be at least 1")
    if args.run_timeout is not None:
        plan = replace(plan, run_timeout=campaign.run_timeout(args.run_timeout, "--run-timeout"))
    table = sweep.run(
        plan,
        args.out,
        workers=args.workers,
        quiet=args.quiet,
        dask=args.dask,
        scheduler=args.scheduler,
        parameter_sets=parameter_sets(args),
        stop_token=args.stop_token,
        rerun_changed=args.rerun_changed,
        max_runs=args.max_runs,
        table_format=args.format,
    )
    info = sweep.summary(table)
    print(
        f"{info['passed']}/{info['runs']} runs passed ({info['pass_rate']:.1%}), "
        f"{info['failed_with_error']} with an error"
    )
    args.produced = args.out / f"table.{args.format}"
    print(args.produced)
    kinds: Any = table["error_kind"] if "error_kind" in table else []
    unrun = int(sum(kind == "environment" for kind in kinds))
    if unrun:  # results are written; those runs say nothing of their inputs yet
        sys.stderr.write(
            f"cosim: error: {unrun} runs could not run here (see error in "
            f"{args.produced}): run it again into {args.out} to retry them\n"
        )
        return 1
    return 0


def _tune(args: argparse.Namespace) -> int:
    from cosim.campaigns import tune, tune_spec

    if args.workers < 1:
        raise InputError("--workers must be at least 1")
    # the spec's loader checks --trials and --seed as it checks the spec's own values
    spec = tune_spec.load(
        args.spec, trials=args.trials, seed=args.seed, parameter_sets=parameter_sets(args)
    )
    if args.run_timeout is not None:
        from dataclasses import replace

        from cosim.campaigns.campaign import run_timeout

        spec = replace(spec, run_timeout=run_timeout(args.run_timeout, "--run-timeout"))
    outcome = tune.run(
        spec,
        args.out,
        workers=args.workers,
        quiet=args.quiet,
        dask=args.dask,
        scheduler=args.scheduler,
        stop_token=args.stop_token,
    )
    if not outcome.feasible:  # results written; best.ssv holds the least-violating trial
        sys.stderr.write(f"cosim: error: {_one_line(outcome.line)}\n")
        return 1
    print(outcome.line)
    args.produced = args.out / "best.ssv"
    print(args.produced)
    return 0


def _timing(args: argparse.Namespace) -> int:
    from cosim.run import results
    from cosim.tools import timing

    chain = (
        [c.strip() for c in args.components.split(",") if c.strip()] if args.components else None
    )
    if args.out is not None:  # before measuring: never over what the runs read
        args.out = Path(os.path.abspath(args.out))  # nor where an FMU's chdir sends it
        api.check_outputs(
            args.scenario,
            [args.out],
            controller=args.controller,
            parameter_sets=parameter_sets(args),
        )
    found = timing.measure(
        args.scenario,
        args.runs,
        chain,
        controller=args.controller,
        stop=args.stop,
        algorithm=args.algorithm,
        parameter_sets=parameter_sets(args),
    )
    if args.out is not None:
        results.write_text(args.out, json.dumps(results.json_safe(found), indent=2) + "\n")
        args.produced = args.out
    print(timing.table(found), end="")
    return 0


def _converge(args: argparse.Namespace) -> int:
    from cosim.run import results
    from cosim.tools import converge

    names = [n.strip() for n in args.signals.split(",") if n.strip()] if args.signals else None
    if args.tol is not None:
        scenarios.positive(args.tol, "--tol")
    options = dict(
        controller=args.controller,
        **swaps(args),
        step=args.step,
        stop=args.stop,
        algorithm=args.algorithm,
        parameter_sets=parameter_sets(args),
    )
    named = api.scenario_name(args.scenario)
    out = Path(os.path.abspath(args.out or Path("results") / f"{named}-converge"))
    api.check_outputs(args.scenario, [out / "converge.json", out / "converge.png"], **options)
    found = converge.measure(
        args.scenario,
        progress=None if args.quiet else progress_bar("converge"),
        stop_token=args.stop_token,
        **options,
    )
    converge.chosen(found, names)  # an unknown name: one line, before anything is written
    found["tol"], found["judged"] = args.tol, names
    results.write_text(out / "converge.json", json.dumps(results.json_safe(found), indent=2) + "\n")
    converge.plot(found, out / "converge.png", args.tol)
    print(converge.table(found, args.tol, names), end="")
    print(converge.verdict(found, args.tol, names))
    args.produced = out / "converge.json"
    return 1 if args.tol is not None and not converge.meets(found, args.tol, names) else 0


def _check(args: argparse.Namespace) -> int:
    from cosim.config import names
    from cosim.fmi import contracts

    role = contracts.load(args.contract).role(args.role)
    mapping = names.read(args.names, "--names") if args.names is not None else {}
    found, optional = contracts.problems(args.fmu, role, mapping)
    for line in found:
        print(f"{args.fmu.name}: {line}")
    for line in optional:
        print(f"{args.fmu.name}: optional: {line}")
    verdict = "does not honour" if found else "honours"
    print(f"{args.fmu.name} {verdict} the {role.model} contract ({role.name})")
    return 1 if found else 0


def _list(args: argparse.Namespace) -> int:
    for name in scenarios.available():
        try:
            sc = scenarios.load(name)
            if args.controllers:
                marked = [c + ("*" if c == sc.default_controller else "") for c in sc.controllers]
                description = ", ".join(marked) or "(no controllers)"
            else:
                description = sc.description
        except CosimError as exc:
            description = f"(invalid: {exc})"
        print(f"{name:20s} {description}")
    return 0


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
        engine = {
            "run": _run,
            "list": _list,
            "check": _check,
            "timing": _timing,
            "converge": _converge,
            "export-ssp": _export,
            "export-osp": _export,
            "sweep": _sweep,
            "tune": _tune,
        }.get(args.command)
        with paths.fmu_dir_of(getattr(args, "fmu_dir", None)):
            return _dispatch(args, engine)
    except CosimError as exc:
        progress.end_line()
        message = _one_line(str(exc))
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


def _one_line(message: str) -> str:
    """A message as one line: its line breaks written as ``\\n``."""
    return message.replace("\r", "\\r").replace("\n", "\\n")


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
