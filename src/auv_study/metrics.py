"""Tracking metrics computed from a result table (the CSV columns of ``python -m cosim run``).

Usage: ``python -m auv_study.metrics RESULT.csv [...]`` prints one line per file.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pandas as pd

from auv.angles import wrap_angles


def position_error(df: pd.DataFrame) -> np.ndarray:
    """3-D Euclidean norm of (x, y, z) - (x_d, y_d, z_d) [m], per row."""
    return np.sqrt((df.x - df.x_d) ** 2 + (df.y - df.y_d) ** 2 + (df.z - df.z_d) ** 2).to_numpy()


def heading_error(df: pd.DataFrame) -> np.ndarray:
    """psi - psi_d wrapped to (-pi, pi] [rad] (:func:`auv.angles.wrap_angles`), per row."""
    return wrap_angles((df.psi - df.psi_d).to_numpy())


def tracking_summary(df: pd.DataFrame, last: float = 10.0) -> dict[str, float]:
    """Final and RMS position error over the run, and the max over the last ``last`` s [m]."""
    err = position_error(df)
    tail = df.time.to_numpy() >= df.time.iloc[-1] - last
    return {
        "final_position_error": float(err[-1]),
        "rms_position_error": float(np.sqrt(np.mean(err**2))),
        "max_position_error_last": float(err[tail].max()),
        "final_heading_error": float(abs(heading_error(df)[-1])),
    }


THRUSTERS = ("T1", "T2", "T3", "T4")
COMMANDS = ("u_c", "w_c", "r_c")
_COMMAND_UNITS = {"u_c": "m/s", "w_c": "m/s", "r_c": "rad/s"}
#: Every key :func:`metrics` returns, in order, with its unit (docs/metrics.md explains each).
UNITS: dict[str, str] = {
    **{
        key: unit
        for name, u in _COMMAND_UNITS.items()
        for key, unit in ((f"peak_{name}", u), (f"t_peak_{name}", "s"), (f"peak_{name}_start", u))
    },
    **{f"peak_{name}{end}": "1" for name in THRUSTERS for end in ("", "_start", "_window")},
    "fraction_over_limit": "1",
    "max_position_error": "m",
    "rms_position_error": "m",
    "rms_position_error_after": "m",
    "max_position_error_after": "m",
    "max_position_error_last": "m",
    "final_position_error": "m",
    "final_heading_error": "rad",
    "settling_time": "s",
    "chattering_index": "1/s",
    "control_effort": "s",
    "recovery_time": "s",
}
KEYS = tuple(UNITS)
#: The keyword arguments of :func:`metrics` a scenario's ``[metrics]`` table may set.
OPTIONS: dict[str, str] = {
    "after": "finite",
    "start": "finite",
    "tol": "positive",
    "last": "positive",
    "event_time": "finite",
    "within": "positive",
}


def settling_time(time: np.ndarray, err: np.ndarray, tol: float = 0.1) -> float:
    """First time after which ``err`` stays below ``tol`` (NaN if it never does)."""
    above = np.flatnonzero(err >= tol)
    if len(above) == 0:
        return float(time[0])
    if above[-1] == len(err) - 1:
        return math.nan
    return float(time[above[-1] + 1])


def _peak(values: np.ndarray) -> float:
    """The largest of ``values`` (NaN if there are none: a window the rows miss)."""
    return float(values.max()) if len(values) else math.nan


def recovery_time(time: np.ndarray, err: np.ndarray, event_time: float, within: float) -> float:
    """Time from ``event_time`` until ``err`` stays below ``within`` for the rest of the
    run: 0 if it never leaves, NaN if it never comes back (or there is no event)."""
    if not math.isfinite(event_time):
        return math.nan
    after = time >= event_time - 1e-9
    if not after.any():
        return math.nan
    settled = settling_time(time[after], err[after], within)
    return settled - float(time[after][0]) if math.isfinite(settled) else math.nan


def metrics(
    df: pd.DataFrame,
    after: float = 20.0,
    start: float = 1.0,
    window: tuple[float, float] = (9.5, 11.0),
    tol: float = 0.1,
    last: float = 10.0,
    event_time: float = math.nan,
    within: float = 0.5,
) -> dict[str, float]:
    """The comparison metrics of one run, from its result table.

    ``after`` [s]: RMS and max position error are taken over t >= after; ``start`` [s]: the
    "at the start" peaks are over t <= start; ``window`` [s]: the corner window of the broken
    line for the thrust peaks; ``tol`` [m]: the settling tolerance; ``last`` [s]: the final
    stretch of ``max_position_error_last``; ``event_time`` [s] and ``within`` [m]: the
    recovery after an event (set by a criterion tied to it, :mod:`cosim.campaigns.criteria`). Keys
    are listed in ``docs/metrics.md``.
    """
    t = df.time.to_numpy()
    err = position_error(df)
    out: dict[str, float] = {}
    early = t <= start
    for name in COMMANDS:
        values = np.abs(df[name].to_numpy())
        k = int(np.argmax(values))
        out[f"peak_{name}"] = float(values[k])
        out[f"t_peak_{name}"] = float(t[k])
        out[f"peak_{name}_start"] = _peak(values[early])
    thrust = np.abs(df[list(THRUSTERS)].to_numpy())
    in_window = (t >= window[0]) & (t <= window[1])
    for i, name in enumerate(THRUSTERS):
        out[f"peak_{name}"] = float(thrust[:, i].max())
        out[f"peak_{name}_start"] = _peak(thrust[early, i])
        out[f"peak_{name}_window"] = _peak(thrust[in_window, i])
    over = (thrust > 1.0).any(axis=1)
    duration = float(t[-1] - t[0])
    out["fraction_over_limit"] = float(np.mean(over))
    out["max_position_error"] = float(err.max())
    out["rms_position_error"] = float(np.sqrt(np.mean(err**2)))
    tail = err[t >= after]  # empty if the run ends before ``after``: NaN
    out["rms_position_error_after"] = float(np.sqrt(np.mean(tail**2))) if len(tail) else math.nan
    out["max_position_error_after"] = float(tail.max()) if len(tail) else math.nan
    out["max_position_error_last"] = float(err[t >= t[-1] - last].max())
    out["final_position_error"] = float(err[-1])
    out["final_heading_error"] = float(abs(heading_error(df)[-1]))
    out["settling_time"] = settling_time(t, err, tol)
    raw = df[list(THRUSTERS)].to_numpy()
    out["chattering_index"] = float(np.abs(np.diff(raw, axis=0)).sum() / duration)
    effort = thrust.sum(axis=1)
    out["control_effort"] = float(np.sum(0.5 * (effort[1:] + effort[:-1]) * np.diff(t)))
    out["recovery_time"] = recovery_time(t, err, event_time, within)
    return out


def main(argv: list[str] | None = None) -> int:
    """Print the summary of each CSV given on the command line."""
    from pathlib import Path

    from .figures import read_frame

    files = sys.argv[1:] if argv is None else argv
    print(f"{'file':40s} {'final [m]':>10s} {'RMS [m]':>10s} {'max last 10 s [m]':>18s}")
    for name in files:
        s = tracking_summary(read_frame(Path(name), "CSV"))
        print(
            f"{name:40s} {s['final_position_error']:10.4f} {s['rms_position_error']:10.4f} "
            f"{s['max_position_error_last']:18.4f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
