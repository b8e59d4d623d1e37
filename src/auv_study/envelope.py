"""The current envelope: the largest steady current each mission can be held in.

    python -m auv_study.envelope        # the Markdown table of docs/paper-notes.md, section 10.1

Holding a path exactly in a constant current ``V_c`` takes the water-relative motion of
:func:`auv.current.feedforward_demand`; the thrusters give at most ``|T_i| <= 1``. For each
shipped mission (its reference read from its scenario) and current speed, the demand is
taken at the worst of 72 directions and the worst instant; the corners of waypoint paths
(a heading that jumps, beyond any thruster in still water too) are left out,
:data:`CORNER` s either side. A current that outruns the reference along its path is
beyond it too (the vehicle would face about). The envelope is the largest speed whose
demand stays <= 1 from every direction.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from auv.current import feedforward_demand
from auv.parameters import ThrusterParameters, VehicleParameters
from auv.reference import Helix, Trajectory, Waypoints, broken_line, parse_waypoints
from cosim import api

MISSIONS = ("helix", "broken-line", "survey")
SPEEDS = (0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4)
DIRECTIONS = 72
CORNER = 0.05  # s
DT = 0.005  # s


def trajectory(name: str) -> tuple[Trajectory, float, tuple[float, ...]]:
    """The reference of scenario ``name``, its stop time and its corner times."""
    sc = api.load(name)
    p = sc.component("reference").parameters
    path = p.get("path", "helix")
    if path == "helix":
        helix = Helix(
            float(p.get("helix_radius", 1.0)),
            float(p.get("helix_omega", 0.5)),
            float(p.get("helix_climb", 0.2)),
        )
        return helix, sc.stop_time, ()
    way = (
        broken_line() if path == "broken_line" else Waypoints(parse_waypoints(str(p["waypoints"])))
    )
    return way, sc.stop_time, tuple(way.points[1:-1, 0])


@functools.cache
def peak_demand(name: str, speed: float) -> tuple[float, float]:
    """The largest demand over the mission at current ``speed`` [m/s], at its worst
    direction, and that direction [rad, the way the current flows]."""
    ref, stop, corners = trajectory(name)
    t = np.arange(0.0, stop, DT)
    samples = np.array([ref(ti) for ti in t])
    keep = np.ones(t.size, dtype=bool)
    for corner in corners:
        keep &= np.abs(t - corner) > CORNER
    keep[:2] = keep[-2:] = False  # one-sided differences at the ends
    worst, where = 0.0, 0.0
    for theta in np.linspace(0.0, 2.0 * math.pi, DIRECTIONS, endpoint=False):
        current = (speed * math.cos(theta), speed * math.sin(theta))
        demand = feedforward_demand(samples, DT, current, VehicleParameters(), ThrusterParameters())
        peak = float(np.max(demand[keep]))
        if peak > worst:
            worst, where = peak, float(theta)
    return worst, where


def largest_current(name: str, low: float = 0.0, high: float = 0.6, tol: float = 0.002) -> float:
    """The largest current speed [m/s] whose worst-direction demand stays <= 1 (bisection)."""
    if peak_demand(name, low)[0] > 1.0:
        return 0.0
    while high - low > tol:
        mid = 0.5 * (low + high)
        low, high = (mid, high) if peak_demand(name, mid)[0] <= 1.0 else (low, mid)
    return low


def _cell(demand: float) -> str:
    return f"{demand:.2f}" if math.isfinite(demand) else "outrun"


def table() -> str:
    """The envelope as Markdown: the peak demand per mission and speed, and the envelope."""
    head = " | ".join(f"{s:g} m/s" for s in SPEEDS)
    lines = [f"| mission | {head} | envelope |", "|---|" + "---|" * (len(SPEEDS) + 1)]
    for name in MISSIONS:
        cells = " | ".join(_cell(peak_demand(name, s)[0]) for s in SPEEDS)
        lines.append(f"| {name} | {cells} | {largest_current(name):.3f} m/s |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(table())
