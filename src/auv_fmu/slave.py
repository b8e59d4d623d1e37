"""The base class of the FMUs, on pythonfmu (FMI 2.0) or pythonfmu3 (FMI 3.0).

Each FMU script in ``fmus/`` lists its variables as :class:`Var` rows; :class:`ModelSlave`
registers them with pythonfmu or pythonfmu3 (:mod:`auv_fmu.target` says which; the faces
:mod:`auv_fmu.fmi2` and :mod:`auv_fmu.fmi3` map the rows), keeps the parameter objects in
sync with the parameter values, and implements the stepping convention of
:mod:`auv.components`:

* outputs are a function of the inputs and the state, recomputed when read after a set
  (direct feedthrough, also during initialization mode);
* ``do_step(t, h)`` advances the state from t to t + h with the inputs held, then computes
  the outputs at t + h.

``get_real``/``set_real`` (FMI 3.0: ``get_float64``/``set_float64``) are faster than
pythonfmu's (one Python getter or setter call per variable): the variables are plain
instance attributes, read and written through the instance dictionary in one pass, with the
same FMI semantics (a reference that is not a Real raises ``TypeError``).

Bad data never raises: pythonfmu 0.7 and pythonfmu3 turn any exception escaping an FMU call
into ``fmi2Fatal``/``fmi3Fatal`` and a ``do_step`` returning False into a discard. So a
non-finite Real set as input or parameter, a failure while computing outputs (the math runs
on plain floats, which raise on a zero mass or an overflow; the outputs become NaN) or while
configuring (an unknown trajectory name), is logged as an error naming the variable and
value, and the next ``do_step`` is refused. ``do_step`` also refuses a step size that is not
positive, a communication point that is not the FMU's time (within
:data:`TIME_TOLERANCE`), and any failure of the step itself, each with its reason logged.

pythonfmu3 0.3.4 never passes the start time of ``fmi3EnterInitializationMode`` to Python:
an FMU that was never told its start time takes the first step's communication point as
its time (with a warning if that is not 0, the time its initial outputs were computed at).
"""

from __future__ import annotations

import ctypes
import sys
from collections.abc import Iterable
from math import isfinite
from typing import Any, ClassVar

from .target import FMI_VERSION
from .variables import UNITS, Var, inputs, nonnegative

if FMI_VERSION == 3:
    from . import fmi3 as face
else:
    from . import fmi2 as face  # type: ignore[no-redef]

__all__ = ["UNITS", "ModelSlave", "Var", "inputs", "nonnegative"]
#: A communication point matches the FMU's clock within this much, relative to max(1, |t|)
#: (ecos accumulates its time as t += h).
TIME_TOLERANCE = 1e-9
_INTERNAL = "__auv_cosim_internal__"


