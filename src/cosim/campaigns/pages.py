"""Self-contained interactive HTML pages: plotly's library embedded once, figures as
``<div>`` elements of data, and tables sortable by a click on a header. No page loads
anything from the network.

:func:`campaign_page` is a campaign's (``sweep``: ``DIR/index.html``): the distribution of
every registered headline metric and the registered (error, cost) pair with its Pareto front
(:class:`cosim.base.plugins.MetricSet`), passed runs green and failed red, and the table of runs.
"""

from __future__ import annotations

import functools
import html
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cosim.base import plugins
from cosim.run.results import write_text

PASSED, FAILED = "#2ca02c", "#d62728"

CSS = """
body { font-family: sans-serif; margin: 2em auto; max-width: 75em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.85em; }
td, th { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: right; }
th { background: #eee; cursor: pointer; user-select: none; } td.text { text-align: left; }
tr.passed td.verdict { background: #c8f0c8; } tr.failed td.verdict { background: #f6c6c6; }
.figure { border: 1px solid #ddd; margin: 0.5em 0; }
"""

#: Sorts a table by the column of the header clicked (numbers as numbers; again: reversed).
SORT_JS = """<script>
document.querySelectorAll("table.sortable th").forEach(function (th, col) {
  th.addEventListener("click", function () {
    var body = th.closest("table").tBodies[0];
    var up = th.dataset.order !== "up"; th.dataset.order = up ? "up" : "down";
    var rows = Array.from(body.rows), key = function (r) {
      var t = r.cells[col].textContent, n = parseFloat(t); return isNaN(n) ? t : n; };
    rows.sort(function (a, b) { var x = key(a), y = key(b);
      return (x < y ? -1 : x > y ? 1 : 0) * (up ? 1 : -1); });
    rows.forEach(function (r) { body.appendChild(r); });
  });
});
</script>"""


@functools.cache
def library() -> str:
    """The plotly.js library as one ``<script>`` element (about 4.8 MB): no network."""
    from plotly.offline import get_plotlyjs

    return f'<script type="text/javascript">{get_plotlyjs()}</script>'


def div(fig: Any) -> str:
    """A plotly figure as an HTML ``<div>`` that draws itself with :func:`library`."""
    return fig.to_html(full_html=False, include_plotlyjs=False, config={"responsive": True})


def page(title: str, body: str, css: str = CSS) -> str:
    """A whole page: the library once, ``body``, the table sorter."""
    return (
        f'<!DOCTYPE html><html><head><meta charset="utf-8"><title>{html.escape(title)}'
        f"</title><style>{css}</style>{library()}</head><body>{body}{SORT_JS}</body></html>\n"
    )


def sortable_table(table: pd.DataFrame, passed: str | None = "passed") -> str:
    """``table`` as a sortable HTML table; with a ``passed`` column its rows are marked."""
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in table.columns)
    rows = []
    for _, row in table.iterrows():
        verdict = bool(row[passed]) if passed is not None and passed in table.columns else None
        cells = []
        for name, value in row.items():
            text, cls = _cell(value)
            if name == passed:
                cls = "verdict"
            cells.append(f'<td class="{cls}">{html.escape(text)}</td>')
        mark = "" if verdict is None else f' class="{"passed" if verdict else "failed"}"'
        rows.append(f"<tr{mark}>{''.join(cells)}</tr>")
    return (
        f'<table class="sortable"><thead><tr>{head}</tr></thead>'
        f"<tbody>{''.join(rows)}</tbody></table>"
    )


def _cell(value: Any) -> tuple[str, str]:
    if isinstance(value, bool | np.bool_):
        return ("yes" if value else "no"), "text"
    if isinstance(value, int | float | np.integer | np.floating):
        number = float(value)
        if not np.isfinite(number):
            return ("" if np.isnan(number) else str(number)), ""
        return f"{number:.6g}", ""
    return ("" if value is None else str(value)), "text"


