"""The fault study's tables (docs/faults.md) from the tables of its campaigns.

Usage: ``python -m auv_study.faults DIR [DIR ...]`` prints, for each campaign folder (the
``--out`` of ``python -m cosim sweep``), one Markdown table: a row per controller and
setting of the varied inputs, with the campaign's criteria columns (``METRIC@EVENT``) and
the final position error; over repeated runs (noise draws) the median and the worst.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pandas as pd

from cosim.campaigns import pages

#: Columns of a campaign table that are no inputs.
_OUTCOME = {"run_id", "index", "label", "passed", "error", "error_kind", "wall_time"}


def summary(table: pd.DataFrame) -> str:
    """One campaign's table as Markdown (see the module's docstring)."""
    runs = pages.run_rows(table)
    criteria = [c for c in runs.columns if "@" in c]
    shown = [*criteria, "final_position_error"]
    varied = [
        c
        for c in runs.columns
        if "." in c
        and c not in _OUTCOME
        and "@" not in c
        and not c.endswith(".noise.seed")
        and runs[c].nunique() > 1
    ]
    keys = ["controller", *varied]
    repeated = runs.groupby(keys, sort=False).size().max() > 1
    head = [*keys, *shown, "passed"]
    lines = ["| " + " | ".join(_name(c) for c in head) + " |", "|" + "---|" * len(head)]
    for key, group in runs.groupby(keys, sort=False):
        values = list(key) if isinstance(key, tuple) else [key]
        cells = [str(v) for v in values]
        for column in shown:
            data = pd.to_numeric(group[column], errors="coerce")
            if repeated:
                cells.append(f"{_number(data.median())} ({_number(data.max())})")
            else:
                cells.append(_number(data.iloc[0]))
        cells.append(f"{int(group.passed.sum())}/{len(group)}")
        lines.append("| " + " | ".join(cells) + " |")
    note = "median (worst) over the runs of each row; " if repeated else ""
    return "\n".join(lines) + f"\n\n{note}errors in m, times in s; NaN: never within it.\n"


def _name(column: str) -> str:
    return column.removeprefix("events.")


def _number(value: float) -> str:
    return "NaN" if value is None or not math.isfinite(value) else f"{value:.3g}"


def main(argv: list[str] | None = None) -> int:
    from .figures import read_frame

    folders = [Path(a) for a in (sys.argv[1:] if argv is None else argv)]
    if not folders:
        sys.stderr.write("usage: python -m auv_study.faults CAMPAIGN_DIR [...]\n")
        return 2
    for folder in folders:
        table_file = folder / "table.csv"
        if not table_file.is_file() and (folder / "table.parquet").is_file():
            table_file = folder / "table.parquet"
        if not table_file.is_file():
            sys.stderr.write(f"auv_study.faults: error: {table_file} not found (run the sweep)\n")
            return 2
        print(f"### {folder.name}\n\n{summary(read_frame(table_file, 'campaign table'))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
