"""The paper study's registration with the engine (entry point ``cosim.plugins: auv``).

It adds the tracking metrics (and ``peak_thrust``) to campaigns and tunes, the subcommands
``build`` (the FMUs), ``compare``, ``compare-plants``, ``report`` and ``claims``, and
``--plant FMU`` on ``run`` (sugar for ``--replace plant=FMU``: the component playing the
role ``plant``).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from cosim import cli
from cosim.base.errors import InputError
from cosim.base.plugins import Command, MetricSet, Option, Registry
from cosim.config.paths import results_dir


def register(registry: Registry) -> None:
    """Add this study's metrics, subcommands and options to ``registry``."""
    from .metrics import OPTIONS, UNITS

    registry.add_metrics(
        MetricSet(
            "auv",
            _metrics,
            {**UNITS, "peak_thrust": "1"},
            OPTIONS,
            histograms=(
                "rms_position_error_after",
                "peak_thrust",
                "final_position_error",
                "fraction_over_limit",
            ),
            pareto=("rms_position_error_after", "peak_thrust"),
            why_nan=_why_nan,
            starts=_starts,
        )
    )
    for command in COMMANDS:
        registry.add_command(command)
    registry.add_option(Option("run", _plant_option, _plant_to_replace))
    registry.add_option(Option("run", _plot_option, finish=_plot_run))
    registry.add_scenarios(scenario_folder())


def scenario_folder() -> Path:
    """The shipped scenarios: inside the installed package, or the checkout's ``scenarios/``."""
    packaged = Path(__file__).resolve().parent / "scenarios"
    return packaged if packaged.is_dir() else Path(__file__).resolve().parents[2] / "scenarios"


#: The columns the tracking metrics read: a run without them (a foreign FMU's, the open-loop
#: replay's) is no tracking run, and gets none of this study's metrics.
TRACKING_COLUMNS = ("time", "x", "y", "z", "psi", "x_d", "y_d", "z_d", "psi_d")


def _metrics(table, **options: Any) -> dict[str, float]:
    from .claims import peak_thrust
    from .metrics import COMMANDS, THRUSTERS, metrics

    if not set((*TRACKING_COLUMNS, *COMMANDS, *THRUSTERS)) <= set(table.columns):
        return {}
    found = metrics(table, **options)
    found["peak_thrust"] = peak_thrust(found)
    return found


def _starts(metric: str, options) -> tuple[float, str] | None:
    """The ``*_after`` metrics are taken from ``after`` on (:func:`auv_study.metrics.metrics`)."""
    import inspect

    from .metrics import metrics

    if not metric.endswith("_after"):
        return None
    default = inspect.signature(metrics).parameters["after"].default
    return float(options.get("after", default)), "metrics.after"


def _why_nan(metric: str) -> str | None:
    if metric.endswith("_after"):
        return (
            "it is taken after the scenario's metrics.after (20 s unless set), and the "
            "runs are shorter"
        )
    if metric == "settling_time":
        return "the runs never settle within the scenario's metrics.tol (0.1 m unless set)"
    if metric == "recovery_time":
        return (
            "it is measured from an event a criterion names (recovery_time = { event = "
            '"NAME", within = 0.5 }), and the error never stays within it after'
        )
    return None


def _plant_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--plant", type=Path, help="plant FMU to swap in (AUVPlant contract) = --replace plant=FMU"
    )


def _plant_to_replace(args: argparse.Namespace) -> None:
    if args.plant is not None:
        args.replace = [*args.replace, f"plant={args.plant}"]


def _plot_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--plot",
        action="store_true",
        help="also write the four figures (trajectory, errors, velocities, thrusters) beside "
        "the result, as NAME-trajectory.png ... (their paths on stderr)",
    )


def _plot_run(args: argparse.Namespace, produced: Path) -> None:
    if not args.plot:
        return
    from .figures import FIGURES, read_run

    table = read_run(produced)
    runs = {table.attrs.get("controller") or "run": table}
    for name, make in FIGURES.items():  # on stderr: the result's path stays the one line out
        written = make(runs, produced.with_name(f"{produced.stem}-{name}"), produced.stem)
        sys.stderr.write(f"figure: {written}\n")


