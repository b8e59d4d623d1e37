"""The FMI versions the master runs, 2.0 and 3.0 (co-simulation and Model Exchange), behind
one set of calls.

Everything that differs between the two is here: the binaries folder, the fmpy class and
how it is instantiated (FMI 2.0 takes one callback struct, FMI 3.0 one log callback per
instance), where the start time goes, the setter of each type, the raw per-step calls and
their extra arguments, and what an FMI 3.0 FMU may declare that this master cannot run.
The rest of the engine asks :func:`kind` for a variable's type: FMI 3.0's ``Float64`` is
the engine's ``Real``, its integer types ``Integer``.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import fmpy
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2LastSuccessfulTime, fmi2Terminated
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3Boolean, fmi3Float64
from fmpy.model_description import ModelDescription, ScalarVariable

from cosim.config.integration import CO_SIMULATION, MODEL_EXCHANGE

#: The C type each FMI 3.0 type is read into (FMI 3.0's Enumeration is an Int64).
_FMI3_CTYPES: dict[str, Any] = {
    "Float32": ctypes.c_float,
    "Int8": ctypes.c_int8,
    "UInt8": ctypes.c_uint8,
    "Int16": ctypes.c_int16,
    "UInt16": ctypes.c_uint16,
    "Int32": ctypes.c_int32,
    "UInt32": ctypes.c_uint32,
    "Int64": ctypes.c_int64,
    "UInt64": ctypes.c_uint64,
    "Boolean": fmi3Boolean,
    "Enumeration": ctypes.c_int64,
}
#: The largest finite Float32.
FLOAT32_MAX = 3.4028234663852886e38
#: The types that are exchanged as text or bytes: never recorded (one warning names them).
UNRECORDED_TYPES = ("String", "Binary")

#: The FMI 3.0 types the engine treats as its own: the master exchanges ``Float64`` as Real.
_KINDS = {"Float64": "Real"} | {
    t: "Integer" for t in ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")
}

#: Per-instance log callback: (status, message) -> None.
Logger = Callable[[int, str], None]


def kind(var: ScalarVariable) -> str:
    """The variable's type as the engine names it: Real, Integer, Boolean, String,
    Enumeration (FMI 2.0's names; FMI 3.0's ``Float64`` is Real), else FMI 3.0's own."""
    return _KINDS.get(var.type, var.type)


def integer_range(var: ScalarVariable) -> tuple[int, int]:
    """The values an integer variable's type can hold, which the C types would wrap
    otherwise: FMI 2.0's Integer and any Enumeration 32 bits (FMI 3.0's are 64, set as
    such), FMI 3.0's integer types by their names."""
    name = {"Integer": "Int32", "Enumeration": "Int32"}.get(var.type, var.type)
    bits = int(name.removeprefix("U").removeprefix("Int"))
    if name.startswith("U"):
        return 0, 2**bits - 1
    return -(2 ** (bits - 1)), 2 ** (bits - 1) - 1


def typed_getter(version: str, type_: str) -> tuple[str, Any]:
    """The raw getter of an FMI type other than Real (FMI 3.0: Float64) and the C type it
    fills: ``fmi2GetInteger``/``fmi2GetBoolean`` (both ``int``) in FMI 2.0, one
    ``fmi3GetXxx`` per type in FMI 3.0 (an Enumeration is read as Int64)."""
    if version == "2.0":
        return ("fmi2GetBoolean" if type_ == "Boolean" else "fmi2GetInteger"), ctypes.c_int
    name = "Int64" if type_ == "Enumeration" else type_
    return f"fmi3Get{name}", _FMI3_CTYPES[type_]


def recordable(var: ScalarVariable) -> bool:
    """Whether an output of this type is recorded: every type but String and Binary."""
    return var.type not in UNRECORDED_TYPES and var.type != "Clock"


def enumeration_items(var: ScalarVariable) -> dict[int, str]:
    """The values an Enumeration variable's declared type lists, with their names ({} for
    any other variable, or an enumeration whose items cannot be read)."""
    declared = getattr(var, "declaredType", None)
    if var.type != "Enumeration" or declared is None:
        return {}
    try:
        return {int(item.value): item.name for item in getattr(declared, "items", None) or ()}
    except (TypeError, ValueError):
        return {}


def is_real(var: ScalarVariable | None) -> bool:
    """Whether ``var`` is a Real (FMI 3.0: Float64) the master can exchange."""
    return var is not None and kind(var) == "Real"


