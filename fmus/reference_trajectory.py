"""FMU wrapper of the reference trajectories of Section 5 (helix, broken line, waypoints, table)."""

from __future__ import annotations

from auv.reference import REFERENCE_COLUMNS, Helix, Table, Waypoints, broken_line, parse_waypoints
from auv_fmu.slave import ModelSlave, Var

PATHS = ("helix", "broken_line", "waypoints", "table")


class ReferenceTrajectory(ModelSlave):
    """Desired pose and body-frame velocity of the AUV over time (Section 5)."""

    VARIABLES = (
        Var("x_d", "output", "m", "reference north position"),
        Var("y_d", "output", "m", "reference east position"),
        Var("z_d", "output", "m", "reference depth"),
        Var("psi_d", "output", "rad", "reference heading, continuous"),
        Var("u_d", "output", "m/s", "reference surge speed"),
        Var("w_d", "output", "m/s", "reference heave speed"),
        Var("r_d", "output", "rad/s", "reference yaw rate"),
        Var(
            "path",
            "parameter",
            "",
            "trajectory: helix, broken_line, waypoints or table",
            "helix",
            fixed=True,
        ),
        Var("helix_radius", "parameter", "m", "helix radius", 1.0),
        Var("helix_omega", "parameter", "rad/s", "helix angular rate", 0.5),
        Var("helix_climb", "parameter", "m/s", "helix depth rate", 0.2),
        Var(
            "waypoints",
            "parameter",
            "",
            "timed waypoints 't x y z; t x y z; ...' [s, m, m, m] for path=waypoints",
            "",
            fixed=True,
        ),
        Var(
            "table_file",
            "parameter",
            "",
            "CSV file with time,x_d,y_d,z_d,psi_d,u_d,w_d,r_d for path=table",
            "",
            fixed=True,
        ),
    )

    def configure(self) -> None:
        path = str(self.path)
        if path == "helix":
            self.trajectory = Helix(self.helix_radius, self.helix_omega, self.helix_climb)
        elif path == "broken_line":
            self.trajectory = broken_line()
        elif path == "waypoints":
            self.trajectory = Waypoints(parse_waypoints(str(self.waypoints)))
        elif path == "table":
            self.trajectory = Table(str(self.table_file))
        else:
            raise ValueError(f"path must be one of {', '.join(PATHS)}, not {path!r}")

    def compute_outputs(self) -> None:
        self.put(REFERENCE_COLUMNS, self.trajectory(self.time))
