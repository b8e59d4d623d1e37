"""FMU of the paper's whole controller (Figure 4): the velocity law of Section 4.1, the
adaptive SMC of Section 4.2 and the thruster allocation of Section 3, run in this order
inside one FMU, from the reference and the vehicle's state to four thruster commands."""

from __future__ import annotations

from auv_fmu.allocation import Allocation
from auv_fmu.parts import PartsSlave
from auv_fmu.smc import SlidingMode
from auv_fmu.velocity import VelocityLaw


class AUVController(PartsSlave):
    """Tracking controller: reference and vehicle state to four normalized thruster commands."""

    PARTS = (VelocityLaw, SlidingMode, Allocation)
