"""The engine's commands, each declared once as a :class:`~cosim.base.plugins.Command`:
its name, help, description, arguments and handler (:data:`ENGINE`). The parser
(:mod:`cosim.cli.program`) and the list of names are made from them."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from cosim import api
from cosim.base.errors import CosimError, InputError
from cosim.base.plugins import Command
from cosim.cli import process_guard
from cosim.cli.options import (
    algorithm_option,
    engine_arguments,
    engine_of,
    event_option,
    input_option,
    one_line,
    parameter_options,
    parameter_sets,
    progress_bar,
    replace_option,
    run_options,
)
from cosim.config import fields
from cosim.config import scenario as scenarios


def _run(args: argparse.Namespace) -> int:
    from cosim.run.pacing import Pacing, summary
    from cosim.run.stream import UdpStream

    label = Path(str(args.scenario)).stem
    if args.run_timeout is not None:
        seconds = fields.positive(args.run_timeout, "--run-timeout")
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
        options=run_options(args),
        result_format=args.format,
        progress=None if args.quiet else progress_bar(label),
        stop_token=args.stop_token,
        max_output=fields.positive(args.max_output, "--max-output") * 2**30,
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
    path = export(args.scenario, args.out, warnings, run_options(args))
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
    table = sweep.run(
        plan,
        args.out,
        engine_of(args),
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

    # the spec's loader checks --trials and --seed as it checks the spec's own values
    spec = tune_spec.load(
        args.spec, trials=args.trials, seed=args.seed, parameter_sets=parameter_sets(args)
    )
    outcome = tune.run(spec, args.out, engine_of(args), stop_token=args.stop_token)
    if not outcome.feasible:  # results written; best.ssv holds the least-violating trial
        sys.stderr.write(f"cosim: error: {one_line(outcome.line)}\n")
        return 1
    print(outcome.line)
    args.produced = args.out / "best.ssv"
    print(args.produced)
    return 0


def _timing(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from cosim.run import results
    from cosim.tools import timing

    chain = (
        [c.strip() for c in args.components.split(",") if c.strip()] if args.components else None
    )
    options = run_options(args)
    if args.out is not None:  # before measuring: never over what the runs read
        args.out = Path(os.path.abspath(args.out))  # nor where an FMU's chdir sends it
        # what the runs read, as before: without the stop and coupling, checked by measure
        api.check_outputs(args.scenario, [args.out], replace(options, stop=None, algorithm=None))
    found = timing.measure(args.scenario, args.runs, chain, options)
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
        fields.positive(args.tol, "--tol")
    options = run_options(args)
    named = api.scenario_name(args.scenario)
    out = Path(os.path.abspath(args.out or Path("results") / f"{named}-converge"))
    api.check_outputs(args.scenario, [out / "converge.json", out / "converge.png"], options)
    found = converge.measure(
        args.scenario,
        progress=None if args.quiet else progress_bar("converge"),
        stop_token=args.stop_token,
        options=options,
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
    catalog = api.catalog()
    for name in scenarios.available(catalog):
        try:
            sc = scenarios.load(name, catalog)
            if args.controllers:
                marked = [c + ("*" if c == sc.default_controller else "") for c in sc.controllers]
                description = ", ".join(marked) or "(no controllers)"
            else:
                description = sc.description
        except CosimError as exc:
            description = f"(invalid: {exc})"
        print(f"{name:20s} {description}")
    return 0


def _run_arguments(run: argparse.ArgumentParser) -> None:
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


def _list_arguments(lst: argparse.ArgumentParser) -> None:
    lst.add_argument(
        "--controllers",
        action="store_true",
        help="each scenario's controllers instead of its description (* the default)",
    )


def _timing_arguments(tim: argparse.ArgumentParser) -> None:
    tim.add_argument("scenario", help="scenario name or path")
    tim.add_argument("--runs", type=int, default=3, help="runs to time (default 3)")
    tim.add_argument("--components", help="the chain: component names, comma-separated")
    tim.add_argument("--controller", help="a controller table of the scenario")
    tim.add_argument("--stop", type=float, help="stop time [s]")
    tim.add_argument("--out", type=Path, help="also write the figures as JSON to this file")
    algorithm_option(tim)
    parameter_options(tim)


def _converge_arguments(cvg: argparse.ArgumentParser) -> None:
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


def _check_arguments(chk: argparse.ArgumentParser) -> None:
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


def _sweep_arguments(swp: argparse.ArgumentParser) -> None:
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
    engine_arguments(swp)
    parameter_options(swp)


def _tune_arguments(tun: argparse.ArgumentParser) -> None:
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
    engine_arguments(tun)
    parameter_options(tun)


def _export_arguments(archive: bool):
    """The arguments of ``export-ssp`` (``archive``) or ``export-osp``."""

    def configure(exp: argparse.ArgumentParser) -> None:
        exp.add_argument("scenario", help="scenario name or path")
        exp.add_argument("--out", type=Path, required=True, help="file or folder to write")
        exp.add_argument("--controller", help="controller variant (default: the scenario's)")
        replace_option(exp)
        if archive:  # the archive keeps it; an OSP structure has no place for it
            algorithm_option(exp)
        parameter_options(exp)
        event_option(exp)

    return configure


#: The engine's own commands, in the order ``--help`` lists them.
ENGINE: tuple[Command, ...] = (
    Command(
        "run",
        "run a scenario and write a CSV",
        "Run a scenario (a name in the scenario folders, or a .toml or .ssp path).",
        _run_arguments,
        _run,
    ),
    Command("list", "list the scenarios of the scenario folders", None, _list_arguments, _list),
    Command(
        "timing",
        "each FMU's step time against h, and a chain's (unpaced)",
        "Run SCENARIO unpaced, time every doStep and print each FMU's "
        "step-time distribution (p50, p99, p99.9, max) against the step size h, and that "
        "of a chain of components (default: all but the one playing the role plant).",
        _timing_arguments,
        _timing,
    ),
    Command(
        "converge",
        "is the step small enough? runs at h, h/2, h/4 and with the other coupling",
        "Run SCENARIO at its step h, h/2 and h/4, and at h with the other "
        "coupling; print per recorded signal the differences, the observed order and the "
        "Richardson estimate of the error at h, as a table; write converge.json and "
        "converge.png into --out. Exit 1 if a signal's estimate is above --tol.",
        _converge_arguments,
        _converge,
    ),
    Command(
        "check",
        "does an FMU honour a role's interface contract?",
        "Name every missing or mistyped variable of FMU for "
        "ROLE; exit 0 if it honours the contract, 1 if not.",
        _check_arguments,
        _check,
    ),
    Command(
        "export-ssp",
        "write the scenario as an SSP 1.0 archive (FILE.ssp)",
        "Write SCENARIO, with its FMUs, as an SSP 1.0 archive (FILE.ssp).",
        _export_arguments(True),
        _export,
    ),
    Command(
        "export-osp",
        "write the scenario as a folder with the FMUs and OspSystemStructure.xml",
        "Write SCENARIO, with its FMUs, as a folder with the FMUs and OspSystemStructure.xml.",
        _export_arguments(False),
        _export,
    ),
    Command(
        "sweep",
        "run a validation campaign (resumable)",
        "Run every run of CAMPAIGN.toml into DIR (runs.jsonl as they finish; "
        "table.csv, summary.json, metrics.png at the end). Re-running into the same DIR "
        "skips the runs already finished.",
        _sweep_arguments,
        _sweep,
    ),
    Command(
        "tune",
        "constrained optimization of FMU parameters (resumable)",
        "Search the parameters of SPEC.toml on the co-simulation (Optuna TPE, "
        "constrained) into DIR: tune.db as trials finish; trials.csv, best.ssv, "
        "summary.json and tune.png at the end. Re-running into the same DIR resumes. Exit 1 "
        "if no trial meets every constraint.",
        _tune_arguments,
        _tune,
    ),
)
