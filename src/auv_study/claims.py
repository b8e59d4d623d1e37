"""The numeric claims of Section 5 of the paper, and how each is judged from our metrics.

Each claim names a metric of :func:`auv_study.metrics.metrics` on one scenario and the paper's
bounds for plain backstepping and for the hybrid. The mark is computed, never chosen:

* *reproduced*: both of our values meet the paper's bounds;
* *direction only*: they do not, but the hybrid's value is at most half the backstepping one
  (the effect is there, smaller than in the paper);
* *not reproduced*: otherwise.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.base import files
from cosim.config.options import RunOptions

REPRODUCED, DIRECTION, NOT_REPRODUCED = "reproduced", "direction only", "not reproduced"
TABLE_START = "<!-- claims-table:start -->"
TABLE_END = "<!-- claims-table:end -->"


def peak_thrust(m: dict[str, float]) -> float:
    """Largest demanded |T_i| over the run and the four thrusters."""
    return max(m[f"peak_T{i}"] for i in range(1, 5))


@dataclass(frozen=True)
class Claim:
    """One claim: where, what, the paper's bounds as text and as tests."""

    id: str
    scenario: str
    text: str
    metric: Callable[[dict[str, float]], float]
    paper_backstepping: str
    paper_hybrid: str
    backstepping_ok: Callable[[float], bool]
    hybrid_ok: Callable[[float], bool]

    def mark(self, backstepping: float, hybrid: float) -> str:
        """The computed mark for our two values."""
        if self.backstepping_ok(backstepping) and self.hybrid_ok(hybrid):
            return REPRODUCED
        if hybrid <= 0.5 * backstepping:
            return DIRECTION
        return NOT_REPRODUCED


def _key(name: str) -> Callable[[dict[str, float]], float]:
    return lambda m: m[name]


CLAIMS = (
    Claim(
        "C1",
        "broken-line",
        "peak commanded surge speed u_c at the start (t <= 1 s) [m/s]",
        _key("peak_u_c_start"),
        "> 5",
        "< 2",
        lambda v: v > 5,
        lambda v: v < 2,
    ),
    Claim(
        "C2",
        "broken-line",
        "peak demanded thrust T1 near the corner (9.5 s <= t <= 11 s)",
        _key("peak_T1_window"),
        "> 10",
        "< 1",
        lambda v: v > 10,
        lambda v: v < 1,
    ),
    Claim(
        "C3",
        "helix",
        "peak commanded heave speed w_c at the start (t <= 1 s) [m/s]",
        _key("peak_w_c_start"),
        "> 0.8",
        "< 0.2",
        lambda v: v > 0.8,
        lambda v: v < 0.2,
    ),
    Claim(
        "C4",
        "helix",
        "peak demanded thrust T3 at the start (t <= 1 s)",
        _key("peak_T3_start"),
        "≈ 3",
        "< 0.5",
        lambda v: 2.5 <= v <= 3.5,
        lambda v: v < 0.5,
    ),
    Claim(
        "C5a",
        "broken-line",
        "peak demanded thrust, any thruster, whole run",
        peak_thrust,
        "> 1",
        "<= 1",
        lambda v: v > 1,
        lambda v: v <= 1,
    ),
    Claim(
        "C5b",
        "helix",
        "peak demanded thrust, any thruster, whole run",
        peak_thrust,
        "> 1",
        "<= 1",
        lambda v: v > 1,
        lambda v: v <= 1,
    ),
)


def evaluate(metrics: dict[str, dict[str, dict[str, float]]]) -> list[dict]:
    """Rows of the claims table from ``metrics[scenario][controller]``."""
    rows = []
    for c in CLAIMS:
        bs = c.metric(metrics[c.scenario]["backstepping"])
        hy = c.metric(metrics[c.scenario]["hybrid"])
        rows.append(
            dict(
                id=c.id,
                scenario=c.scenario,
                text=c.text,
                paper=f"{c.paper_backstepping} / {c.paper_hybrid}",
                backstepping=bs,
                hybrid=hy,
                mark=c.mark(bs, hy),
            )
        )
    return rows


