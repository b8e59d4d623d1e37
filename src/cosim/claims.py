"""The numeric claims of Section 5 of the paper, and how each is judged from our metrics.

Each claim names a metric of :func:`auv.metrics.metrics` on one scenario and the paper's
bounds for plain backstepping and for the hybrid. The mark is computed, never chosen:

* *reproduced*: both of our values meet the paper's bounds;
* *direction only*: they do not, but the hybrid's value is at most half the backstepping one
  (the effect is there, smaller than in the paper);
* *not reproduced*: otherwise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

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
    Claim("C1", "broken-line", "peak commanded surge speed u_c at the start (t <= 1 s) [m/s]",
          _key("peak_u_c_start"), "> 5", "< 2", lambda v: v > 5, lambda v: v < 2),
    Claim("C2", "broken-line", "peak demanded thrust T1 near the corner (9.5 s <= t <= 11 s)",
          _key("peak_T1_window"), "> 10", "< 1", lambda v: v > 10, lambda v: v < 1),
    Claim("C3", "helix", "peak commanded heave speed w_c at the start (t <= 1 s) [m/s]",
          _key("peak_w_c_start"), "> 0.8", "< 0.2", lambda v: v > 0.8, lambda v: v < 0.2),
    Claim("C4", "helix", "peak demanded thrust T3 at the start (t <= 1 s)",
          _key("peak_T3_start"), "≈ 3", "< 0.5", lambda v: 2.5 <= v <= 3.5, lambda v: v < 0.5),
    Claim("C5a", "broken-line", "peak demanded thrust, any thruster, whole run",
          peak_thrust, "> 1", "<= 1", lambda v: v > 1, lambda v: v <= 1),
    Claim("C5b", "helix", "peak demanded thrust, any thruster, whole run",
          peak_thrust, "> 1", "<= 1", lambda v: v > 1, lambda v: v <= 1),
)


def evaluate(metrics: dict[str, dict[str, dict[str, float]]]) -> list[dict]:
    """Rows of the claims table from ``metrics[scenario][controller]``."""
    rows = []
    for c in CLAIMS:
        bs = c.metric(metrics[c.scenario]["backstepping"])
        hy = c.metric(metrics[c.scenario]["hybrid"])
        rows.append(dict(id=c.id, scenario=c.scenario, text=c.text,
                         paper=f"{c.paper_backstepping} / {c.paper_hybrid}",
                         backstepping=bs, hybrid=hy, mark=c.mark(bs, hy)))
    return rows


def markdown(rows: list[dict]) -> str:
    """The claims table in Markdown, numbers to 3 significant digits."""
    lines = ["| claim | scenario | quantity | paper: backstepping / hybrid | ours: backstepping"
             " | ours: hybrid | mark |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['id']} | {r['scenario']} | {r['text']} | {r['paper']} | "
                     f"{r['backstepping']:.3g} | {r['hybrid']:.3g} | {r['mark']} |")
    return "\n".join(lines)


def table_in(text: str) -> str:
    """The generated table between the markers of a document."""
    start = text.index(TABLE_START) + len(TABLE_START)
    return text[start:text.index(TABLE_END)].strip()


def measure(out, progress=None) -> dict[str, dict[str, dict[str, float]]]:
    """Run backstepping and hybrid on both paper scenarios into ``out``; their metrics."""
    from pathlib import Path

    from auv.metrics import metrics

    from .compare import PAPER, run_all

    found = {}
    for scenario in sorted({c.scenario for c in CLAIMS}):
        runs = run_all(scenario, PAPER, Path(out) / scenario, progress)
        found[scenario] = {ctrl: metrics(df) for ctrl, df in runs.items()}
    return found


def main(argv: list[str] | None = None) -> int:
    """``python -m cosim.claims [--write DOC] [--out DIR]``: measure and print the table."""
    import argparse
    import tempfile
    from pathlib import Path

    from .results import write_text

    parser = argparse.ArgumentParser(prog="python -m cosim.claims", description=main.__doc__)
    parser.add_argument("--write", type=Path, help="replace the table between the markers")
    parser.add_argument("--out", type=Path, help="keep the runs' CSVs here")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        table = markdown(evaluate(measure(args.out or Path(tmp))))
    print(table)
    if args.write:
        text = args.write.read_text()
        if TABLE_START not in text or TABLE_END not in text:
            raise SystemExit(f"{args.write} has no {TABLE_START} ... {TABLE_END} markers")
        old = table_in(text)
        write_text(args.write, text.replace(old, table, 1) if old else text.replace(
            TABLE_START, f"{TABLE_START}\n{table}", 1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