def pareto(runs: pd.DataFrame, x: str, y: str) -> pd.DataFrame:
    """Runs not dominated in (``x``, ``y``), both minimized, sorted by ``x``."""
    data = runs.dropna(subset=[x, y]).sort_values([x, y])
    keep, best = [], math.inf
    for i, row in data.iterrows():
        if row[y] < best:
            keep.append(i)
            best = row[y]
    return data.loc[keep]


def campaign_page(
    table: pd.DataFrame,
    path: Path,
    title: str,
    verdict: str = "passed",
    figures: tuple[Any, ...] = (),
) -> Path:
    """Write the campaign page of ``table`` (one row per run, ``verdict`` its pass/fail
    column) to ``path``, with ``figures`` (plotly) after the registered ones."""
    body = f"<h1>{html.escape(title)}</h1>" + campaign_body(table, verdict, figures)
    write_text(path, page(title, body))
    return path


def run_rows(table: pd.DataFrame) -> pd.DataFrame:
    """A campaign table's run rows (not its baselines)."""
    return table[table.label == "run"] if "label" in table else table


def campaign_body(
    table: pd.DataFrame, verdict: str = "passed", figures: tuple[Any, ...] = ()
) -> str:
    """The HTML of a campaign (the pass count, the figures, the sortable table of runs) for
    a page that has :func:`library` and ends with :data:`SORT_JS`."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    registry = plugins.registry()
    units = registry.metric_units()
    runs = run_rows(table)
    passed = runs[verdict].astype(bool) if verdict in runs else pd.Series(True, index=runs.index)
    keys = [k for s in registry.metric_sets for k in s.histograms if k in runs]
    parts = []
    said = "runs passed" if verdict == "passed" else verdict
    parts.append(
        f"<p>{int(passed.sum())} of {len(runs)} {said} ({passed.mean():.1%}); passed runs "
        "are green, failed red.</p>"
        if len(runs)
        else "<p>no runs</p>"
    )
    if keys:
        fig = make_subplots(rows=1, cols=len(keys), subplot_titles=keys)
        for col, key in enumerate(keys, start=1):
            values = pd.to_numeric(runs[key], errors="coerce")
            for ok, colour, name in ((True, PASSED, "passed"), (False, FAILED, "failed")):
                chosen = values[(passed == ok) & np.isfinite(values)]
                fig.add_trace(
                    go.Histogram(x=chosen.to_numpy(), name=name, marker_color=colour,
                                 legendgroup=name, showlegend=col == 1, opacity=0.85),
                    row=1, col=col,
                )  # fmt: skip
            fig.update_xaxes(title_text=f"{key} [{units.get(key, '1')}]", row=1, col=col)
        fig.update_layout(barmode="stack", height=380, title="metric distributions")
        parts.append(f'<div class="figure">{div(fig)}</div>')
    pair = next(
        (s.pareto for s in registry.metric_sets if s.pareto and all(k in runs for k in s.pareto)),
        None,
    )
    if pair is not None and len(runs):
        x, y = pair
        fig = go.Figure()
        hover = runs.run_id if "run_id" in runs else None
        for ok, colour, name in ((True, PASSED, "passed"), (False, FAILED, "failed")):
            chosen = runs[passed == ok]
            fig.add_trace(
                go.Scatter(x=chosen[x], y=chosen[y], mode="markers", name=name,
                           marker={"color": colour, "size": 7},
                           text=None if hover is None else hover[passed == ok]),
            )  # fmt: skip
        front = pareto(runs, x, y)
        fig.add_trace(
            go.Scatter(x=front[x], y=front[y], mode="lines", name="Pareto front",
                       line={"color": "black", "width": 1.5}),
        )  # fmt: skip
        fig.update_layout(
            title="Pareto front",
            height=460,
            xaxis_title=f"{x} [{units.get(x, '1')}]",
            yaxis_title=f"{y} [{units.get(y, '1')}]",
        )
        parts.append(f'<div class="figure">{div(fig)}</div>')
    parts += [f'<div class="figure">{div(fig)}</div>' for fig in figures]
    parts.append("<h3>Runs</h3><p>Click a header to sort.</p>" + sortable_table(table, verdict))
    return "".join(parts)
