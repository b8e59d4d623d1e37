"""The closed loop of Figure 4 composed in-process, without FMI: the reference for the tests
and the benchmark's measure of what FMI costs.

The loop restates the coupling the co-simulation master documents (it shares no code with
it): Gauss-Seidel in the order reference, velocity, smc, allocation, plant, so at step k
each block sees the outputs at t_{k+1} of the blocks before it and those at t_k of the
plant; Jacobi: every block sees the outputs at t_k.
"""

from __future__ import annotations

import numpy as np

from .components import AdaptiveSMC, Plant, ThrusterAllocation, VelocityController
from .reference import Trajectory

#: The recorded signals, one column each, in this order.
SIGNALS = (
    "x",
    "y",
    "z",
    "psi",
    "u",
    "w",
    "r",
    "x_d",
    "y_d",
    "z_d",
    "psi_d",
    "u_c",
    "w_c",
    "r_c",
    "tau_X",
    "tau_Z",
    "tau_N",
    "T1",
    "T2",
    "T3",
    "T4",
)


def compose(
    reference: Trajectory,
    plant: Plant,
    velocity: VelocityController,
    smc: AdaptiveSMC,
    allocation: ThrusterAllocation,
    t0: float,
    h: float,
    n: int,
    jacobi: bool = False,
) -> np.ndarray:
    """Run ``n`` steps of ``h`` [s] from ``t0``; return the :data:`SIGNALS` at each t_k."""
    no_disturbance = (0.0, 0.0, 0.0)
    y = plant.outputs()
    ref = reference(t0)
    q_c, q_c_dot, _ = velocity.outputs(y[:4], y[4:], ref[:4], ref[4:])
    tau, _ = smc.outputs(q_c, q_c_dot, y[4:])
    t_bar = allocation.outputs(tau)
    rows = np.empty((n + 1, len(SIGNALS)))
    rows[0] = (*y, *ref[:4], *q_c, *tau, *t_bar)
    for k in range(n):
        t = t0 + k * h
        ref_new = reference(t + h)
        # velocity controller: sees the new reference (GS) or the old one (Jacobi)
        ref_in = ref if jacobi else ref_new
        velocity.advance(y[:4], ref_in[:4], h, ref_in[4:], y[4:])
        q_c_new, q_c_dot_new, _ = velocity.outputs(y[:4], y[4:], ref_in[:4], ref_in[4:])
        qc_in, qcd_in = (q_c, q_c_dot) if jacobi else (q_c_new, q_c_dot_new)
        smc.advance(qc_in, qcd_in, y[4:], h)
        tau_new, _ = smc.outputs(qc_in, qcd_in, y[4:])
        t_bar_new = allocation.outputs(tau if jacobi else tau_new)
        plant.advance(t_bar if jacobi else t_bar_new, no_disturbance, h)
        y = plant.outputs()
        ref, q_c, q_c_dot, tau, t_bar = ref_new, q_c_new, q_c_dot_new, tau_new, t_bar_new
        rows[k + 1] = (*y, *ref[:4], *q_c, *tau, *t_bar)
    return rows