@dataclass(frozen=True)
class Api:
    """What the master calls on an FMU of one FMI version."""

    version: str  # "2.0" or "3.0"
    platform: str  # the binaries folder of this platform
    get_real: str  # the raw per-step functions of the library
    set_real: str
    do_step: str

    def slave(
        self, md: ModelDescription, unzipdir: str, name: str, interface: str = CO_SIMULATION
    ) -> Any:
        """The fmpy object of one instance (not yet instantiated): FMU2Slave/FMU3Slave,
        or for Model Exchange FMU2Model/FMU3Model."""
        exchange = interface == MODEL_EXCHANGE
        cls = {
            ("2.0", False): FMU2Slave,
            ("2.0", True): FMU2Model,
            ("3.0", False): FMU3Slave,
            ("3.0", True): FMU3Model,
        }[(self.version, exchange)]
        return cls(
            guid=md.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=model_identifier(md, interface),
            instanceName=name,
        )

    def instantiate(self, slave: Any, functions: Any, logger: Logger) -> None:
        """Instantiate with logging on: FMI 2.0 through the shared callback struct
        ``functions``, FMI 3.0 through ``logger`` (kept on ``slave``, alive as it is)."""
        if self.version == "2.0":
            slave.instantiate(callbacks=functions, loggingOn=True)
            return

        def log(env, status, category, message) -> None:
            logger(int(status), message.decode(errors="replace") if message else "")

        if isinstance(slave, FMU3Model):
            slave.instantiate(loggingOn=True, logMessage=log)
            return
        slave.instantiate(
            loggingOn=True, eventModeUsed=False, earlyReturnAllowed=False, logMessage=log
        )

    def setup(self, slave: Any, start: float, stop: float) -> None:
        """FMI 2.0's ``fmi2SetupExperiment``; FMI 3.0 gives the times on entering
        initialization."""
        if self.version == "2.0":
            slave.setupExperiment(startTime=start, stopTime=stop)

    def enter_initialization(self, slave: Any, start: float, stop: float) -> None:
        if self.version == "2.0":
            slave.enterInitializationMode()
        else:
            slave.enterInitializationMode(startTime=start, stopTime=stop)

    def get_reals(self, slave: Any, vrs: list[int]) -> list[float]:
        """Read Reals (FMI 3.0: Float64s) outside the step loop's preallocated calls."""
        return (slave.getReal if self.version == "2.0" else slave.getFloat64)(vrs)

    def getter(self, slave: Any, var: ScalarVariable) -> Callable[[list], list]:
        """The fmpy getter of ``var``'s type (outside the step loop)."""
        if self.version == "2.0":
            names = {"Real": "getReal", "Boolean": "getBoolean", "String": "getString"}
            return getattr(slave, names.get(var.type, "getInteger"))
        name = "Int64" if var.type == "Enumeration" else var.type
        return getattr(slave, f"get{name}")

    def asked_to_end(self, slave: Any, status: int, flag: Any) -> bool:
        """Whether a step that returned ``status`` asked to end the run: FMI 2.0's
        ``fmi2Discard`` with ``fmi2GetBooleanStatus(fmi2Terminated)`` true (FMPy's
        ``simulateCS`` asks so), FMI 3.0's ``terminateSimulation`` (``flag``)."""
        if status > 2:  # fmi2Error/fmi3Error or worse: a failure, whatever the FMU says
            return False
        if self.version != "2.0":
            return bool(flag.value)
        if status != 2:
            return False
        try:
            return bool(slave.getBooleanStatus(fmi2Terminated))
        except FMICallException:  # an FMU that cannot say did not ask
            return False

    def last_successful_time(self, slave: Any, reported: Any, fallback: float) -> float:
        """After a discarded step that asked to end: the time the FMU reached (FMI 2.0's
        ``fmi2LastSuccessfulTime``, FMI 3.0's ``lastSuccessfulTime``), else ``fallback``
        (the step's start: not taken)."""
        if self.version != "2.0":
            return float(reported.value)
        try:
            return float(slave.getRealStatus(fmi2LastSuccessfulTime))
        except FMICallException:
            return fallback

    def setter(self, slave: Any, var: ScalarVariable) -> Callable[[list, list], Any]:
        """The fmpy setter of ``var``'s type."""
        if self.version == "2.0":
            names = {"Real": "setReal", "Boolean": "setBoolean", "String": "setString"}
            return getattr(slave, names.get(var.type, "setInteger"))
        name = "Int64" if var.type == "Enumeration" else var.type
        return getattr(slave, f"set{name}")

    def step_tail(self) -> tuple[tuple, Any, Any]:
        """The arguments of the raw ``doStep`` after (instance, t, h), preallocated, the
        flag an FMI 3.0 step sets to ask the master to end (``terminateSimulation``) and
        the time it says it reached (``lastSuccessfulTime``); both None in FMI 2.0."""
        if self.version == "2.0":
            return (1,), None, None  # noSetFMUStatePriorToCurrentPoint
        event, terminate, early, reached = (
            fmi3Boolean(),
            fmi3Boolean(),
            fmi3Boolean(),
            fmi3Float64(),
        )
        pointers = map(ctypes.byref, (event, terminate, early, reached))
        return (True, *pointers), terminate, reached

    def value_tail(self, n: int) -> tuple:
        """The arguments of the raw get/set after (instance, vrs, n, values): FMI 3.0's
        value count."""
        return () if self.version == "2.0" else (n,)


