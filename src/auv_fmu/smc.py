"""The adaptive sliding-mode controller of Section 4.2 (eqs 18-28) as a part: its ``Var``
rows and glue, for the FMU ``AdaptiveSMC`` and the one-FMU ``AUVController``."""

from __future__ import annotations

from operator import attrgetter
from typing import Any

from auv import parameters as P
from auv.components import AdaptiveSMC
from auv.parameters import ThrusterParameters, VehicleParameters
from auv.smc import SMCParameters

from .parts import Part
from .rows import VEHICLE, thruster_parameters, vehicle_parameters
from .slave import Var

AXES = ("u", "w", "r")
COMMAND = ("u_c", "w_c", "r_c")
COMMAND_RATE = ("u_c_dot", "w_c_dot", "r_c_dot")
TAU = ("tau_X", "tau_Z", "tau_N")
SPEED_UNIT = {"u": "m/s", "w": "m/s", "r": "rad/s"}
POSITION_UNIT = {"u": "m", "w": "m", "r": "rad"}
FORCE_UNIT = {"u": "N", "w": "N", "r": "N.m"}
GAIN_UNIT = {"u": "kg/s", "w": "kg/s", "r": "N.m.s"}  # force per speed
RATE_UNIT = {"u": "N/m", "w": "N/m", "r": "N.m"}  # force rate per speed
command, command_rate, speed = (attrgetter(*names) for names in (COMMAND, COMMAND_RATE, AXES))
S = tuple(f"s_{a}" for a in AXES)
TAU_EST = tuple(f"tau_est_{a}" for a in AXES)
E_INT = tuple(f"e_int_{a}" for a in AXES)


def _gain_vars(axis: str) -> tuple[Var, ...]:
    i = AXES.index(axis)
    return (
        Var(
            f"lambda_{axis}",
            "parameter",
            "1/s",
            f"surface bandwidth Lambda of the {axis} axis, eq 18",
            P.SMC_LAMBDA[i],
        ),
        Var(
            f"k_s_{axis}",
            "parameter",
            GAIN_UNIT[axis],
            f"sliding gain K_s of the {axis} axis, eq 28",
            P.SMC_K_S[i],
        ),
        Var(
            f"gamma_{axis}",
            "parameter",
            RATE_UNIT[axis],
            f"adaptation rate Gamma of the {axis} axis, eq 27",
            P.SMC_GAMMA[i],
        ),
    )


class SlidingMode(Part):
    """Adaptive sliding-mode velocity controller: commanded speeds to forces."""

    VARIABLES = (
        Var("u_c", "input", "m/s", "commanded surge speed"),
        Var("w_c", "input", "m/s", "commanded heave speed"),
        Var("r_c", "input", "rad/s", "commanded yaw rate"),
        Var("u_c_dot", "input", "m/s2", "time derivative of u_c"),
        Var("w_c_dot", "input", "m/s2", "time derivative of w_c"),
        Var("r_c_dot", "input", "rad/s2", "time derivative of r_c"),
        Var("u", "input", "m/s", "vehicle surge speed"),
        Var("w", "input", "m/s", "vehicle heave speed"),
        Var("r", "input", "rad/s", "vehicle yaw rate"),
        Var("tau_X", "output", "N", "surge force demand, eq 28"),
        Var("tau_Z", "output", "N", "heave force demand, eq 28"),
        Var("tau_N", "output", "N.m", "yaw moment demand, eq 28"),
        *(
            Var(f"s_{a}", "output", SPEED_UNIT[a], f"sliding variable of the {a} axis")
            for a in AXES
        ),
        *(
            Var(
                f"tau_est_{a}",
                "output",
                FORCE_UNIT[a],
                f"adaptive estimate of the unknown {a}-axis force, eq 27",
            )
            for a in AXES
        ),
        *(
            Var(
                f"e_int_{a}",
                "output",
                POSITION_UNIT[a],
                f"integral of the {a}-axis velocity error in the surface, eq 18",
            )
            for a in AXES
        ),
        *(v for a in AXES for v in _gain_vars(a)),
        *vehicle_parameters(estimate=True),
        Var(
            "switching_law",
            "parameter",
            "",
            "true: conventional law (25), tau_eq + k_sw sgn(s); false: adaptive law (28)",
            False,
            fixed=True,
        ),
        *(
            Var(
                f"k_sw_{a}",
                "parameter",
                FORCE_UNIT[a],
                f"switching gain of the {a} axis for law (25)",
                float(k),
            )
            for a, k in zip(AXES, P.SWITCHING_GAIN)
        ),
        Var(
            "surface_integral",
            "parameter",
            "",
            "true: s = e + Lambda*integral(e); false: s = e",
            True,
            fixed=True,
        ),
        Var(
            "differentiate_command",
            "parameter",
            "",
            "true: use the backward difference of q_c over one step, not the q_c_dot inputs",
            False,
            fixed=True,
        ),
        Var(
            "anti_windup",
            "parameter",
            "",
            "true: stop integrating while the demand, allocated with K, R and Tm, exceeds "
            "|T| = 1 (conditional integration); false: the paper's literal law",
            True,
            fixed=True,
        ),
        *thruster_parameters(),
    )

    def configure(self, s: Any) -> None:
        params = SMCParameters(
            lam=tuple(getattr(s, f"lambda_{a}") for a in AXES),
            k_s=tuple(getattr(s, f"k_s_{a}") for a in AXES),
            gamma=tuple(getattr(s, f"gamma_{a}") for a in AXES),
            model=VehicleParameters(*(getattr(s, f"{n}_hat") for n in VEHICLE)),
            k_sw=tuple(getattr(s, f"k_sw_{a}") for a in AXES),
            switching_law=bool(s.switching_law),
            surface_integral=bool(s.surface_integral),
            anti_windup=bool(s.anti_windup),
            thrusters=ThrusterParameters(s.K, s.R, s.Tm),
        )
        if not hasattr(self, "smc"):
            self.smc = AdaptiveSMC(params)
        self.smc.params = params
        self.smc.differentiate_command = bool(s.differentiate_command)

    def reset_state(self, s: Any) -> None:
        self.smc.reset()

    def compute_outputs(self, s: Any) -> None:
        tau, sliding = self.smc.outputs(command(s), command_rate(s), speed(s))
        s.put(TAU, tau)
        s.put(S, sliding)
        s.put(TAU_EST, self.smc.tau_est)
        s.put(E_INT, self.smc.integral)

    def advance(self, s: Any, h: float) -> None:
        self.smc.advance(command(s), command_rate(s), speed(s), h)

    def save_state(self) -> dict:
        def listed(v):
            return None if v is None else list(v)

        m = self.smc
        return {
            "integral": listed(m.integral),
            "tau_est": listed(m.tau_est),
            "previous_q_c": listed(m.previous_q_c),
            "q_c_rate": listed(m.q_c_rate),
        }

    def restore_state(self, state: dict) -> None:
        for name, value in state.items():
            setattr(self.smc, name, None if value is None else tuple(value))
