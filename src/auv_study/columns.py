"""The result columns this study promises: every run of a scenario with the AUV roles
(reference, velocity, smc, allocation, plant; or reference, control, plant with the
controller as one FMU) starts its CSV with :data:`HEADER_PREFIX`, in this order (docs/usage.md
says so, and a test reads the header of every shipped scenario)."""

from __future__ import annotations

#: time, the plant's pose and velocities, the reference pose, the commanded velocities, the
#: SMC's forces and the four thrust demands; every other column follows them.
HEADER_PREFIX: tuple[str, ...] = (
    "time",
    *("x", "y", "z", "psi", "u", "w", "r"),
    *("x_d", "y_d", "z_d", "psi_d"),
    *("u_c", "w_c", "r_c"),
    *("tau_X", "tau_Z", "tau_N"),
    *("T1", "T2", "T3", "T4"),
)
#: The roles whose scenarios keep the prefix: the chain's, or the one-FMU controller's.
AUV_ROLES = frozenset({"reference", "velocity", "smc", "allocation", "plant"})
CONTROL_ROLES = frozenset({"reference", "control", "plant"})
