"""FMU of the adaptive sliding-mode controller of Section 4.2 (eqs 18-28): the part
:class:`auv_fmu.smc.SlidingMode` alone."""

from __future__ import annotations

from auv_fmu.parts import PartsSlave
from auv_fmu.smc import SlidingMode


class AdaptiveSMC(PartsSlave):
    """Adaptive sliding-mode velocity controller: commanded speeds to forces (Zhu et al. 2014)."""

    PARTS = (SlidingMode,)
