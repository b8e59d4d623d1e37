"""Interactive figures for the HTML pages (plotly), offline: the library is embedded once
per page (:func:`cosim.campaigns.pages.library`), each figure is a ``<div>`` of data.

The time series are the PNG figures' (errors, velocities, thrust demands with the ±1
limits), zoomable with hover and the run's events marked; the 3-D trajectory rotates. A
trace keeps, of every one of :data:`BUCKETS` equal slices of the run, its smallest and its
largest value: at most ``2 * BUCKETS`` points, every peak kept, which costs nothing
visible at a page's width. Numbers travel as float32 typed arrays.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from auv.angles import wrap_angles
from cosim.campaigns.pages import div

from .figures import events_of

#: Slices of a run per trace (each gives its minimum and maximum).
BUCKETS = 400
#: The paper's styles: backstepping blue dotted, the hybrid red solid.
STYLES = {"backstepping": ("#1f77b4", "dot"), "hybrid": ("#d62728", "solid")}
OTHERS = ("#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#7f7f7f")


def decimated(t: np.ndarray, y: np.ndarray, buckets: int = BUCKETS) -> tuple[np.ndarray, ...]:
    """``(t, y)`` cut to the minimum and the maximum of each of ``buckets`` slices, in
    time order (all of it when it is that short already)."""
    n = len(t)
    if n <= 2 * buckets:
        return t.astype(np.float32), y.astype(np.float32)
    edges = np.linspace(0, n, buckets + 1).astype(int)
    keep = {0, n - 1}
    for lo, hi in zip(edges[:-1], edges[1:]):
        part = y[lo:hi]
        finite = np.isfinite(part)
        if finite.any():
            idx = np.flatnonzero(finite)
            keep.add(lo + int(idx[np.argmin(part[finite])]))
            keep.add(lo + int(idx[np.argmax(part[finite])]))
    chosen = np.array(sorted(keep))
    return t[chosen].astype(np.float32), y[chosen].astype(np.float32)


def _style(label: str, i: int) -> dict:
    colour, dash = STYLES.get(label, (OTHERS[i % len(OTHERS)], "solid"))
    return {"color": colour, "dash": dash, "width": 1.4}


def _mark_events(fig: go.Figure, runs: dict[str, pd.DataFrame]) -> None:
    for (name, at), until in events_of(runs).items():
        fig.add_vline(x=at, line={"color": "black", "dash": "dashdot", "width": 1})
        if until is not None:
            fig.add_vrect(x0=at, x1=until, fillcolor="gold", opacity=0.15, line_width=0)
        fig.add_annotation(
            x=at, y=1.0, yref="paper", text=name, showarrow=False, textangle=-90,
            xanchor="right", yanchor="top", font={"size": 10},
        )  # fmt: skip


def _series(
    runs: dict[str, pd.DataFrame], rows: list[tuple[str, list[tuple[str, str]]]], title: str
) -> go.Figure:
    """Stacked time series: ``rows`` of (y label, [(column or expression, suffix)])."""
    fig = make_subplots(rows=len(rows), cols=1, shared_xaxes=True, vertical_spacing=0.03)
    for i, (label, df) in enumerate(runs.items()):
        t = df.time.to_numpy()
        for r, (_ylabel, signals) in enumerate(rows, start=1):
            for column, suffix in signals:
                x, y = decimated(t, _values(df, column))
                fig.add_trace(
                    go.Scatter(
                        x=x, y=y, mode="lines", name=f"{label}{suffix}", legendgroup=label,
                        showlegend=r == 1 and suffix == signals[0][1],
                        line=_style(label, i) | ({"width": 0.8} if suffix else {}),
                        opacity=0.6 if suffix == " actual" else 1.0,
                        hovertemplate=f"{column}{suffix}<br>t = %{{x:.2f}} s<br>%{{y:.4g}}"
                        "<extra>" + label + "</extra>",
                    ),
                    row=r, col=1,
                )  # fmt: skip
    for r, (ylabel, _) in enumerate(rows, start=1):
        fig.update_yaxes(title_text=ylabel, row=r, col=1)
    fig.update_xaxes(title_text="time [s]", row=len(rows), col=1)
    fig.update_layout(title=title, height=170 * len(rows) + 120, hovermode="x unified",
                      margin={"l": 70, "r": 20, "t": 60, "b": 50})  # fmt: skip
    _mark_events(fig, runs)
    return fig


def _values(df: pd.DataFrame, column: str) -> np.ndarray:
    if column.startswith("e_") and column[2:] in ("x", "y", "z", "psi"):
        name = column[2:]
        diff = df[name].to_numpy() - df[f"{name}_d"].to_numpy()
        return wrap_angles(diff) if name == "psi" else diff
    return df[column].to_numpy()


def errors(runs: dict[str, pd.DataFrame], title: str) -> go.Figure:
    """Tracking errors x - x_d, y - y_d, z - z_d and wrapped psi - psi_d."""
    rows = [
        ("e_x [m]", [("e_x", "")]),
        ("e_y [m]", [("e_y", "")]),
        ("e_z [m]", [("e_z", "")]),
        ("e_psi [rad]", [("e_psi", "")]),
    ]
    return _series(runs, rows, f"{title}: tracking errors")


def velocities(runs: dict[str, pd.DataFrame], title: str) -> go.Figure:
    """Commanded and actual u, w, r."""
    rows = [
        (f"{v} [{u}]", [(f"{v}_c", " commanded"), (v, " actual")])
        for v, u in (("u", "m/s"), ("w", "m/s"), ("r", "rad/s"))
    ]
    return _series(runs, rows, f"{title}: velocities")


def thrusters(runs: dict[str, pd.DataFrame], title: str) -> go.Figure:
    """The four normalized thrust demands with the ±1 limits."""
    rows = [(f"{n} [1]", [(n, "")]) for n in ("T1", "T2", "T3", "T4")]
    fig = _series(runs, rows, f"{title}: normalized thruster commands (demanded)")
    for r in range(1, 5):
        for limit in (-1.0, 1.0):
            fig.add_hline(y=limit, line={"color": "black", "dash": "dash", "width": 0.8},
                          row=r, col=1)  # fmt: skip
    fig.add_trace(
        go.Scatter(x=[None], y=[None], mode="lines", name="±1 limit",
                   line={"color": "black", "dash": "dash", "width": 0.8}),
        row=1, col=1,
    )  # fmt: skip
    return fig


def trajectory(runs: dict[str, pd.DataFrame], title: str) -> go.Figure:
    """The 3-D paths with the reference, rotatable."""
    first = next(iter(runs.values()))
    step = max(1, len(first) // (4 * BUCKETS))
    fig = go.Figure()
    fig.add_trace(
        go.Scatter3d(
            x=first.x_d.to_numpy()[::step].astype(np.float32),
            y=first.y_d.to_numpy()[::step].astype(np.float32),
            z=first.z_d.to_numpy()[::step].astype(np.float32),
            mode="lines", name="reference", line={"color": "black", "dash": "dash", "width": 3},
        )
    )  # fmt: skip
    for i, (label, df) in enumerate(runs.items()):
        style = _style(label, i)
        fig.add_trace(
            go.Scatter3d(
                x=df.x.to_numpy()[::step].astype(np.float32),
                y=df.y.to_numpy()[::step].astype(np.float32),
                z=df.z.to_numpy()[::step].astype(np.float32),
                mode="lines", name=label,
                line={"color": style["color"], "width": 4,
                      "dash": "dot" if style["dash"] == "dot" else "solid"},
            )
        )  # fmt: skip
    fig.update_layout(
        title=f"{title}: trajectory",
        height=560,
        scene={"xaxis_title": "x [m]", "yaxis_title": "y [m]", "zaxis_title": "z [m]"},
        margin={"l": 0, "r": 0, "t": 50, "b": 0},
    )
    return fig


FIGURES = (trajectory, errors, velocities, thrusters)


def all_divs(runs: dict[str, pd.DataFrame], title: str) -> str:
    """The four interactive figures of ``runs`` as HTML."""
    return "".join(f'<div class="figure">{div(make(runs, title))}</div>' for make in FIGURES)
