"""FMU of the thruster allocation of Section 3 (eqs 7-11): the part
:class:`auv_fmu.allocation.Allocation` alone."""

from __future__ import annotations

from auv_fmu.allocation import Allocation
from auv_fmu.parts import PartsSlave


class ThrusterAllocation(PartsSlave):
    """Surge/heave force and yaw moment to four normalized thruster commands (eq 11), over
    the thrusters the health inputs say are left (auv.allocation.allocate_with_health)."""

    PARTS = (Allocation,)
