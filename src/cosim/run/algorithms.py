"""Fixed-step coupling algorithms: the step loop over the instances, and nothing else.

Coupling, stated once (a test pins it): the time grid is ``t_k = t0 + k h``. In
Gauss-Seidel (default) the components step in the scenario's order; at macro step k each
component's inputs are set from the newest outputs: those at ``t_{k+1}`` of components
earlier in the order, those at ``t_k`` of the others (feedback). In Jacobi every input at
step k sees outputs at ``t_k``.

An FMU that asks to end the simulation in its step (:class:`~cosim.fmi.instance.TerminateRequested`)
does not cut the step short: every component completes step k, then :class:`EndRequested`
tells the master that ``t_{k+1}`` is the last communication point.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from fmpy.fmi1 import FMICallException

from cosim.fmi.instance import Instance, StepFailed, TerminateRequested


class EndRequested(Exception):
    """Raised after a completed macro step in which ``instance`` asked to end the run."""

    def __init__(self, instance: Instance, request: TerminateRequested) -> None:
        super().__init__(str(request))
        self.instance, self.request = instance, request


def _first(asked: EndRequested | None, new: EndRequested) -> EndRequested:
    """Of two requests to end in one step, the one that counts: the first, unless a later
    FMU did not complete the step (then no component's t_{k+1} is recorded)."""
    if asked is None or (asked.request.completed and not new.request.completed):
        return new
    return asked


class GaussSeidel:
    """Each instance in order: set its inputs from the newest outputs, step, get outputs."""

    name = "gauss-seidel"

    def __init__(self, instances: Sequence[Instance], view: np.ndarray) -> None:
        self.instances, self.view = tuple(instances), view

    def step(self, t: float, h: float) -> None:
        """One macro step from ``t`` over ``h``; a failed call is :class:`StepFailed`."""
        view = self.view
        inst = self.instances[0]
        asked: EndRequested | None = None
        try:
            for inst in self.instances:
                inst.set_inputs(view)
                try:
                    inst.step(t, h)
                except TerminateRequested as request:
                    asked = _first(asked, EndRequested(inst, request))
                inst.get_outputs()
        except FMICallException as exc:
            raise StepFailed(inst, exc) from None
        if asked is not None:
            raise asked


class Jacobi(GaussSeidel):
    """Every instance's inputs set from the outputs at ``t``, then all step, then all get."""

    name = "jacobi"

    def step(self, t: float, h: float) -> None:
        view = self.view
        inst = self.instances[0]
        asked: EndRequested | None = None
        try:
            for inst in self.instances:
                inst.set_inputs(view)
            for inst in self.instances:
                try:
                    inst.step(t, h)
                except TerminateRequested as request:
                    asked = _first(asked, EndRequested(inst, request))
            for inst in self.instances:
                inst.get_outputs()
        except FMICallException as exc:
            raise StepFailed(inst, exc) from None
        if asked is not None:
            raise asked


ALGORITHMS: dict[str, type[GaussSeidel]] = {a.name: a for a in (GaussSeidel, Jacobi)}
