"""FMU of the velocity controller of Section 4.1 (eqs 13, 16, 17): the part
:class:`auv_fmu.velocity.VelocityLaw` alone."""

from __future__ import annotations

from auv_fmu.parts import PartsSlave
from auv_fmu.velocity import VelocityLaw


class NeuroVelocityController(PartsSlave):
    """Backstepping velocity law (13), optionally through shunting neurons (17)."""

    PARTS = (VelocityLaw,)
