"""Where the vehicle still holds the helix in a current: the campaign ``current-envelope``.

    python -m cosim sweep scenarios/campaigns/current-envelope.toml --out DIR --workers 2
    python -m auv_study.current_campaign DIR [--figure PNG]

Prints one Markdown table (a row per current speed; per controller, the directions of 8 in
which every criterion held, and the worst maximum error over the last 10 s and peak |T|),
and draws the worst error and thrust against the speed, with the goals and the envelope.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from cosim import files

SPEED = "events.current.set"
DIRECTION = "plant.current_direction"
#: The helix's envelope (docs/paper-notes.md section 10.1) [m/s].
ENVELOPE = 0.17


def load(folder: Path) -> pd.DataFrame:
    """The campaign's table (``table.csv``), its run rows only."""
    with files.open_bounded(folder / "table.csv", "result", "campaign table") as handle:
        table = pd.read_csv(handle)
    return table[table.label == "run"] if "label" in table else table


def worst(runs: pd.DataFrame) -> pd.DataFrame:
    """Per controller and speed: directions passed, worst last-10-s error and peak |T|."""
    grouped = runs.groupby(["controller", SPEED], sort=False)
    return pd.DataFrame(
        {
            "passed": grouped["passed"].sum().astype(int),
            "directions": grouped.size(),
            "error": grouped["max_position_error_last"].max(),
            "thrust": grouped["peak_thrust"].max(),
        }
    ).reset_index()


def markdown(runs: pd.DataFrame) -> str:
    """The table of the module's docstring."""
    w = worst(runs)
    controllers = list(dict.fromkeys(w.controller))
    head = ["current [m/s]", *(f"{c}: passed / last 10 s / peak T" for c in controllers)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for speed in sorted(w[SPEED].unique()):
        cells = [f"{speed:g}"]
        for c in controllers:
            row = w[(w.controller == c) & (w[SPEED] == speed)].iloc[0]
            cells.append(f"{row.passed}/{row.directions} / {row.error:.3g} m / {row.thrust:.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(
        "passed: directions in which the error over the last 10 s stayed <= 0.1 m, |T| <= 1 "
        "throughout and the error was back under 0.1 m within 20 s of the step; the worst of "
        "the directions otherwise."
    )
    return "\n".join(lines)


def figure(runs: pd.DataFrame, out: Path) -> Path:
    """Worst error and peak thrust against the current speed, per controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w = worst(runs)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for c, group in w.groupby("controller", sort=False):
        top.semilogy(group[SPEED], group.error, marker="o", label=c)
        bottom.semilogy(group[SPEED], group.thrust, marker="o", label=c)
    top.axhline(0.1, color="k", linestyle=":", label="goal 0.1 m")
    bottom.axhline(1.0, color="k", linestyle=":", label="|T| = 1")
    for ax in (top, bottom):
        ax.axvline(ENVELOPE, color="grey", linestyle="--", label="envelope 0.17 m/s")
        ax.grid(True, which="both", alpha=0.3)
    top.set_ylabel("worst max error, last 10 s [m]")
    bottom.set_ylabel("worst peak |T|")
    bottom.set_xlabel("current step at 20 s [m/s], worst of 8 directions")
    top.legend(fontsize=8)
    top.set_title("The helix in a current: where it can still be held")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="the campaign's --out folder")
    parser.add_argument("--figure", type=Path, help="write the figure here (PNG)")
    args = parser.parse_args(argv)
    runs = load(args.folder)
    print(markdown(runs))
    if args.figure:
        figure(runs, args.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
