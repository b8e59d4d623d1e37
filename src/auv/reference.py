"""Reference trajectories of Section 5: the helix, the broken line, timed waypoints, tables.

Each trajectory maps time t [s] to ``(eta_d, q_d)``: ``eta_d = [x_d, y_d, z_d, psi_d]``
[m, m, m, rad] with a continuous heading, and ``q_d = [u_d, w_d, r_d]`` [m/s, m/s, rad/s],
the body-frame velocities that move a sway-free vehicle along it.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from .angles import wrap_angle

REFERENCE_COLUMNS = ("x_d", "y_d", "z_d", "psi_d", "u_d", "w_d", "r_d")


class Trajectory(Protocol):
    """Anything that gives the reference pose and velocity at a time."""

    def __call__(self, t: float) -> tuple[float, ...]:
        """``[x_d, y_d, z_d, psi_d, u_d, w_d, r_d]`` at time ``t`` [s]."""
        ...


@dataclass(frozen=True)
class Helix:
    """Section 5.2: ``x = R sin(w t)``, ``y = -R cos(w t)``, ``z = c t``, ``psi = w t``."""

    radius: float = 1.0
    omega: float = 0.5
    climb_rate: float = 0.2

    def __call__(self, t: float) -> tuple[float, ...]:
        """Reference at ``t`` [s]."""
        a = self.omega * t
        return (
            self.radius * math.sin(a),
            -self.radius * math.cos(a),
            self.climb_rate * t,
            a,
            self.radius * self.omega,
            self.climb_rate,
            self.omega,
        )


class Waypoints:
    """Piecewise-linear path through timed waypoints ``(t_i, x_i, y_i, z_i)``.

    Segment i holds on ``[t_i, t_{i+1})`` and the last segment's velocity continues after the
    last waypoint. The heading is that of the horizontal velocity (``atan2``), made
    continuous across segments (the smallest turn); a segment without horizontal motion keeps
    the previous heading. ``r_d = 0`` on every segment.
    """

    def __init__(self, points: NDArray[np.float64]) -> None:
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 4 or pts.shape[0] < 2:
            raise ValueError("waypoints need at least two rows of (t, x, y, z)")
        if not np.all(np.isfinite(pts)):
            raise ValueError("waypoints must be finite numbers")
        if np.any(np.diff(pts[:, 0]) <= 0.0):
            raise ValueError("waypoint times must increase strictly")
        self.points = pts
        self.velocity = np.diff(pts[:, 1:], axis=0) / np.diff(pts[:, 0])[:, None]
        headings = []
        previous = 0.0
        for vx, vy, _ in self.velocity:
            if math.hypot(vx, vy) > 1e-12:
                raw = math.atan2(vy, vx)
                previous = previous + wrap_angle(raw - previous)
            headings.append(previous)
        self.heading = np.array(headings)
        # per segment, as plain floats: start time, start point, velocity, heading, speed
        self._times = pts[:, 0].tolist()
        self._segments = [
            (t0, x0, y0, z0, vx, vy, vz, psi, math.hypot(vx, vy))
            for (t0, x0, y0, z0), (vx, vy, vz), psi in zip(
                pts[:-1].tolist(), self.velocity.tolist(), headings
            )
        ]

    def __call__(self, t: float) -> tuple[float, ...]:
        """Reference at ``t`` [s]."""
        i = bisect.bisect_right(self._times, t) - 1
        i = min(max(i, 0), len(self._segments) - 1)
        t0, x0, y0, z0, vx, vy, vz, psi, speed = self._segments[i]
        dt = t - t0
        return (x0 + vx * dt, y0 + vy * dt, z0 + vz * dt, psi, speed, vz, 0.0)


#: Section 5.1: the broken line, as timed waypoints (0.3 m/s per axis, corners at 10 s, 20 s).
BROKEN_LINE_POINTS = np.array(
    [[0.0, 3.0, 0.0, 0.0], [10.0, 6.0, 3.0, 3.0], [20.0, 9.0, 3.0, 3.0], [30.0, 12.0, 6.0, 6.0]]
)


def broken_line() -> Waypoints:
    """The broken line of Section 5.1."""
    return Waypoints(BROKEN_LINE_POINTS)


def parse_waypoints(text: str) -> NDArray[np.float64]:
    """Parse ``"t x y z; t x y z; ..."`` (commas or blanks between numbers)."""
    rows = [row.replace(",", " ").split() for row in text.split(";") if row.strip()]
    try:
        return np.array([[float(v) for v in row] for row in rows], dtype=float)
    except ValueError as exc:
        raise ValueError(f"waypoints: {exc}") from None


#: The largest reference table read (a CSV of a day at 100 Hz is about 60 MiB).
MAX_TABLE_BYTES = 256 * 2**20


class Table:
    """Reference read from a CSV table, linearly interpolated, held beyond its ends.

    The file has a header with ``time`` and the columns ``x_d y_d z_d psi_d u_d w_d r_d``.
    """

    def __init__(self, path: str | Path) -> None:
        path = Path(path)
        try:
            if not path.is_file():
                raise ValueError(f"reference table {path} is not a regular file")
            if path.stat().st_size > MAX_TABLE_BYTES:
                raise ValueError(
                    f"reference table {path} is larger than {MAX_TABLE_BYTES // 2**20} MiB"
                )
            data = np.genfromtxt(path, delimiter=",", names=True, dtype=float)
        except OSError as exc:
            raise ValueError(
                f"reference table {path}: {exc.strerror or 'cannot be read'}"
            ) from None
        except ValueError as exc:  # never echo the file's content (it may be anything)
            known = str(exc).startswith("reference table")
            raise ValueError(
                str(exc) if known else f"reference table {path} is not a CSV of numbers"
            ) from None
        names = data.dtype.names or ()
        missing = [c for c in ("time", *REFERENCE_COLUMNS) if c not in names]
        if missing:
            raise ValueError(f"reference table {path} lacks columns {', '.join(missing)}")
        self.time = np.atleast_1d(data["time"])
        self.values = np.column_stack([np.atleast_1d(data[c]) for c in REFERENCE_COLUMNS])
        if len(self.time) < 2 or np.any(np.diff(self.time) <= 0.0):
            raise ValueError(f"reference table {path}: time must increase, two rows at least")
        if not np.all(np.isfinite(self.values)):
            raise ValueError(f"reference table {path} has non-finite values")

    def __call__(self, t: float) -> tuple[float, ...]:
        """Reference at ``t`` [s]."""
        return tuple([float(np.interp(t, self.time, col)) for col in self.values.T])
