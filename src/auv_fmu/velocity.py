"""The velocity controller of Section 4.1 (eqs 13, 16, 17) as a part: its ``Var`` rows and
glue, for the FMU ``NeuroVelocityController`` and the one-FMU ``AUVController``."""

from __future__ import annotations

import math
from operator import attrgetter
from typing import Any

from auv import parameters as P
from auv.components import VelocityController
from auv.current import CurrentGains, Estimate
from auv.parameters import KinematicGains

from .parts import Part
from .slave import Var, inputs, nonnegative

ETA = ("x", "y", "z", "psi")
Q = ("u", "w", "r")
ETA_D = ("x_d", "y_d", "z_d", "psi_d")
Q_D = ("u_d", "w_d", "r_d")
COMMAND = ("u_c", "w_c", "r_c")
COMMAND_RATE = ("u_c_dot", "w_c_dot", "r_c_dot")
ERRORS = ("e_x", "e_y", "e_z", "e_psi")
ACTIVITIES = ("V1", "V2", "V3", "V4")
ESTIMATE = ("Vc_x_hat", "Vc_y_hat")
eta, q, eta_d, q_d = (attrgetter(*names) for names in (ETA, Q, ETA_D, Q_D))


class VelocityLaw(Part):
    """Backstepping velocity law (13), optionally through shunting neurons (17)."""

    VARIABLES = (
        *inputs("x", "y", "z", unit="m", description="vehicle position {name}, earth frame"),
        Var("psi", "input", "rad", "vehicle heading, continuous"),
        Var("u", "input", "m/s", "vehicle surge speed"),
        Var("w", "input", "m/s", "vehicle heave speed"),
        Var("r", "input", "rad/s", "vehicle yaw rate"),
        *inputs("x_d", "y_d", "z_d", unit="m", description="reference position {name}"),
        Var("psi_d", "input", "rad", "reference heading, continuous"),
        Var("u_d", "input", "m/s", "reference surge speed"),
        Var("w_d", "input", "m/s", "reference heave speed"),
        Var("r_d", "input", "rad/s", "reference yaw rate"),
        Var("u_c", "output", "m/s", "commanded surge speed, eq 13/17"),
        Var("w_c", "output", "m/s", "commanded heave speed, eq 13/17"),
        Var("r_c", "output", "rad/s", "commanded yaw rate, eq 13/17"),
        Var("u_c_dot", "output", "m/s2", "analytic time derivative of u_c"),
        Var("w_c_dot", "output", "m/s2", "analytic time derivative of w_c"),
        Var("r_c_dot", "output", "rad/s2", "analytic time derivative of r_c"),
        Var("e_x", "output", "m", "tracking error x_d - x"),
        Var("e_y", "output", "m", "tracking error y_d - y"),
        Var("e_z", "output", "m", "tracking error z_d - z"),
        Var(
            "e_psi",
            "output",
            "rad",
            "heading error psi_d - psi, wrapped to (-pi, pi]",
            min=-math.pi,
            max=math.pi,
        ),
        *(
            Var(n, "output", "1", f"shunting neuron activity {n}, eq 16 (0 without neurons)")
            for n in ACTIVITIES
        ),
        *(
            Var(
                n,
                "output",
                "m/s",
                f"estimated current, {a} (earth frame; 0 without the compensation)",
            )
            for n, a in zip(ESTIMATE, ("north, x", "east, y"))
        ),
        Var(
            "neurodynamics",
            "parameter",
            "",
            "true: hybrid law (17) with neurons; false: plain backstepping (13)",
            True,
            fixed=True,
        ),
        Var("k_v", "parameter", "1/s", "along-track gain k_v", P.K_V),
        Var("k_z", "parameter", "1/s", "depth gain k_z", P.K_Z),
        Var("k_psi", "parameter", "rad/s", "heading gain k_psi", P.K_PSI),
        nonnegative("A", "1/s", "neuron passive decay rate A (> 0)", P.NEURON_A),
        nonnegative("B", "1", "neuron upper activity bound B", P.NEURON_B),
        nonnegative("D", "1", "neuron lower activity bound D (activity >= -D)", P.NEURON_D),
        Var(
            "current_compensation",
            "parameter",
            "",
            "true: track the water-relative reference of an adaptive current estimate "
            "(beyond the paper); false: the paper's law",
            False,
            fixed=True,
        ),
        Var(
            "current_estimator",
            "parameter",
            "",
            "how the current is estimated: observer (from the measured motion) or tracking "
            "(from the tracking error)",
            P.CURRENT_ESTIMATOR,
            fixed=True,
        ),
        nonnegative(
            "current_bandwidth",
            "rad/s",
            "bandwidth omega of the current observer (both poles at -omega)",
            P.CURRENT_BANDWIDTH,
        ),
        nonnegative(
            "current_gain",
            "1/s2",
            "adaptation rate gamma of the tracking-error current estimate",
            P.CURRENT_GAIN,
        ),
        nonnegative("current_limit", "m/s", "bound of the current estimate", P.CURRENT_LIMIT),
        nonnegative(
            "current_error_limit",
            "m",
            "largest horizontal position error the current estimate adapts from (longer "
            "ones are scaled back to it)",
            P.CURRENT_ERROR_LIMIT,
        ),
        nonnegative(
            "current_min_speed",
            "m/s",
            "floor of the along-track water speed of the water-relative reference",
            P.CURRENT_MIN_SPEED,
        ),
    )

    def __init__(self) -> None:
        self.model = VelocityController()

    def configure(self, s: Any) -> None:
        self.model.gains = KinematicGains(s.k_v, s.k_z, s.k_psi, s.A, s.B, s.D)
        self.model.neurodynamics = bool(s.neurodynamics)
        self.model.current = (
            CurrentGains(
                limit=s.current_limit,
                min_speed=s.current_min_speed,
                estimator=s.current_estimator,
                bandwidth=s.current_bandwidth,
                gamma=s.current_gain,
                error_limit=s.current_error_limit,
            )
            if s.current_compensation
            else None
        )

    def reset_state(self, s: Any) -> None:
        self.model.reset()

    def compute_outputs(self, s: Any) -> None:
        q_c, q_c_dot, e = self.model.outputs(eta(s), q(s), eta_d(s), q_d(s))
        s.put(COMMAND, q_c)
        s.put(COMMAND_RATE, q_c_dot)
        s.put(ERRORS, e)
        s.put(ACTIVITIES, self.model.activity)
        s.put(ESTIMATE, self.model.estimate.v_hat)

    def advance(self, s: Any, h: float) -> None:
        self.model.advance(eta(s), eta_d(s), h, q_d(s), q(s))

    def save_state(self) -> dict:
        return {
            "activity": list(self.model.activity),
            "v_hat": list(self.model.estimate.v_hat),
            "p_hat": None if self.model.estimate.p_hat is None else list(self.model.estimate.p_hat),
        }

    def restore_state(self, state: dict) -> None:
        self.model.activity = tuple(state["activity"])
        p_hat = state["p_hat"]
        self.model.estimate = Estimate(
            tuple(state["v_hat"]), None if p_hat is None else tuple(p_hat)
        )