def markdown(rows: list[dict]) -> str:
    """The claims table in Markdown, numbers to 3 significant digits."""
    lines = [
        "| claim | scenario | quantity | paper: backstepping / hybrid | ours: backstepping"
        " | ours: hybrid | mark |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['id']} | {r['scenario']} | {r['text']} | {r['paper']} | "
            f"{r['backstepping']:.3g} | {r['hybrid']:.3g} | {r['mark']} |"
        )
    return "\n".join(lines)


def markers(name: str | None = None) -> tuple[str, str]:
    """The start and end markers of the generated table ``name`` (None: the claims)."""
    if name is None:
        return TABLE_START, TABLE_END
    return f"<!-- {name}-table:start -->", f"<!-- {name}-table:end -->"


def table_in(text: str, name: str | None = None) -> str:
    """The generated table between the markers of a document."""
    begin, end = markers(name)
    start = text.index(begin) + len(begin)
    return text[start : text.index(end)].strip()


def replace_table(text: str, table: str, name: str | None = None) -> str:
    """``text`` with the table between the markers ``name`` replaced by ``table``."""
    begin, end = markers(name)
    if begin not in text or end not in text:
        raise ValueError(f"no {begin} ... {end} markers")
    head, rest = text.split(begin, 1)
    return f"{head}{begin}\n{table}\n{end}{rest.split(end, 1)[1]}"


def measure(
    out, progress=None, parameter_sets=(), stop_token=None, hybrid: str = "hybrid"
) -> dict[str, dict[str, dict[str, float]]]:
    """Run backstepping and hybrid on both paper scenarios into ``out``; their metrics.

    ``parameter_sets`` go on top of the scenarios' values (``--parameters``); ``hybrid``
    is the controller in the hybrid's place (``--hybrid``, e.g. ``hybrid-current``)."""
    from .compare import run_all
    from .metrics import metrics

    found = {}
    for scenario in sorted({c.scenario for c in CLAIMS}):
        runs = run_all(
            scenario,
            ("backstepping", hybrid),
            Path(out) / scenario,
            progress,
            options=RunOptions(parameter_sets=tuple(parameter_sets)),
        )
        found[scenario] = {
            "hybrid" if ctrl == hybrid else ctrl: metrics(df) for ctrl, df in runs.items()
        }
    return found


#: The price of the thrust-feasible constants: what each set gives, paper scenarios.
PRICE_KEYS = ("rms_position_error_after", "max_position_error_last", "settling_time")


