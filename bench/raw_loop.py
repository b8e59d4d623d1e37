"""A raw ctypes co-simulation loop, written for the benchmark: it shares no code with the master.

It loads the scenario's FMUs with fmpy, takes the ``fmi2SetReal``/``fmi2DoStep``/
``fmi2GetReal`` function pointers fmpy has typed, and runs the Gauss-Seidel loop over
preallocated ctypes arrays: per FMU and step one gather of its inputs, one SetReal, one
DoStep and one GetReal straight into its slice of the output buffer, then one row recorded.
It reads the scenario file itself (no ``base`` inheritance, default controller only).
"""

from __future__ import annotations

import ctypes
import shutil
import tempfile
import tomllib
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

FMU_DIR = Path(__file__).resolve().parents[1] / "build" / "fmus"


# The baseline reads the scenario file itself (its own small merge of ``base``, below) and
# drives fmpy directly: it must share no code with the master it is measured against.
def _merged(base: dict, over: dict) -> dict:
    out = dict(base)
    for key, value in over.items():
        both = isinstance(value, dict) and isinstance(out.get(key), dict)
        out[key] = _merged(out[key], value) if both else value
    return out


def read(scenario: Path) -> dict:
    """The scenario file's data, on top of the ``base`` it names (same folder)."""
    spec = tomllib.loads(scenario.read_text())
    if "base" in spec:
        spec = _merged(read(scenario.parent / spec.pop("base")), spec)
    return spec


def run(scenario: Path, fmu_dir: Path = FMU_DIR) -> np.ndarray:
    """Run ``scenario`` (a TOML file of ``scenarios/``); return the recorded outputs."""
    spec = read(scenario)
    controller = spec.get("controllers", {}).get(spec.get("default_controller", ""), {})
    h, stop = float(spec["step_size"]), float(spec["stop_time"])
    n = int(round(stop / h))
    names = list(spec["components"])
    slaves, mds, dirs = {}, {}, []
    try:
        offset, where = 0, {}
        for name in names:
            path = fmu_dir / f"{spec['components'][name]['fmu']}.fmu"
            md = read_model_description(str(path), validate=False)
            unzipdir = extract(str(path), tempfile.mkdtemp(prefix="bench-raw-"))
            dirs.append(unzipdir)
            slave = FMU2Slave(
                guid=md.guid,
                unzipDirectory=unzipdir,
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=name,
            )
            slave.instantiate()
            slave.setupExperiment(startTime=0.0)
            by_name = {v.name: v for v in md.modelVariables}
            params = {**spec["components"][name].get("parameters", {}), **controller.get(name, {})}
            for key, value in params.items():
                vr = [by_name[key].valueReference]
                if isinstance(value, bool):
                    slave.setBoolean(vr, [value])
                elif isinstance(value, str):
                    slave.setString(vr, [value])
                else:
                    slave.setReal(vr, [float(value)])
            outs = [v for v in md.modelVariables if v.causality == "output"]
            for i, v in enumerate(outs):
                where[(name, v.name)] = offset + i
            slaves[name], mds[name] = slave, (by_name, outs, offset)
            offset += len(outs)

        buffer = (ctypes.c_double * offset)()
        view = np.ctypeslib.as_array(buffer)
        plan = []
        for name in names:
            by_name, outs, start = mds[name]
            src, vrs = [], []
            for conn in spec["connections"]:
                if conn["to"] == name:
                    for var in conn["variables"]:
                        src.append(where[(conn["from"], var)])
                        vrs.append(by_name[var].valueReference)
            slave = slaves[name]
            in_vr = (ctypes.c_uint * len(vrs))(*vrs)
            in_val = (ctypes.c_double * len(vrs))()
            out_vr = (ctypes.c_uint * len(outs))(*(v.valueReference for v in outs))
            out_ptr = ctypes.cast(ctypes.byref(buffer, 8 * start), ctypes.POINTER(ctypes.c_double))
            plan.append(
                (
                    slave.component,
                    np.array(src, dtype=np.intp),
                    np.ctypeslib.as_array(in_val),
                    in_vr,
                    len(vrs),
                    in_val,
                    out_vr,
                    len(outs),
                    out_ptr,
                    slave.dll.fmi2SetReal,
                    slave.dll.fmi2DoStep,
                    slave.dll.fmi2GetReal,
                )
            )

        for name in names:
            slaves[name].enterInitializationMode()
        for _ in range(3):  # settle the initial outputs (the loop is acyclic once the plant
            for c, src, in_view, in_vr, nin, in_val, out_vr, nout, out_ptr, s, _d, g in plan:
                np.take(view, src, out=in_view)  # has no feedthrough)
                if nin and s(c, in_vr, nin, in_val):
                    raise RuntimeError("fmi2SetReal failed")
                if g(c, out_vr, nout, out_ptr):
                    raise RuntimeError("fmi2GetReal failed")
        for name in names:
            slaves[name].exitInitializationMode()

        data = np.empty((n + 1, offset))
        data[0] = view
        times = (np.arange(n) * h).tolist()
        for k in range(n):
            t = times[k]
            for c, src, in_view, in_vr, nin, in_val, out_vr, nout, out_ptr, s, d, g in plan:
                np.take(view, src, out=in_view)
                if nin and s(c, in_vr, nin, in_val):
                    raise RuntimeError("fmi2SetReal failed")
                if d(c, t, h, 1):
                    raise RuntimeError("fmi2DoStep failed")
                if g(c, out_vr, nout, out_ptr):
                    raise RuntimeError("fmi2GetReal failed")
            data[k + 1] = view
        for slave in slaves.values():
            slave.terminate()
        return data
    finally:
        for slave in slaves.values():
            slave.fmi2FreeInstance(slave.component)
        for d in dirs:
            shutil.rmtree(d, ignore_errors=True)