class ModelSlave(face.Base):
    """Base of the FMU wrappers: registers ``VARIABLES`` and runs the stepping convention.

    Subclasses implement :meth:`configure` (build the math objects from the parameter
    attributes), :meth:`reset_state` (initial state from the parameters),
    :meth:`compute_outputs` and :meth:`advance`.
    """

    VARIABLES: ClassVar[tuple[Var, ...]] = ()
    author = "auv-cosim"
    license = "MIT"
    #: The paper's longer scenario (helix): 60 s at h = 0.01 s.
    default_experiment = face.Experiment(start_time=0.0, stop_time=60.0, step_size=0.01)

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if face.RERUNS_SCRIPT:
            _keep_module_alive(cls.__module__)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        for name in ("author", "license", "default_experiment"):  # pythonfmu3 sets None
            setattr(self, name, getattr(type(self), name))
        self.description = (self.__class__.__doc__ or type(self).__name__).strip().splitlines()[0]
        for var in self.VARIABLES:
            setattr(self, var.name, var.start)
            self.register_variable(face.variable(var))
        face.declare_time(self)  # FMI 3.0's independent variable, after the rows'
        self._parameter_refs = frozenset(
            vr for vr, v in self.vars.items() if v.causality == face.PARAMETER
        )
        self._real_names = {vr: v.name for vr, v in self.vars.items() if isinstance(v, face.FLOAT)}
        self._outputs = tuple(v.name for v in self.VARIABLES if v.causality == "output")
        units = used_units(self.VARIABLES) + face.TIME_UNITS
        face.declare_units(self, {u: UNITS[u] for u in sorted(set(units))})
        self.time = 0.0
        self._clock_set = False  # has the master told this FMU its start time?
        self._refused: str | None = None  # why the next do_step is refused
        self._initializing = True
        self._params_dirty = True
        self._outputs_dirty = False

    # -- hooks for subclasses -------------------------------------------------------------
    def configure(self) -> None:
        """Rebuild the math objects from the current parameter values."""

    def reset_state(self) -> None:
        """Set the state from the parameters (called during initialization only)."""

    def compute_outputs(self) -> None:
        """Set the output attributes from the inputs and the state at ``self.time``."""

    def advance(self, h: float) -> None:
        """Advance the state from ``self.time`` by ``h`` with the inputs held."""

    def step(self, t: float, h: float) -> None:
        """Advance from ``t`` by ``h`` and compute the outputs at ``t + h``."""
        self.advance(h)
        self.time = t + h
        self.compute_outputs()

    def save_state(self) -> dict:
        """Everything that evolves and is not a variable, as JSON-ready values."""
        return {}

    def restore_state(self, state: dict) -> None:
        """Inverse of :meth:`save_state`."""

    # -- FMU state (canGetAndSetFMUstate, canSerializeFMUstate) -----------------------------
    def _get_fmu_state(self) -> dict:
        state = super()._get_fmu_state()  # every variable's value, by name
        state[_INTERNAL] = {
            "time": self.time,
            "clock_set": self._clock_set,
            "initializing": self._initializing,
            "model": self.save_state(),
        }
        return state

    def _set_fmu_state(self, state: dict) -> None:
        state = dict(state)
        internal = state.pop(_INTERNAL)
        super()._set_fmu_state(state)
        self.configure()  # parameters came back through the setters
        self._params_dirty = False
        self.time = internal["time"]
        self._clock_set = internal["clock_set"]
        self._initializing = internal["initializing"]
        self.restore_state(internal["model"])
        self.compute_outputs()
        self._outputs_dirty = False

    def put(self, names: Iterable[str], values: Iterable[float]) -> None:
        """Set the variables ``names`` to ``values`` (outputs from a math result)."""
        self.__dict__.update(zip(names, values))  # the variables are plain attributes

    def _nan_outputs(self) -> None:
        nan = float("nan")
        for name in self._outputs:
            if isinstance(getattr(self, name), float):
                setattr(self, name, nan)

    def _refuse(self, reason: str) -> Any:
        """Log ``reason`` as an error and refuse the step (pythonfmu: fmi2Discard)."""
        self.log(reason, face.ERROR)
        return face.STEP_DISCARD

    def _defer(self, reason: str) -> None:
        """Log ``reason`` as an error now; the next ``do_step`` is refused with it."""
        if self._refused is None:
            self._refused = reason
            self.log(reason, face.ERROR)

    def _check_finite(self, vrs, values) -> None:
        if isfinite(sum(values)):  # one pass; inf - inf and NaN both give NaN
            return
        for vr, value in zip(vrs, values):
            if not isfinite(value):
                var = self.vars[vr]
                self._defer(f"{var.causality.name} {var.name} = {value!r} is not finite")
                return

    # -- FMI --------------------------------------------------------------------------------
    def _refresh(self) -> None:
        try:
            if self._params_dirty:
                self.configure()
                if self._initializing:
                    self.reset_state()
                self._params_dirty = False
            self.compute_outputs()
        except Exception as exc:  # bad data must not become fmi2Fatal (module docstring)
            self._nan_outputs()
            self._defer(
                f"computing the outputs at t = {self.time!r}: {_reason(exc)}; outputs set to NaN"
            )
        self._outputs_dirty = False

    def _mark(self, vrs) -> None:
        self._outputs_dirty = True
        if not self._params_dirty and not self._parameter_refs.isdisjoint(vrs):
            self._params_dirty = True

    def setup_experiment(self, start_time, stop_time=None, tolerance=None) -> None:
        self.time = float(start_time)
        self._clock_set = True

    def exit_initialization_mode(self) -> None:
        self._refresh()
        self._initializing = False

    def do_step(self, current_time: float, step_size: float) -> Any:
        if self._refused is not None:
            reason, self._refused = self._refused, None
            return self._refuse(f"step from t = {current_time!r} refused: {reason}")
        if not (step_size > 0.0 and isfinite(step_size)):
            return self._refuse(
                f"step size {step_size!r} at t = {current_time!r}: it must be a positive number"
            )
        if not self._clock_set:  # pythonfmu3 passes no start time: the first step's it is
            self._clock_set = True
            if current_time != self.time:
                self.log(
                    f"start time {current_time!r} taken from the first step: the outputs "
                    f"during initialization were those at t = {self.time!r}",
                    face.WARNING,
                )
                self.time = float(current_time)
        if not abs(current_time - self.time) <= TIME_TOLERANCE * max(1.0, abs(self.time)):
            return self._refuse(
                f"communication point t = {current_time!r} does not match "
                f"this FMU's time {self.time!r}"
            )
        try:
            if self._params_dirty:
                self.configure()
                self._params_dirty = False
            self.step(current_time, step_size)
        except Exception as exc:  # bad data must not become fmi2Fatal (module docstring)
            self.time = current_time
            self._outputs_dirty = True
            return self._refuse(
                f"step from t = {current_time!r} over {step_size!r} failed: {_reason(exc)}"
            )
        self.time = current_time + step_size
        self._outputs_dirty = False
        return face.STEP_OK

    def set_real(self, vrs, values) -> None:
        try:
            self.__dict__.update(zip(map(self._real_names.__getitem__, vrs), values))
        except KeyError:
            raise TypeError(_not_real(vrs, self._real_names)) from None
        self._check_finite(vrs, values)
        self._mark(vrs)

    def set_boolean(self, vrs, values) -> None:
        super().set_boolean(vrs, values)
        self._mark(vrs)

    def set_string(self, vrs, values) -> None:
        super().set_string(vrs, values)
        self._mark(vrs)

    def get_real(self, vrs):
        if self._outputs_dirty or self._params_dirty:
            self._refresh()
        try:
            return list(map(self.__dict__.__getitem__, map(self._real_names.__getitem__, vrs)))
        except KeyError:
            raise TypeError(_not_real(vrs, self._real_names)) from None

    # FMI 3.0 names of the same calls (pythonfmu3)
    set_float64 = set_real
    get_float64 = get_real


