"""Blocks of the controller as parts: one FMU runs one of them, or several in a chain.

A :class:`Part` is one block's FMU glue: its ``Var`` rows and how it runs on the slave's
variables, which are plain attributes of the slave (:mod:`auv_fmu.slave`). A
:class:`PartsSlave` runs its ``PARTS`` in order on one set of variables, so the outputs of
one part are read, under the same names, by the parts after it: the wiring of the
three-FMU chain (velocity law, SMC, allocation) happens inside one FMU by the names alone.

Stepping is the chain's under Gauss-Seidel, in its order: each part advances over the step
with what the parts before it give at the end of the step, then computes its outputs. The
parts are time-invariant: they never read the slave's time.

:func:`merged` declares the chain's variables once: a name two parts declare is one
variable (an input read by both, a parameter shared), and an input that an earlier part
outputs is internal (not a variable of the FMU). Any other clash is a ``ValueError``:
``build.py`` fails, so the merged FMU cannot drift from the parts it is made of.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, ClassVar

from .slave import ModelSlave, Var


class Part:
    """One block's glue. Subclasses declare ``VARIABLES`` and implement the hooks, each
    given the slave whose attributes hold the variables."""

    VARIABLES: ClassVar[tuple[Var, ...]] = ()

    def configure(self, s: Any) -> None:
        """Rebuild the math objects from the slave's parameter values."""

    def reset_state(self, s: Any) -> None:
        """Set the state from the parameters (during initialization only)."""

    def compute_outputs(self, s: Any) -> None:
        """Set the part's outputs on the slave from its inputs and the state."""

    def advance(self, s: Any, h: float) -> None:
        """Advance the state by ``h`` with the inputs held."""

    def save_state(self) -> dict:
        """Everything that evolves and is not a variable, as JSON-ready values."""
        return {}

    def restore_state(self, state: dict) -> None:
        """Inverse of :meth:`save_state`."""


def merged(parts: Iterable[type[Part]]) -> tuple[Var, ...]:
    """The variables of ``parts`` run in this order, each declared once (module docstring)."""
    out: dict[str, Var] = {}
    for part in parts:
        for var in part.VARIABLES:
            seen = out.get(var.name)
            if seen is None:
                out[var.name] = var
            elif var.causality == "input" and seen.causality == "output":
                if (var.unit, var.type_name) != (seen.unit, seen.type_name):
                    raise ValueError(
                        f"{part.__name__}: input {var.name} [{var.unit}] is an earlier part's "
                        f"output [{seen.unit}] of another unit or type"
                    )
            elif var != seen or var.causality not in ("input", "parameter"):
                raise ValueError(
                    f"{part.__name__}: {var.causality} {var.name} clashes with an earlier "
                    f"part's {seen.causality} {seen.name}: shared rows must be the same row"
                )
    return tuple(out.values())


class PartsSlave(ModelSlave):
    """An FMU running ``PARTS`` in order; its ``VARIABLES`` are :func:`merged` from them."""

    PARTS: ClassVar[tuple[type[Part], ...]] = ()

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if "PARTS" in cls.__dict__:
            cls.VARIABLES = merged(cls.PARTS)

    def __init__(self, **kwargs) -> None:
        self.parts = tuple(part() for part in self.PARTS)
        super().__init__(**kwargs)

    def configure(self) -> None:
        for part in self.parts:
            part.configure(self)

    def reset_state(self) -> None:
        for part in self.parts:
            part.reset_state(self)

    def compute_outputs(self) -> None:
        for part in self.parts:
            part.compute_outputs(self)

    def step(self, t: float, h: float) -> None:
        for part in self.parts:
            part.advance(self, h)
            part.compute_outputs(self)
        self.time = t + h

    def save_state(self) -> dict:
        return {type(part).__name__: part.save_state() for part in self.parts}

    def restore_state(self, state: dict) -> None:
        for part in self.parts:
            part.restore_state(state[type(part).__name__])
