"""FMU state: get/set and serialize/deserialize restore everything that evolves.

A small host written here (not the master) steps the five FMUs of the helix with fmpy,
Gauss-Seidel in the scenario's order.
"""

from __future__ import annotations

import shutil
import tempfile

import numpy as np
import pytest
from conftest import SCENARIOS
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.api import prepare


class Host:
    """Five FMUs wired per the scenario, stepped on t_k = k h."""

    def __init__(self, fmu_dir):
        self.sc = prepare(SCENARIOS / "helix.toml", controller="hybrid")
        self.dirs, self.slaves, self.vrs = [], {}, {}
        for comp in self.sc.components:
            path = fmu_dir / comp.fmu.name
            md = read_model_description(str(path))
            unzip = extract(str(path), tempfile.mkdtemp())
            self.dirs.append(unzip)
            slave = FMU2Slave(
                guid=md.guid,
                unzipDirectory=unzip,
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=comp.name,
            )
            slave.instantiate()
            slave.setupExperiment(startTime=0.0)
            variables = {v.name: v for v in md.modelVariables}
            for name, value in comp.parameters.items():
                vr = [variables[name].valueReference]
                if isinstance(value, bool):
                    slave.setBoolean(vr, [value])
                elif isinstance(value, str):
                    slave.setString(vr, [value])
                else:
                    slave.setReal(vr, [float(value)])
            self.slaves[comp.name] = slave
            self.vrs[comp.name] = {v.name: v.valueReference for v in md.modelVariables}
        for slave in self.slaves.values():
            slave.enterInitializationMode()
            slave.exitInitializationMode()
        self.k = 0
        self.values = {}  # (component, variable) -> latest output
        for _ in range(3):  # propagate the initial outputs
            for name in self.slaves:
                self._set_inputs(name)
                self._get_outputs(name)

    def _set_inputs(self, name):
        conns = [c for c in self.sc.connections if c.target == name]
        if conns:
            self.slaves[name].setReal(
                [self.vrs[name][c.target_var] for c in conns],
                [self.values.get((c.source, c.source_var), 0.0) for c in conns],
            )

    def _get_outputs(self, name):
        wanted = sorted({c.source_var for c in self.sc.connections if c.source == name})
        for var, value in zip(
            wanted, self.slaves[name].getReal([self.vrs[name][v] for v in wanted])
        ):
            self.values[(name, var)] = value

    def run_to(self, t_end):
        h = self.sc.step_size
        rows = []
        while self.k * h < t_end - 1e-9:
            for name, slave in self.slaves.items():
                self._set_inputs(name)
                slave.doStep(currentCommunicationPoint=self.k * h, communicationStepSize=h)
                self._get_outputs(name)
            self.k += 1
            rows.append([self.values[key] for key in sorted(self.values)])
        return np.array(rows)

    def snapshot(self):
        return ({n: s.getFMUstate() for n, s in self.slaves.items()}, self.k, dict(self.values))

    def restore(self, snap):
        states, self.k, values = snap
        for n, s in self.slaves.items():
            s.setFMUstate(states[n])
        self.values = dict(values)

    def close(self):
        for s in self.slaves.values():
            s.terminate()
            s.fmi2FreeInstance(s.component)
        for d in self.dirs:
            shutil.rmtree(d, ignore_errors=True)


@pytest.fixture
def host(fmu_dir):
    h = Host(fmu_dir)
    yield h
    h.close()


def test_get_and_set_state_replays_identically(host):
    host.run_to(20.0)
    snap = host.snapshot()
    first = host.run_to(40.0)
    host.restore(snap)
    again = host.run_to(40.0)
    assert first.shape == (2000, len(host.values))
    assert np.array_equal(first, again)
    assert np.ptp(first[:, 0]) > 0  # the signals really moved in between


def test_serialized_state_replays_identically(host):
    host.run_to(20.0)
    blobs = {n: s.serializeFMUstate(s.getFMUstate()) for n, s in host.slaves.items()}
    k, values = host.k, dict(host.values)
    first = host.run_to(40.0)
    for n, s in host.slaves.items():
        assert isinstance(blobs[n], bytes) and len(blobs[n]) > 0
        s.setFMUstate(s.deSerializeFMUstate(blobs[n]))
    host.k, host.values = k, values
    assert np.array_equal(first, host.run_to(40.0))
