"""The same scenario run by other FMI co-simulation engines: libcosim (OSP) and ecos.

Both load the FMUs built here, unchanged, wire them by the scenario's connections and set its
parameters; the result is a table with one column per ``component.variable`` output, one row
per communication point, as :func:`recorded` of our own master's result gives it.

* libcosim (``libcosimpy``): FMI 1.0 and 2.0 only (it crashes on an FMI 3.0 FMU, so
  those are refused first); fixed-step Jacobi, time in integer nanoseconds. It initializes
  (iterating the connections until the outputs settle) inside its first step, so its
  observer has no values at t0: that row is NaN.
* ecos (``ecospy``): FMI 2.0 and 3.0 (through fmi4c); fixed-step Jacobi; time accumulates
  as ``t += h`` in floating point. It reads outputs after it has passed the new values
  along the connections, so FMUs with direct feedthrough (the controllers, the allocation)
  show outputs recomputed for their new inputs; the plant and the reference, which have
  none, show the same values as ours.
"""

from __future__ import annotations

import ctypes
import glob
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cosim.api import prepare
from cosim.base import scratch
from cosim.base.errors import InputError, SimulationError
from cosim.config import paths
from cosim.config.fields import is_number
from cosim.config.names import renamed, theirs
from cosim.config.options import RunOptions, merged
from cosim.config.scenario import Scenario
from cosim.fmi.fmu_files import model_description, runs_exchanged
from cosim.fmi.versions import is_real
from cosim.run.results import Result


def recorded(result: Result) -> pd.DataFrame:
    """Our master's result with columns renamed ``component.variable`` (``time`` kept)."""
    df = result.to_dataframe()
    df.columns = ["time", *(f"{c}.{v}" for c, v in result.signals)]
    return df


def _variables(sc: Scenario) -> dict[str, dict]:
    """Each component's variables under the scenario's names (its names map applied; the
    value references stay the FMU's)."""
    return {
        c.name: {
            v.name: v for v in renamed(model_description(c.fmu), c.names, c.name).modelVariables
        }
        for c in sc.components
    }


def _refuse_model_exchange(sc: Scenario, engine: str) -> None:
    """libcosim and ecos run co-simulation FMUs only."""
    for comp in sc.components:
        if runs_exchanged(comp.fmu, comp.interface):
            raise InputError(
                f"{engine} runs co-simulation FMUs only: {comp.name} ({comp.fmu.name}) runs "
                "as Model Exchange"
            )


def _outputs(variables: dict[str, dict]) -> list[tuple[str, str]]:
    return [
        (comp, name)
        for comp, vs in variables.items()
        for name, v in vs.items()
        if v.causality == "output" and is_real(v)
    ]


#: The extra that installs the optional engines (``pip install 'auv-cosim[engines]'``).
EXTRA = "engines"


def need(module: str) -> None:
    """An :class:`InputError` naming the extra if the optional engine ``module``
    (``libcosimpy``, ``ecospy``) is not installed."""
    import importlib.util

    try:
        found = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a parent missing; a module blocked in sys.modules
        found = False
    if not found:
        raise InputError(
            f"{module}, an optional engine, is not installed: pip install 'auv-cosim[{EXTRA}]' "
            "(or pip install -e '.[engines]' in a clone)"
        )


