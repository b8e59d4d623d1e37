"""FMU state: get/set and serialize/deserialize restore everything that evolves, and reset
starts afresh, in FMI 2.0 and in FMI 3.0.

A small host written here (not the master) steps the five FMUs of the helix with fmpy,
Gauss-Seidel in the scenario's order, and the three of the helix with the controller as one
FMU (AUVController).
"""

from __future__ import annotations

import shutil
import tempfile

import numpy as np
import pytest
from conftest import SCENARIOS
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from cosim.api import prepare


class Host:
    """The FMUs of ``scenario`` wired per the scenario, stepped on t_k = k h."""

    def __init__(self, fmu_dir, version, scenario="helix", controller="hybrid"):
        self.sc = prepare(SCENARIOS / f"{scenario}.toml", controller=controller)
        self.version = version
        self.dirs, self.slaves, self.vrs = [], {}, {}
        for comp in self.sc.components:
            path = fmu_dir / comp.fmu.name
            md = read_model_description(str(path))
            assert md.fmiVersion == f"{version}.0"
            unzip = extract(str(path), tempfile.mkdtemp())
            self.dirs.append(unzip)
            slave = (FMU2Slave if version == 2 else FMU3Slave)(
                guid=md.guid,
                unzipDirectory=unzip,
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=comp.name,
            )
            slave.instantiate()
            self.slaves[comp.name] = slave
            self.vrs[comp.name] = {v.name: v.valueReference for v in md.modelVariables}
        self.initialize()

    def initialize(self):
        """Set up, set the parameters, initialize, propagate the initial outputs."""
        for comp in self.sc.components:
            slave, vrs = self.slaves[comp.name], self.vrs[comp.name]
            if self.version == 2:
                slave.setupExperiment(startTime=0.0)
            for name, value in comp.parameters.items():
                if isinstance(value, bool):
                    slave.setBoolean([vrs[name]], [value])
                elif isinstance(value, str):
                    slave.setString([vrs[name]], [value])
                else:
                    self.set_real(slave, [vrs[name]], [float(value)])
        for slave in self.slaves.values():
            slave.enterInitializationMode()
            slave.exitInitializationMode()
        self.k = 0
        self.values = {}  # (component, variable) -> latest output
        for _ in range(3):  # propagate the initial outputs
            for name in self.slaves:
                self._set_inputs(name)
                self._get_outputs(name)

    def set_real(self, slave, vrs, values):
        (slave.setReal if self.version == 2 else slave.setFloat64)(vrs, values)

    def get_real(self, slave, vrs):
        return (slave.getReal if self.version == 2 else slave.getFloat64)(vrs)

    def _set_inputs(self, name):
        conns = [c for c in self.sc.connections if c.target == name]
        if conns:
            self.set_real(
                self.slaves[name],
                [self.vrs[name][c.target_var] for c in conns],
                [self.values.get((c.source, c.source_var), 0.0) for c in conns],
            )

    def _get_outputs(self, name):
        wanted = sorted({c.source_var for c in self.sc.connections if c.source == name})
        for var, value in zip(
            wanted, self.get_real(self.slaves[name], [self.vrs[name][v] for v in wanted])
        ):
            self.values[(name, var)] = value

    def run_to(self, t_end):
        h = self.sc.step_size
        rows = []
        while self.k * h < t_end - 1e-9:
            for name, slave in self.slaves.items():
                self._set_inputs(name)
                # False: the host goes back to earlier states (FMI 2.0 4.2.4, 3.0 4.2.1)
                slave.doStep(self.k * h, h, noSetFMUStatePriorToCurrentPoint=False)
                self._get_outputs(name)
            self.k += 1
            rows.append([self.values[key] for key in sorted(self.values)])
        return np.array(rows)

    def get_state(self, slave):
        return slave.getFMUstate() if self.version == 2 else slave.getFMUState()

    def set_state(self, slave, state):
        (slave.setFMUstate if self.version == 2 else slave.setFMUState)(state)

    def serialize(self, slave, state):
        return (slave.serializeFMUstate if self.version == 2 else slave.serializeFMUState)(state)

    def deserialize(self, slave, blob):
        if self.version == 2:
            return slave.deSerializeFMUstate(blob)
        return slave.deserializeFMUState(blob)

    def snapshot(self):
        states = {n: self.get_state(s) for n, s in self.slaves.items()}
        return states, self.k, dict(self.values)

    def restore(self, snap):
        states, self.k, values = snap
        for n, s in self.slaves.items():
            self.set_state(s, states[n])
        self.values = dict(values)

    def reset(self):
        """fmi2Reset/fmi3Reset every FMU, then initialize again from the start."""
        for s in self.slaves.values():
            s.reset()
        self.values = {}
        self.initialize()

    def close(self):
        for s in self.slaves.values():
            s.terminate()
            getattr(s, f"fmi{self.version}FreeInstance")(s.component)
        for d in self.dirs:
            shutil.rmtree(d, ignore_errors=True)


@pytest.fixture(
    params=[
        (2, "helix", "hybrid"),
        (3, "helix", "hybrid"),
        (2, "helix-controller", "hybrid"),
        (3, "helix-controller", "hybrid"),
        (2, "broken-line-current", "hybrid-current"),  # with the current observer's state
    ],
    ids=["fmi2", "fmi3", "fmi2-controller", "fmi3-controller", "fmi2-current"],
)
def host(request, fmu_dir):
    version, scenario, controller = request.param
    folder = fmu_dir if version == 2 else request.getfixturevalue("fmu3_dir")
    h = Host(folder, version, scenario, controller)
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
    blobs = {n: host.serialize(s, host.get_state(s)) for n, s in host.slaves.items()}
    k, values = host.k, dict(host.values)
    first = host.run_to(40.0)
    for n, s in host.slaves.items():
        assert isinstance(blobs[n], bytes) and len(blobs[n]) > 0
        host.set_state(s, host.deserialize(s, blobs[n]))
    host.k, host.values = k, values
    assert np.array_equal(first, host.run_to(40.0))


def test_reset_starts_afresh(host):
    first = host.run_to(10.0)
    host.reset()
    assert host.k == 0
    assert np.array_equal(first, host.run_to(10.0))


def test_fmi3_time_is_the_fmus_time(fmu3_dir):
    """FMI 3.0's independent variable ``time`` reads as the FMU's time."""
    host = Host(fmu3_dir, 3)
    try:
        host.run_to(1.0)
        for name, slave in host.slaves.items():
            assert host.get_real(slave, [host.vrs[name]["time"]]) == [pytest.approx(1.0)]
    finally:
        host.close()


def test_fmi3_state_replays_the_fmi2_run(fmu_dir, fmu3_dir):
    """Both versions' hosts give the same trajectory, bit for bit."""
    hosts = [Host(fmu_dir, 2), Host(fmu3_dir, 3)]
    try:
        runs = [h.run_to(10.0) for h in hosts]
        assert np.array_equal(*runs)
    finally:
        for h in hosts:
            h.close()