FMI2 = Api("2.0", fmpy.platform, "fmi2GetReal", "fmi2SetReal", "fmi2DoStep")
FMI3 = Api("3.0", fmpy.platform_tuple, "fmi3GetFloat64", "fmi3SetFloat64", "fmi3DoStep")


def major(md: ModelDescription) -> str | None:
    """ "2.0" or "3.0" for an FMI 2.0 or 3.x model description (FMI 3.0's schema allows
    ``3.0.1`` or ``3.0-rc1``), else None."""
    version = md.fmiVersion or ""
    if version == "2.0":
        return "2.0"
    return "3.0" if version.split(".")[0].split("-")[0] == "3" else None


def api(md: ModelDescription) -> Api:
    """The calls for the FMU described by ``md`` (read by
    :func:`cosim.fmi.fmu_files.model_description`, which refused every other version)."""
    return FMI2 if major(md) == "2.0" else FMI3


def free_instance(slave: Any) -> None:
    """Free the instance (either version), keeping its library loaded: unloading a
    pythonfmu library while the shared interpreter still holds objects it made corrupted
    the heap at exit."""
    name = "fmi3FreeInstance" if isinstance(slave, FMU3Slave | FMU3Model) else "fmi2FreeInstance"
    getattr(slave, name)(slave.component)


def call(inst_api: Api, fmi2: str, fmi3: str) -> str:
    """The name of one FMI call in the version of ``inst_api`` (for messages)."""
    return fmi2 if inst_api.version == "2.0" else fmi3


def interfaces(md: ModelDescription) -> list[str]:
    """The interfaces the FMU offers that the master runs, co-simulation first."""
    return [
        name
        for name, part in ((CO_SIMULATION, md.coSimulation), (MODEL_EXCHANGE, md.modelExchange))
        if part is not None
    ]


def chosen_interface(md: ModelDescription, wanted: str | None) -> str | None:
    """The interface a component runs: ``wanted`` if the FMU offers it (None if not),
    else co-simulation when offered, else Model Exchange."""
    offered = interfaces(md)
    if wanted is not None:
        return wanted if wanted in offered else None
    return offered[0] if offered else None


def model_identifier(md: ModelDescription, interface: str) -> str:
    """The library name of the FMU's ``interface``."""
    part = md.coSimulation if interface == CO_SIMULATION else md.modelExchange
    return str(part.modelIdentifier)


def unsupported(md: ModelDescription) -> str | None:
    """What the FMU needs that this master cannot do, or None: co-simulation or Model
    Exchange (not only Scheduled Execution), and in FMI 3.0 no clocks and no arrays."""
    if not interfaces(md):
        offered = "Scheduled Execution" if md.scheduledExecution is not None else "no interface"
        return f"offers only {offered}; the master runs co-simulation and Model Exchange FMUs"
    clocks = [v.name for v in md.modelVariables if v.type == "Clock" or v.clocks]
    if clocks:
        return (
            f"declares clocks ({_some(clocks)}): they need event mode, which the master does "
            "not run"
        )
    arrays = [v.name for v in md.modelVariables if v.dimensions]
    if arrays:
        return f"declares arrays ({_some(arrays)}); the master exchanges scalars only"
    return None


def _some(names: list[str]) -> str:
    return ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