def run_libcosim(scenario, options: RunOptions | None = None, **keywords: Any) -> pd.DataFrame:
    """Run a scenario with libcosimpy; ``options`` as :func:`cosim.api.prepare`."""
    need("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave

    _quiet_libcosim()
    sc = prepare(scenario, merged(options, keywords))
    _refuse_fmi3(sc)
    _refuse_model_exchange(sc, "libcosim")
    variables = _variables(sc)
    execution = CosimExecution.from_step_size(step_size=int(round(sc.step_size * 1e9)))
    for comp in sc.components:
        execution.add_local_slave(CosimLocalSlave(str(comp.fmu), comp.name))
    index = _libcosim_index(execution)
    for comp in sc.components:
        for name, value in comp.parameters.items():
            vr = variables[comp.name][name].valueReference
            if isinstance(value, bool):
                execution.boolean_initial_value(index[comp.name], vr, value)
            elif isinstance(value, str):
                execution.string_initial_value(index[comp.name], vr, value)
            else:
                execution.real_initial_value(index[comp.name], vr, float(value))
    for conn in sc.connections:
        execution.connect_real_variables(
            index[conn.source],
            variables[conn.source][conn.source_var].valueReference,
            index[conn.target],
            variables[conn.target][conn.target_var].valueReference,
        )
    return _libcosim_record(execution, sc, variables)


def run_libcosim_file(path: Path, sc: Scenario) -> pd.DataFrame:
    """Run an exported SSP archive's ``SystemStructure.ssd`` (extracted) or an
    ``OspSystemStructure.xml`` with libcosim's own loader; ``sc`` gives the grid."""
    need("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution

    _quiet_libcosim()
    _refuse_fmi3(sc)
    _refuse_model_exchange(sc, "libcosim")
    path = Path(path)
    if path.name == "OspSystemStructure.xml":
        execution = CosimExecution.from_osp_config_file(str(path))
    else:
        execution = CosimExecution.from_ssp_file(str(path))
    return _libcosim_record(execution, sc, _variables(sc))


def _refuse_fmi3(sc: Scenario) -> None:
    """libcosim cannot load FMI 3.0 FMUs (open-simulation-platform/libcosim#741): it
    crashed on them, so they are refused before it sees one."""
    for comp in sc.components:
        md = model_description(comp.fmu)
        if md.fmiVersion != "2.0":
            raise InputError(
                f"libcosim runs FMI 1.0 and 2.0 FMUs only: {comp.name} ({comp.fmu.name}) is "
                f"FMI {md.fmiVersion}"
            )


def _quiet_libcosim() -> None:
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)


def _libcosim_index(execution) -> dict[str, int]:
    return {info.name.decode(): info.index for info in execution.slave_infos()}


def _libcosim_record(execution, sc: Scenario, variables: dict[str, dict]) -> pd.DataFrame:
    from libcosimpy.CosimObserver import CosimObserver

    index = _libcosim_index(execution)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    outputs = _outputs(variables)
    groups = {
        comp: [variables[comp][v].valueReference for c, v in outputs if c == comp]
        for comp in variables
    }
    rows = [[np.nan] * len(outputs)]  # libcosim initializes in its first step: no t0 values
    for k in range(1, sc.n_steps + 1):
        if not execution.step():
            raise SimulationError(f"libcosim: step {k} failed")
        values = []
        for comp, vrs in groups.items():
            values += observer.last_real_values(index[comp], vrs)
        rows.append(values)
    data = np.column_stack(
        [sc.start_time + np.arange(sc.n_steps + 1) * sc.step_size, np.array(rows)]
    )
    return pd.DataFrame(data, columns=["time", *(f"{c}.{v}" for c, v in outputs)])


def load_ecospy():
    """Import ecospy, preloading the ``tbb`` wheel's libtbb (ecospy's library needs it)."""
    import sys

    need("ecospy")
    libs = sorted(glob.glob(os.path.join(sys.prefix, "lib", "libtbb.so*")))
    if libs:
        ctypes.CDLL(libs[0], mode=ctypes.RTLD_GLOBAL)
    import ecospy

    return ecospy


def run_ecos(scenario, options: RunOptions | None = None, **keywords: Any) -> pd.DataFrame:
    """Run a scenario with ecospy; ``options`` as :func:`cosim.api.prepare`."""
    ecospy = load_ecospy()
    sc = prepare(scenario, merged(options, keywords))
    _refuse_model_exchange(sc, "ecos")
    by_name = {c.name: c for c in sc.components}
    with ecospy.EcosSimulationStructure() as ss:
        for comp in sc.components:
            ss.add_model(comp.name, str(comp.fmu))
        for conn in sc.connections:  # ecos names variables: the FMUs' own names
            source = theirs(by_name[conn.source].names, conn.source_var)
            target = theirs(by_name[conn.target].names, conn.target_var)
            ss.make_real_connection(f"{conn.source}::{source}", f"{conn.target}::{target}")
        params = {
            f"{c.name}::{theirs(c.names, k)}": (float(v) if is_number(v) else v)
            for c in sc.components
            for k, v in c.parameters.items()
        }
        ss.add_parameter_set("scenario", params)
        with ecospy.EcosSimulation(structure=ss, step_size=sc.step_size) as sim:
            return _ecos_record(sim, sc, "scenario")


def run_ecos_ssp(path: Path, sc: Scenario) -> pd.DataFrame:
    """Run an exported SSP archive with ecos's own SSP loader; ``sc`` gives the grid."""
    from cosim.interop.ssp_writer import PARAMETER_SET

    ecospy = load_ecospy()
    _refuse_model_exchange(sc, "ecos")
    # ecos extracts the archive into an ecos_ssp_* folder of the temporary folder and
    # leaves it there: give it one of ours for the run, removed after
    own = scratch.hold("cosim-ecos-")  # locked: removed after a kill by the next command
    try:
        with paths.environment("TMPDIR", str(own)):
            with ecospy.EcosSimulation(ssp_path=str(path), step_size=sc.step_size) as sim:
                return _ecos_record(sim, sc, PARAMETER_SET)
    finally:
        scratch.release(own)


def _ecos_record(sim, sc: Scenario, parameter_set: str) -> pd.DataFrame:
    outputs = _outputs(_variables(sc))
    maps = {c.name: c.names for c in sc.components}
    keys = [f"{c}::{theirs(maps[c], v)}" for c, v in outputs]
    sim.init(sc.start_time, parameter_set)
    rows = []
    for k in range(sc.n_steps + 1):
        if k > 0:
            sim.step()
        rows.append([sim.get_real(key) for key in keys])
    sim.terminate()
    data = np.column_stack(
        [sc.start_time + np.arange(sc.n_steps + 1) * sc.step_size, np.array(rows)]
    )
    return pd.DataFrame(data, columns=["time", *(f"{c}.{v}" for c, v in outputs)])