def used_units(variables: Iterable[Var]) -> list[str]:
    """The unit symbols of the Real ``variables``, sorted; one missing from
    :data:`~auv_fmu.variables.UNITS` is a ``KeyError`` naming it."""
    used = sorted({v.unit for v in variables if v.type_name == "Real"})
    missing = [u for u in used if u not in UNITS]
    if missing:
        raise KeyError(f"unit(s) {', '.join(missing)} missing from auv_fmu.variables.UNITS")
    return used


def _not_real(vrs, reals: dict[int, str]) -> str:
    bad = next(vr for vr in vrs if vr not in reals)
    return f"Variable with valueReference={bad} is not of type Real!"


def _keep_module_alive(name: str) -> None:
    """Add one reference to the ``__dict__`` of the module ``name`` (a class is defined).

    pythonfmu 0.7's ``fmi2Instantiate`` runs the wrapper script again in the wrapper
    module's globals (defining its class once more) and then releases a reference to that
    ``__dict__`` it never owned (``Py_DECREF`` on the borrowed result of
    ``PyModule_GetDict``). A wrapper module that holds no function of its own has one
    reference to its globals: the first instance freed them, and the garbage collector
    crashed the process on the freed dict (docs/reliability.md). Called from
    ``__init_subclass__``, this adds the reference back each time the class statement
    runs, before pythonfmu takes it; a module lives as long as the interpreter anyway.
    """
    module = sys.modules.get(name)
    if module is not None:
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(vars(module)))


def _reason(exc: Exception) -> str:
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
