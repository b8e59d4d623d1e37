"""Tracking metrics computed from a result table (the CSV columns of ``python -m cosim run``).

Usage: ``python -m auv.metrics RESULT.csv [...]`` prints one line per file.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pandas as pd


def position_error(df: pd.DataFrame) -> np.ndarray:
    """3-D Euclidean norm of (x, y, z) - (x_d, y_d, z_d) [m], per row."""
    return np.sqrt((df.x - df.x_d) ** 2 + (df.y - df.y_d) ** 2 + (df.z - df.z_d) ** 2).to_numpy()


def heading_error(df: pd.DataFrame) -> np.ndarray:
    """psi - psi_d wrapped to [-pi, pi) [rad], per row."""
    return np.remainder((df.psi - df.psi_d).to_numpy() + math.pi, 2 * math.pi) - math.pi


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


def main(argv: list[str] | None = None) -> int:
    """Print the summary of each CSV given on the command line."""
    files = sys.argv[1:] if argv is None else argv
    print(f"{'file':40s} {'final [m]':>10s} {'RMS [m]':>10s} {'max last 10 s [m]':>18s}")
    for name in files:
        s = tracking_summary(pd.read_csv(name))
        print(f"{name:40s} {s['final_position_error']:10.4f} {s['rms_position_error']:10.4f} "
              f"{s['max_position_error_last']:18.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
