"""The comparison figures (Figs 5-12 of the paper) from result tables, as PNG files.

Each function takes ``{label: DataFrame}`` (the CSVs of ``python -m cosim run``) and a path.
Backstepping is drawn blue dotted and the hybrid red solid, as in the paper.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from auv.angles import wrap_angles
from cosim.base import files
from cosim.base.errors import InputError
from cosim.tools.plots import plt, save_figure

STYLES = {
    "backstepping": dict(color="tab:blue", linestyle=":", linewidth=1.6),
    "hybrid": dict(color="tab:red", linestyle="-", linewidth=1.3),
}
OTHERS = ["tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:gray"]


def style(label: str, index: int) -> dict:
    """Line style of a controller: the paper's for its two, distinct colours otherwise."""
    return STYLES.get(label, dict(color=OTHERS[index % len(OTHERS)], linestyle="-", linewidth=1.1))


#: The columns of a run the figures (and the animation) read: the contract's recorded
#: signals, whichever plant played the role.
COLUMNS = (
    *("time", "x", "y", "z", "psi", "u", "w", "r"),
    *("x_d", "y_d", "z_d", "psi_d", "u_c", "w_c", "r_c"),
    *("T1", "T2", "T3", "T4"),
)


def read_frame(path: Path, what: str = "run") -> pd.DataFrame:
    """A CSV or Parquet table a user names, read with the bound of a result
    (:mod:`cosim.base.files`); a CSV whose last line is cut, or that pandas cannot read, is an
    :class:`InputError`."""
    path = Path(path)
    if path.suffix == ".parquet":
        files.checked(path, "result", what)
        try:
            return pd.read_parquet(path)
        except (OSError, ValueError) as exc:
            raise InputError(f"{what} {path} cannot be read: {exc}") from None
    with files.open_bounded(path, "result", what) as handle:
        try:
            table = pd.read_csv(handle)
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            raise InputError(f"{what} {path} cannot be read as CSV: {exc}") from None
        if not files.ends_a_line(handle):
            raise InputError(f"{what} {path} is cut mid-row (its last line has no end)")
    return table


def read_sidecar(path: Path) -> dict:
    """The sidecar ``name.json`` of a run's file, or ``{}`` if it is missing or not a JSON
    object (read with a text file's bound)."""
    sidecar = Path(path).with_suffix(".json")
    if not sidecar.exists():
        return {}
    try:
        found = json.loads(files.read_text(sidecar, "text", "sidecar"))
    except (ValueError, RecursionError):
        return {}
    return found if isinstance(found, dict) else {}


def read_run(path: Path) -> pd.DataFrame:
    """A run's CSV (or Parquet file), with the events its sidecar lists in
    ``attrs["events"]`` (the figures mark them on the time axis). A file that is not there,
    cannot be read, is cut, has fewer than two rows or lacks a column of :data:`COLUMNS`,
    or not as numbers, is an :class:`InputError`."""
    path = Path(path)
    table = read_frame(path)
    missing = [c for c in COLUMNS if c not in table.columns]
    if missing:
        raise InputError(
            f"{path} lacks the column{'s' if len(missing) > 1 else ''} "
            f"{', '.join(missing[:6])}{' ...' if len(missing) > 6 else ''} of a run of the "
            "AUV contract (python -m cosim run writes them)"
        )
    bad = [c for c in COLUMNS if not pd.api.types.is_numeric_dtype(table[c])]
    if bad or table[list(COLUMNS)].isna().to_numpy().any():
        column = bad[0] if bad else next(c for c in COLUMNS if table[c].isna().any())
        raise InputError(f"{path}: column {column} has empty or non-numeric cells")
    if len(table) < 2:
        raise InputError(
            f"{path} has {len(table)} row{'s' * (len(table) != 1)}: a run has two or more"
        )
    sidecar = read_sidecar(path)
    table.attrs["events"] = sidecar.get("events", [])
    table.attrs["controller"] = sidecar.get("controller")
    return table


def events_of(runs: dict[str, pd.DataFrame]) -> dict[tuple[str, float], float | None]:
    """The events the runs' sidecars list (:func:`read_run`), one per name and time: the
    time each was restored at, or None."""
    seen: dict[tuple[str, float], float | None] = {}
    for df in runs.values():
        for e in df.attrs.get("events", []):
            if isinstance(e, dict) and isinstance(e.get("applied_at"), int | float):
                until = e.get("restored_at")
                seen.setdefault(
                    (str(e.get("name", "")), float(e["applied_at"])),
                    float(until) if isinstance(until, int | float) else None,
                )
    return seen