# ------------------------------------------------------------------------ subcommands --
def _compare_arguments(cmp: argparse.ArgumentParser) -> None:
    cmp.add_argument("scenario", help="scenario name or path")
    cmp.add_argument("--out", type=Path, help="folder (default results/<scenario>-compare/)")
    group = cmp.add_mutually_exclusive_group()
    group.add_argument(
        "--smc",
        action="store_true",
        help="compare the adaptive SMC (hybrid) with the switching law",
    )
    group.add_argument("--controllers", help="comma-separated controller names")
    cmp.add_argument("--step", type=float, help="communication step size [s]")
    cmp.add_argument("--stop", type=float, help="stop time [s]")
    cmp.add_argument("--quiet", action="store_true", help="no progress bar")
    cmp.add_argument(
        "--animate",
        metavar="FILE.mp4|FILE.gif",
        type=Path,
        help="also write the runs side by side as an animation (20 frames per second, 4 "
        "simulated seconds per second; the animate command sets both)",
    )
    cli.parameter_options(cmp)
    cli.event_option(cmp)


def _compare(args: argparse.Namespace) -> int:
    from cosim import api

    from . import compare

    if args.animate is not None and args.animate.suffix.lower() not in (".gif", ".mp4"):
        raise InputError(f"--animate {args.animate}: give a .gif or .mp4 file")
    if args.controllers:
        controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    else:
        controllers = compare.SMC if args.smc else compare.PAPER
    name = api.scenario_name(args.scenario)
    out = args.out or results_dir() / f"{name}-compare"
    label = Path(str(args.scenario)).stem
    progress = None if args.quiet else (lambda ctrl: cli.progress_bar(f"{label} {ctrl}"))
    table = compare.compare(
        args.scenario,
        out,
        controllers,
        progress=progress,
        stop_token=args.stop_token,
        options=cli.run_options(args),
    )
    print(compare.format_table(table))
    print(out)
    if args.animate is not None:
        from .animate import animate_files

        name = api.scenario_name(args.scenario)
        paths = [Path(out) / f"{name}-{c}.csv" for c in controllers]
        show = None if args.quiet else cli.progress_bar("animate")
        print(animate_files(paths, args.animate, 20, 4.0, show, args.stop_token))
    return 0


def _report_arguments(rep: argparse.ArgumentParser) -> None:
    rep.add_argument(
        "--out",
        type=Path,
        default=Path("results") / "report",
        help="folder (default results/report)",
    )
    rep.add_argument(
        "--campaign",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="also show the campaign already run into DIR (cosim sweep --out DIR), with "
        "the current envelope's table and figure if it varies the current; repeatable",
    )
    rep.add_argument("--quiet", action="store_true", help="no progress lines")


def _report(args: argparse.Namespace) -> int:
    from . import report

    def log(text: str) -> None:
        sys.stderr.write(f"report {text}\n")
        sys.stderr.flush()

    log_to = None if args.quiet else log
    print(report.build(args.out, log_to, stop_token=args.stop_token, finished=args.campaign))
    return 0


def _plants_arguments(cpl: argparse.ArgumentParser) -> None:
    cpl.add_argument("scenario", help="scenario name or path")
    cpl.add_argument(
        "--plant", type=Path, action="append", required=True, help="plant FMU (repeat)"
    )
    cpl.add_argument(
        "--names",
        action="append",
        default=[],
        metavar="PLANT=FILE",
        help="see the --plant FMU of file name PLANT (without .fmu) through the names map "
        "FILE; repeatable",
    )
    cpl.add_argument("--controller", help="controller variant (default: the scenario's)")
    cpl.add_argument("--out", type=Path, help="folder (default results/<scenario>-plants/)")
    cpl.add_argument("--stop", type=float, help="stop time [s]")
    cpl.add_argument("--quiet", action="store_true", help="no progress bar")
    cli.parameter_options(cpl)
    cli.event_option(cpl)


def _compare_plants(args: argparse.Namespace) -> int:
    from cosim import api

    from . import compare

    name = api.scenario_name(args.scenario)
    out = args.out or results_dir() / f"{name}-plants"
    progress = None if args.quiet else (lambda label: cli.progress_bar(f"{name} {label}"))
    options = cli.run_options(args)
    table = compare.compare_plants(
        args.scenario,
        args.plant,
        out,
        progress=progress,
        names={k: Path(v) for k, v in options.names.items()},
        stop_token=args.stop_token,
        options=replace(options, names={}),
    )
    print(compare.format_table(table, compare.PLANT_KEYS))
    print(out)
    return 0


def _claims_arguments(parser: argparse.ArgumentParser) -> None:
    from . import claims

    claims.configure(parser)


def _claims(args: argparse.Namespace) -> int:
    from . import claims

    return claims.run(args)


