"""Fixed-step coupling algorithms: the step loop over the instances, and nothing else.

Coupling, stated once (a test pins it): the time grid is ``t_k = t0 + k h``. In
Gauss-Seidel (default) the components step in the scenario's order; at macro step k each
component's inputs are set from the newest outputs: those at ``t_{k+1}`` of components
earlier in the order, those at ``t_k`` of the others (feedback). In Jacobi every input at
step k sees outputs at ``t_k``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from fmpy.fmi1 import FMICallException

from .instance import Instance, StepFailed


class GaussSeidel:
    """Each instance in order: set its inputs from the newest outputs, step, get outputs."""

    name = "gauss-seidel"

    def __init__(self, instances: Sequence[Instance], view: np.ndarray) -> None:
        self.instances, self.view = tuple(instances), view

    def step(self, t: float, h: float) -> None:
        """One macro step from ``t`` over ``h``; a failed call is :class:`StepFailed`."""
        view = self.view
        inst = self.instances[0]
        try:
            for inst in self.instances:
                inst.set_inputs(view)
                inst.step(t, h)
                inst.get_outputs()
        except FMICallException as exc:
            raise StepFailed(inst, exc) from None


class Jacobi(GaussSeidel):
    """Every instance's inputs set from the outputs at ``t``, then all step, then all get."""

    name = "jacobi"

    def step(self, t: float, h: float) -> None:
        view = self.view
        inst = self.instances[0]
        try:
            for inst in self.instances:
                inst.set_inputs(view)
            for inst in self.instances:
                inst.step(t, h)
            for inst in self.instances:
                inst.get_outputs()
        except FMICallException as exc:
            raise StepFailed(inst, exc) from None


ALGORITHMS: dict[str, type[GaussSeidel]] = {a.name: a for a in (GaussSeidel, Jacobi)}
