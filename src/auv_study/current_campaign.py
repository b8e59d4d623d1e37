"""Where the vehicle still holds its path in a current: the campaigns ``current-envelope``
(the helix after a current step), ``current-envelope-broken-line`` and
``current-envelope-survey`` (steady currents from the start).

    python -m cosim sweep scenarios/campaigns/current-envelope.toml --out DIR --workers 2
    python -m auv_study.current_campaign DIR [--figure PNG] [--envelope M/S]

Prints one Markdown table (a row per current speed; per controller, the directions in
which every criterion held, and the worst maximum error over the last 10 s and peak |T|),
and draws the worst error and thrust against the speed, with the goals and the envelope.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from cosim.campaigns import pages, sweep

#: The varied current speed: a step's (an event's value) or a steady current's.
SPEEDS = ("events.current.set", "plant.current_speed")
DIRECTION = "plant.current_direction"


def load(folder: Path) -> pd.DataFrame:
    """The campaign's table, its run rows only."""
    return pages.run_rows(sweep.read_table(folder))


def speed(table: pd.DataFrame) -> str | None:
    """The column of ``table`` that varies the current's speed (None: none does)."""
    return next((key for key in SPEEDS if key in table.columns), None)


def applies(table: pd.DataFrame) -> bool:
    """Whether ``table`` is of a campaign varying the current's speed and direction."""
    has = {DIRECTION, "controller", "passed", "max_position_error_last", "peak_thrust"}
    return speed(table) is not None and has <= set(table.columns)


def worst(runs: pd.DataFrame) -> pd.DataFrame:
    """Per controller and speed (column ``speed``): directions passed, worst last-10-s
    error and peak |T|."""
    runs = runs.fillna({"controller": ""})  # a campaign of the scenario's own controller
    grouped = runs.groupby(["controller", speed(runs)], sort=False)
    return (
        pd.DataFrame(
            {
                "passed": grouped["passed"].sum().astype(int),
                "directions": grouped.size(),
                "error": grouped["max_position_error_last"].max(),
                "thrust": grouped["peak_thrust"].max(),
            }
        )
        .reset_index()
        .rename(columns={speed(runs): "speed"})
    )


def _rows(runs: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    """The table's head and its rows of cells, one row per current speed."""
    w = worst(runs)
    controllers = list(dict.fromkeys(w.controller))
    head = ["current [m/s]", *(f"{c}: passed / last 10 s / peak T" for c in controllers)]
    rows = []
    for value in sorted(w.speed.unique()):
        cells = [f"{value:g}"]
        for c in controllers:
            row = w[(w.controller == c) & (w.speed == value)].iloc[0]
            cells.append(f"{row.passed}/{row.directions} / {row.error:.3g} m / {row.thrust:.2f}")
        rows.append(cells)
    return head, rows


#: What a row's cells say (under both tables).
LEGEND = (
    "passed: directions in which every criterion of the campaign held (the error over the "
    "last 10 s <= 0.1 m, |T| <= 1 throughout and, after a step, the error back under 0.1 m "
    "within 20 s); the worst of the directions otherwise."
)


def markdown(runs: pd.DataFrame) -> str:
    """The table of the module's docstring."""
    head, rows = _rows(runs)
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(cells) + " |" for cells in rows]
    return "\n".join([*lines, "", LEGEND])


def html_table(runs: pd.DataFrame) -> str:
    """The same table as HTML, with its legend (for the report)."""
    import html

    head, rows = _rows(runs)

    def row(cells: list[str], tag: str) -> str:
        return "<tr>" + "".join(f"<{tag}>{html.escape(c)}</{tag}>" for c in cells) + "</tr>"

    body = "".join(row(cells, "td") for cells in rows)
    return f"<table>{row(head, 'th')}{body}</table><p>{html.escape(LEGEND)}</p>"


def figure(
    runs: pd.DataFrame, out: Path, envelope: float | None = None, title: str = "the path"
) -> Path:
    """Worst error and peak thrust against the current speed, per controller, with the
    goals and (if given) the mission's envelope [m/s]."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w = worst(runs)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for c, group in w.groupby("controller", sort=False):
        top.semilogy(group.speed, group.error, marker="o", label=c)
        bottom.semilogy(group.speed, group.thrust, marker="o", label=c)
    top.axhline(0.1, color="k", linestyle=":", label="goal 0.1 m")
    bottom.axhline(1.0, color="k", linestyle=":", label="|T| = 1")
    for ax in (top, bottom):
        if envelope is not None:
            ax.axvline(envelope, color="grey", linestyle="--", label=f"envelope {envelope:g} m/s")
        ax.grid(True, which="both", alpha=0.3)
    top.set_ylabel("worst max error, last 10 s [m]")
    bottom.set_ylabel("worst peak |T|")
    step = speed(runs) == SPEEDS[0]
    directions = runs[DIRECTION].nunique()
    kind = "current step" if step else "steady current"
    bottom.set_xlabel(f"{kind} [m/s], worst of {directions} directions")
    top.legend(fontsize=8)
    top.set_title(f"{title.capitalize()} in a current: where it can still be held")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="the campaign's --out folder")
    parser.add_argument("--figure", type=Path, help="write the figure here (PNG)")
    parser.add_argument("--envelope", type=float, help="mark the mission's envelope [m/s]")
    parser.add_argument("--title", default="the path", help="the mission, for the figure")
    args = parser.parse_args(argv)
    runs = load(args.folder)
    if not applies(runs):
        parser.error(f"{args.folder}: not a campaign varying the current's speed and direction")
    print(markdown(runs))
    if args.figure:
        figure(runs, args.figure, args.envelope, args.title)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