def _animate_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "results", type=Path, nargs="+", help="run CSV (or Parquet) files; several: side by side"
    )
    parser.add_argument("--out", type=Path, required=True, help="run.mp4 or run.gif")
    parser.add_argument("--fps", type=int, default=20, help="frames per second (default 20)")
    parser.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="simulated seconds per second of video (default 1: real time)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _animate(args: argparse.Namespace) -> int:
    from .animate import animate_files

    show = None if args.quiet else cli.progress_bar(f"animate {args.out.name}")
    print(animate_files(args.results, args.out, args.fps, args.speed, show, args.stop_token))
    return 0


def _xcheck_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario name or path")
    parser.add_argument("--controller", help="a controller table of the scenario")
    parser.add_argument(
        "--tol",
        type=float,
        default=1e-9,
        help="the largest difference allowed between two engines (default 1e-9)",
    )
    parser.add_argument("--stop", type=float, help="stop time [s]")
    parser.add_argument("--out", type=Path, help="also write the figures as JSON to this file")
    cli.parameter_options(parser)


def _xcheck(args: argparse.Namespace) -> int:
    import json

    from cosim.config.fields import positive
    from cosim.run import results

    from .xcheck import table, verdict, xcheck

    tol = positive(args.tol, "--tol")
    found = xcheck(args.scenario, cli.run_options(args))
    if args.out is not None:
        results.write_text(args.out, json.dumps(results.json_safe(found), indent=2) + "\n")
    print(table(found, tol), end="")
    print(found["note"])
    line = verdict(found, tol)
    print(line)
    return 0 if line.endswith(f"within --tol {tol:g}") else 1


def _build_arguments(parser: argparse.ArgumentParser) -> None:
    from .fmu_build import configure

    configure(parser)


def _build(args: argparse.Namespace) -> int:
    from .fmu_build import run

    return run(args)


COMMANDS = (
    Command(
        "build",
        "build the FMUs (into build/fmus, or $COSIM_FMU_DIR) from the package's wrappers",
        "Build the study's FMUs (the paper's five, the controller as one FMU, the plant "
        "variants) with pythonfmu into --out (default: where the engine looks for them: "
        "$COSIM_FMU_DIR, else build/fmus), and contracts.json beside them; --fmi-version 3 "
        "builds FMI 3.0 ones with pythonfmu3. The same as python build.py in a checkout.",
        _build_arguments,
        _build,
    ),
    Command(
        "animate",
        "a run as an MP4 or GIF: the vehicle on its path, the thrust demands, events",
        "Animate RESULT (a run CSV of the AUV contract, any plant): the vehicle (a hull "
        "pointed by psi) moving along the reference path with its trail, the four thrust "
        "demands against the +-1 limits, a time readout and the run's events. Several "
        "results go side by side.",
        _animate_arguments,
        _animate,
    ),
    Command(
        "xcheck",
        "one exported SSP archive in our master, libcosim and ecos: the differences",
        "Export SCENARIO as SSP and run the archive in our master (Jacobi), libcosim and "
        "ecos; print the largest difference of the plant's and the reference's outputs per "
        "engine pair, from t1 on. Exit 1 above --tol; FMI 3.0 FMUs and events are refused.",
        _xcheck_arguments,
        _xcheck,
    ),
    Command(
        "compare",
        "run a scenario with several controllers; metrics and figures",
        "Run SCENARIO with backstepping and hybrid (or --smc: the adaptive and the "
        "switching SMC, or --controllers), write the CSVs, metrics.json and "
        "trajectory/errors/velocities/thrusters.png into DIR.",
        _compare_arguments,
        _compare,
    ),
    Command(
        "report",
        "run the paper's and the robustness scenarios; write index.html",
        "Run the paper's scenarios and the robustness set and write a self-contained "
        "DIR/index.html with the claims table, metrics, figures and the parameters and "
        "FMU versions used.",
        _report_arguments,
        _report,
    ),
    Command(
        "compare-plants",
        "run one controller against several plant FMUs",
        "Run SCENARIO with each --plant FMU (AUVPlant contract) and write the CSVs, "
        "metrics.json and overlaid figures into DIR; print final and RMS error, peak |T| "
        "and time over the thrust limit.",
        _plants_arguments,
        _compare_plants,
    ),
    Command(
        "claims",
        "measure the claims of the paper's Section 5 (a Markdown table)",
        "Run the paper's scenarios and print the claims table (or, with --price, "
        "--real-thrusters, another); --write DOC replaces it between its markers.",
        _claims_arguments,
        _claims,
    ),
)