def mark_events(axes, runs: dict[str, pd.DataFrame]) -> None:
    """A line at each event of the runs (one per name and time), its window shaded."""
    seen = events_of(runs)
    for ax in axes:
        for (_name, at), until in seen.items():
            ax.axvline(at, color="black", linewidth=0.9, linestyle="-.", alpha=0.7)
            if isinstance(until, int | float):
                ax.axvspan(at, float(until), color="gold", alpha=0.15)
    names: dict[float, list[str]] = {}
    for name, at in seen:
        names.setdefault(at, []).append(name)
    for at, listed in names.items():  # one label per time: events together read together
        axes[0].annotate(
            ", ".join(listed),
            (at, 1.0),
            xycoords=("data", "axes fraction"),
            fontsize=7,
            rotation=90,
            va="top",
            ha="right",
        )


def trajectory(runs: dict[str, pd.DataFrame], path: Path, title: str = "") -> Path:
    """3-D path of each run with the reference (Figs 5 and 9)."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    first = next(iter(runs.values()))
    ax.plot(
        first.x_d,
        first.y_d,
        first.z_d,
        color="black",
        linestyle="--",
        linewidth=1.0,
        label="reference",
    )
    for i, (label, df) in enumerate(runs.items()):
        ax.plot(df.x, df.y, df.z, label=label, **style(label, i))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(title or "trajectory")
    ax.legend()
    return save_figure(fig, path)


def errors(runs: dict[str, pd.DataFrame], path: Path, title: str = "") -> Path:
    """Tracking errors x - x_d, y - y_d, z - z_d, wrapped psi - psi_d (Figs 6 and 10)."""
    fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    labels = [
        ("x", "x_d", "e_x [m]"),
        ("y", "y_d", "e_y [m]"),
        ("z", "z_d", "e_z [m]"),
        ("psi", "psi_d", "e_psi [rad]"),
    ]
    for i, (label, df) in enumerate(runs.items()):
        for ax, (a, b, name) in zip(axes, labels):
            diff = (df[a] - df[b]).to_numpy()
            if a == "psi":
                diff = wrap_angles(diff)
            ax.plot(df.time, diff, label=label, **style(label, i))
            ax.set_ylabel(name)
    axes[0].set_title(title or "tracking errors")
    axes[0].legend()
    axes[-1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    mark_events(axes, runs)
    return save_figure(fig, path)


def velocities(runs: dict[str, pd.DataFrame], path: Path, title: str = "") -> Path:
    """Commanded (thick) and actual (thin) u, w, r (Figs 7 and 11)."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    rows = [("u_c", "u", "u [m/s]"), ("w_c", "w", "w [m/s]"), ("r_c", "r", "r [rad/s]")]
    for i, (label, df) in enumerate(runs.items()):
        st = style(label, i)
        for ax, (cmd, actual, name) in zip(axes, rows):
            ax.plot(df.time, df[cmd], label=f"{label} commanded", **st)
            ax.plot(
                df.time,
                df[actual],
                color=st["color"],
                linewidth=0.7,
                alpha=0.6,
                label=f"{label} actual",
            )
            ax.set_ylabel(name)
    axes[0].set_title(title or "velocities")
    axes[0].legend(fontsize="small", ncol=2)
    axes[-1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    mark_events(axes, runs)
    return save_figure(fig, path)


def thrusters(runs: dict[str, pd.DataFrame], path: Path, title: str = "") -> Path:
    """Demanded normalized thruster commands T1..T4 with the +-1 limits (Figs 8 and 12)."""
    fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    for i, (label, df) in enumerate(runs.items()):
        for ax, name in zip(axes, ("T1", "T2", "T3", "T4")):
            ax.plot(df.time, df[name], label=label, **style(label, i))
    for ax, name in zip(axes, ("T1", "T2", "T3", "T4")):
        for limit in (-1.0, 1.0):
            ax.axhline(
                limit,
                color="black",
                linewidth=0.8,
                linestyle="--",
                label="±1 limit" if limit > 0 else None,
            )
        ax.set_ylabel(f"{name} [1]")
        ax.grid(alpha=0.3)
    axes[0].set_title(title or "normalized thruster commands (demanded)")
    axes[0].legend()
    axes[-1].set_xlabel("time [s]")
    mark_events(axes, runs)
    return save_figure(fig, path)


FIGURES = {
    "trajectory.png": trajectory,
    "errors.png": errors,
    "velocities.png": velocities,
    "thrusters.png": thrusters,
}


def all_figures(runs: dict[str, pd.DataFrame], folder: Path, title: str = "") -> list[Path]:
    """Write the four figures into ``folder``."""
    return [make(runs, Path(folder) / name, title) for name, make in FIGURES.items()]
