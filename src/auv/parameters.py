"""Parameter sets of the vehicle and the controllers, with the defaults used everywhere.

Every default that the paper does not give is chosen once by a rule stated in
``docs/paper-notes.md``; the rule is repeated in one line beside each number.
Frames: earth-fixed NED-like frame for the pose ``eta = [x, y, z, psi]``, body frame for
the velocities ``q = [u, w, r]`` (Fossen's notation; sway v = 0 as in Section 3).
"""

from __future__ import annotations

from dataclasses import dataclass

# Table 1 of the paper (magnitudes; the table prints the drag as negative derivatives).
M11 = 80.0  # kg, surge inertia incl. added mass
M22 = 133.0  # kg, the table's "v" row, used for heave (Section 3 decouples surge/heave/yaw)
M33 = 112.0  # kg m^2, yaw inertia incl. added inertia
D11 = 15.0  # kg/s (the table's "kg/m" is a misprint for a linear drag)
D22 = 12.0  # kg/s
D33 = 48.0  # N m s
# Quadratic drag (not in the paper): equal to the linear drag at 1 m/s (1 rad/s).
D11Q = 15.0  # kg/m
D22Q = 12.0  # kg/m
D33Q = 48.0  # N m s^2
# Thrusters (not in the paper): aligned thrusters (K = 1), a 0.3 m yaw arm, and a maximum
# thrust giving a 2x margin over the most demanding steady motion of the paper's missions
# (the helix's yaw: d33*0.5 + d33q*0.5^2 = 36 N m  ->  2*R*Tm = 72 N m).
K_THRUST = 1.0  # 1, force delivered to the body per unit thruster force
R_ARM = 0.3  # m, yaw moment arm of each horizontal thruster
T_MAX = 120.0  # N, maximum force of one thruster


@dataclass(frozen=True)
class VehicleParameters:
    """Decoupled surge/heave/yaw model of eqs (4)-(6), magnitudes (all >= 0)."""

    m11: float = M11
    m22: float = M22
    m33: float = M33
    d11: float = D11
    d22: float = D22
    d33: float = D33
    d11q: float = D11Q
    d22q: float = D22Q
    d33q: float = D33Q


@dataclass(frozen=True)
class ThrusterParameters:
    """Thruster constants of eqs (7)-(11)."""

    K: float = K_THRUST
    R: float = R_ARM
    Tm: float = T_MAX


# The controllers' constants (the paper gives none): chosen against the thrust limit by
# ``python -m cosim tune scenarios/tunes/paper.toml`` (docs/paper-notes.md section 7) and
# shipped as scenarios/parameters/paper.ssv; a test checks these literals are that file.
# @tuned-begin
# (seed 2014, 300 trials: best feasible trial 281)
K_V = 1.9991017359415197  # 1/s, along-track gain
K_Z = 0.12019669716209606  # 1/s, depth gain
K_PSI = 5.421580089115698  # rad/s, heading gain
NEURON_A = 0.3075421067118902  # 1/s, passive decay rate
NEURON_B = 0.15455742312995258  # upper bound of the activity (m or rad), = D
NEURON_D = 0.15455742312995258  # lower bound of the activity (m or rad)
# The current compensation (auv.current; docs/paper-notes.md section 10), off by default.
CURRENT_ESTIMATOR = "observer"  # from the measured motion ("tracking": from the error)
# chosen by scenarios/tunes/current.toml (trial 36 of 40, 8 directions; paper-notes section 10.5)
CURRENT_BANDWIDTH = 0.23696699141291133  # rad/s, the observer's bandwidth (both poles at -omega)
# chosen by scenarios/tunes/current-tracking.toml (trial 38 of 40, none feasible: the least
# violating; docs/paper-notes.md section 10.5)
CURRENT_GAIN = 0.03138909177589936  # 1/s^2, adaptation rate gamma of the tracking-error estimate
CURRENT_LIMIT = 0.4  # m/s, bound of the estimate: the largest current the study considers
CURRENT_MIN_SPEED = 0.1  # m/s, floor of the along-track water speed (u_d - limit on the helix)
CURRENT_ERROR_LIMIT = 0.23692876474349123  # m, the largest error the estimate adapts from
#: SMC per axis (u, w, r): surface bandwidth Lambda [1/s], sliding gain K_s, rate Gamma.
SMC_LAMBDA = (0.5060613156197755, 0.5019838835223966, 0.591737307905135)
SMC_K_S = (66.71954148270666, 155.6993925456164, 78.48979197976811)
SMC_GAMMA = (27.700906395470955, 52.49228806465938, 0.060669978920690336)
# @tuned-end
# The rate rules that gave the constants before (scenarios/parameters/rule-based.ssv):
# kinematic rate 0.5 1/s, neurons A = B = D = 2, SMC poles at -2 1/s (pole_placement).
RULE_LAMBDA = 2.0  # 1/s


@dataclass(frozen=True)
class KinematicGains:
    """Gains of the backstepping velocity law (13)/(17) and of the neurons (16)."""

    k_v: float = K_V
    k_z: float = K_Z
    k_psi: float = K_PSI
    A: float = NEURON_A
    B: float = NEURON_B
    D: float = NEURON_D

    @classmethod
    def rule_based(cls) -> KinematicGains:
        """The rule-based gains of before (docs/paper-notes.md section 7)."""
        return cls(k_v=0.5, k_z=0.5, k_psi=2.0, A=2.0, B=2.0, D=2.0)


#: Constant disturbance of the robustness scenarios: 5 % of each axis' maximum force
#: (2 K Tm = 240 N, 2 K R Tm = 72 N m), on [X_ext, Z_ext, N_ext] [N, N, N m].
DISTURBANCE = (-12.0, 12.0, -3.6)
#: Model error of the robustness scenarios: the SMC's estimates are off by 25 %.
MODEL_ERROR = 0.25
# Gain of the conventional switching law (25), fixed by the bound of what it must reject:
# the disturbance plus 25 % of the steady drag at the helix speeds (11.25 N, 2.88 N, 36 N m),
# rounded up: 12 + 2.8 -> 15 N, 12 + 0.7 -> 13 N, 3.6 + 9 -> 13 N m.
SWITCHING_GAIN = (15.0, 13.0, 13.0)


@dataclass(frozen=True)
class SMCGains:
    """Gains of the adaptive sliding-mode controller, eqs (18)-(28), for one axis.

    With a perfect model the error obeys (d/dt + lam)^3 of the integral of e = 0 when
    ``k_s = 2*m_hat*lam`` and ``gamma = m_hat*lam**2`` (see :func:`auv.smc.pole_placement`,
    the rule-based set); the shipped gains are searched per axis instead.
    """

    lam: float
    k_s: float
    gamma: float