def price_markdown(sets: dict[str, dict[str, dict[str, dict[str, float]]]]) -> str:
    """Tracking and thrust of each named parameter set (``sets[name]`` as :func:`measure`
    returns it), both paper scenarios and controllers."""
    lines = [
        "| parameter set | scenario | controller | RMS error after 20 s [m] | max error, "
        "last 10 s [m] | settling to 0.1 m [s] | peak demanded T̄ |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, found in sets.items():
        for scenario, runs in found.items():
            for ctrl, m in runs.items():
                lines.append(
                    f"| {name} | {scenario} | {ctrl} | "
                    + " | ".join(f"{m[k]:.3g}" for k in PRICE_KEYS)
                    + f" | {peak_thrust(m):.3g} |"
                )
    return "\n".join(lines)


#: The real-thrusters comparison: scenarios, and the two plants with real thrusters.
REAL_SCENARIOS = ("broken-line", "helix", "survey")
REAL_PLANTS = ("AUVPlant, saturating", "AUVPlantRealistic")
REAL_KEYS = (
    "max_position_error_last",
    "max_position_error_after",
    "final_position_error",
    "fraction_over_limit",
)


def real_thrusters(out, progress=None, stop_token=None) -> list[dict]:
    """Backstepping and hybrid with real thrusters: the paper's plant with its thrust clipped
    to [-1, 1], and the realistic plant; one row per scenario, plant and controller."""
    from cosim import api
    from cosim.config.parameters import ParameterSet
    from cosim.config.paths import fmu_dir

    from .compare import PAPER, run_variants
    from .metrics import metrics

    plants: dict[str, tuple[str, dict[str, Any]]] = {  # label: (folder, run options)
        REAL_PLANTS[0]: (
            "saturating",
            {
                "parameter_sets": (
                    ParameterSet({"plant.thrust_saturation": True}, "real thrusters"),
                )
            },
        ),
        REAL_PLANTS[1]: ("realistic", {"replace": {"plant": fmu_dir() / "AUVPlantRealistic.fmu"}}),
    }
    rows = []
    for scenario in REAL_SCENARIOS:
        options = api.metric_options(scenario)
        for plant, (folder, extra) in plants.items():
            variants = {ctrl: {"controller": ctrl, **extra} for ctrl in PAPER}
            runs = run_variants(
                scenario, variants, Path(out) / scenario / folder, progress, stop_token=stop_token
            )
            for ctrl, df in runs.items():
                found = metrics(df, **options)
                rows.append(
                    dict(
                        scenario=scenario,
                        plant=plant,
                        controller=ctrl,
                        after=options.get("after", 20.0),
                        **{k: found[k] for k in REAL_KEYS},
                    )
                )
    return rows


def real_markdown(rows: list[dict]) -> str:
    """The real-thrusters table in Markdown."""
    lines = [
        "| scenario | plant | controller | max error, last 10 s [m] | max error after "
        "t_a [m] (t_a) | final error [m] | time with demanded T̄ over 1 |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['plant']} | {r['controller']} | "
            f"{r['max_position_error_last']:.3g} | "
            f"{r['max_position_error_after']:.3g} ({r['after']:g} s) | "
            f"{r['final_position_error']:.3g} | {100 * r['fraction_over_limit']:.1f} % |"
        )
    return "\n".join(lines)


def configure(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``claims``: which table, and where to write it."""
    parser.add_argument("--write", type=Path, help="replace the table between the markers")
    parser.add_argument("--out", type=Path, help="keep the runs' CSVs here")
    parser.add_argument("--parameters", type=Path, help="an SSP parameter set on top")
    parser.add_argument(
        "--table", help="markers <!-- NAME-table:start --> (with --parameters or --hybrid)"
    )
    parser.add_argument(
        "--hybrid",
        default="hybrid",
        metavar="CONTROLLER",
        help="the controller in the hybrid's column (default hybrid; e.g. hybrid-current)",
    )
    parser.add_argument(
        "--real-thrusters",
        action="store_true",
        help="the real-thrusters table (markers real-thrusters-table)",
    )
    parser.add_argument(
        "--price",
        type=Path,
        metavar="OTHER.ssv",
        help="the price table: the defaults against OTHER.ssv (markers price-table)",
    )


def run(args: argparse.Namespace) -> int:
    """Measure and print the table ``args`` asks for (and write it between its markers)."""
    import tempfile

    from cosim.base.errors import InputError
    from cosim.config.parameters import read_ssv
    from cosim.run.results import write_text

    name = "real-thrusters" if args.real_thrusters else "price" if args.price else args.table
    sets = (
        (read_ssv(args.parameters, layer=f"--parameters {args.parameters}"),)
        if args.parameters
        else ()
    )
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        if args.real_thrusters:
            table = real_markdown(real_thrusters(out, stop_token=args.stop_token))
        elif args.price:
            other = read_ssv(args.price, layer=f"--price {args.price}")
            table = price_markdown(
                {
                    "shipped": measure(out / "shipped", stop_token=args.stop_token),
                    args.price.stem: measure(out / "other", None, (other,), args.stop_token),
                }
            )
        else:
            table = markdown(
                evaluate(
                    measure(
                        out, parameter_sets=sets, stop_token=args.stop_token, hybrid=args.hybrid
                    )
                )
            )
    print(table)
    if args.write:
        try:
            write_text(
                args.write,
                replace_table(files.read_text(args.write, "text", "--write"), table, name),
            )
        except ValueError as exc:
            raise InputError(f"{args.write}: {exc}") from None
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m auv_study.claims [--write DOC] [--out DIR] [--parameters F.ssv --table NAME]
    [--real-thrusters]`` (= ``python -m cosim claims ...``)."""
    from cosim.cli import main as cosim_main

    return cosim_main(["claims", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    from cosim.cli import exit_with

    exit_with(["claims", *sys.argv[1:]])
