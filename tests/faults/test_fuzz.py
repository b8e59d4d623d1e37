"""Property-based fuzzing: the scenario loader and the FMUs' inputs never crash or hang.

Every example ends in either a result or the documented error: an ``InputError`` (exit 2)
from the loader, ``fmi2Discard`` with a logged reason from an FMU, never another exception,
``fmi2Error``/``fmi2Fatal`` or a crash.
"""

from __future__ import annotations

import json
import math
import tempfile
import tomllib
from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosim import api
from cosim.api import simulate
from cosim.base.errors import CosimError, InputError
from faults.helpers import SCENARIOS, helix_text, logged_instance

KEYS = sorted(
    {
        "name",
        "description",
        "start_time",
        "stop_time",
        "step_size",
        "algorithm",
        "order",
        "record",
        "components",
        "connections",
        "controllers",
        "default_controller",
        "base",
        "fmu",
        "parameters",
        "from",
        "to",
        "variables",
        "to_variables",
        "plant",
        "reference",
        "velocity",
        "x0",
        "path",
    }
)
numbers = (
    st.integers(min_value=-(2**63), max_value=2**63 - 1)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.sampled_from([0.0, -0.0, 1e308, -1e308, 5e-324, 1e-9, 0.01, 60.0, 1e12])
)
leaves = (
    numbers
    | st.booleans()
    | st.text(max_size=12)
    | st.sampled_from(
        ["helix", "AUVPlant", "gauss-seidel", "jacobi", "plant.x", "../x.fmu", "/etc/passwd"]
    )
)
keys = st.sampled_from(KEYS) | st.text(min_size=1, max_size=8)
trees = st.recursive(
    leaves,
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(keys, kids, max_size=5),
    max_leaves=25,
)


def toml(value) -> str:
    """A TOML value (inline tables and arrays) for a Python tree."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return (
            "nan"
            if math.isnan(value)
            else ("inf" if value > 0 else "-inf")
            if math.isinf(value)
            else repr(value)
        )
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml(v) for v in value) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {toml(v)}" for k, v in value.items()) + "}"


def document(tree: dict) -> str:
    return "".join(f"{json.dumps(k)} = {toml(v)}\n" for k, v in tree.items())


def _load(text: str, folder: Path):
    path = folder / "fuzz.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        return api.load(path)
    except InputError:
        return None


@pytest.mark.slow
@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tree=st.dictionaries(keys, trees, max_size=8))
def test_random_scenario_trees_load_or_fail_with_input_error(tree):
    with tempfile.TemporaryDirectory() as folder:
        _load(document(tree), Path(folder))


@settings(max_examples=300, deadline=None)
@given(text=st.text(max_size=300) | st.binary(max_size=300).map(lambda b: b.decode("latin-1")))
def test_random_text_loads_or_fails_with_input_error(text):
    with tempfile.TemporaryDirectory() as folder:
        _load(text, Path(folder))


HELIX = tomllib.loads(helix_text())
LEAF_PATHS = [(k,) for k, v in HELIX.items() if not isinstance(v, dict | list)] + [
    ("components", c, "parameters", p)
    for c, spec in HELIX["components"].items()
    for p in spec.get("parameters", {})
]


def _mutate(tree: dict, where: tuple, value):
    out = json.loads(json.dumps(tree))
    node = out
    for key in where[:-1]:
        node = node[key]
    if value is _DELETE:
        node.pop(where[-1], None)
    else:
        node[where[-1]] = value
    return out


_DELETE = object()


@settings(max_examples=300, deadline=None)
@given(where=st.sampled_from(LEAF_PATHS), value=leaves | st.just(_DELETE))
def test_one_changed_value_in_the_helix_loads_or_fails_with_input_error(where, value):
    with tempfile.TemporaryDirectory() as folder:
        _load(document(_mutate(HELIX, where, value)), Path(folder))


PLANT_PARAMETERS = ["m11", "m33", "d11", "d33q", "x0", "psi0", "Tm", "X_ext", "N_ext"]


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(
    name=st.sampled_from(PLANT_PARAMETERS),
    value=st.floats(allow_nan=False, allow_infinity=False)
    | st.sampled_from([0.0, -1.0, 1e300, -1e300, 1e-300]),
)
def test_any_finite_plant_parameter_gives_a_result_or_a_clear_failure(fmu_dir, name, value):
    sc = api.load(SCENARIOS / "helix.toml").with_options(stop=0.05)
    from dataclasses import replace

    sc = replace(
        sc,
        components=tuple(
            replace(c, parameters={**c.parameters, name: value}) if c.name == "plant" else c
            for c in sc.components
        ),
    )
    try:
        result, _ = simulate(sc)
        assert result.data.shape[0] == 6
    except CosimError as exc:
        assert str(exc).count("\n") == 0 and str(exc)


@pytest.fixture(
    scope="module",
    params=[
        "ReferenceTrajectory",
        "NeuroVelocityController",
        "AdaptiveSMC",
        "ThrusterAllocation",
        "AUVPlant",
    ],
)
def instance(request, fmu_dir):
    """One instance of each FMU, with its inputs and outputs and its log."""
    log: list[tuple[int, str]] = []
    with logged_instance(
        fmu_dir / f"{request.param}.fmu",
        "fuzz",
        lambda status, message: log.append((status, message)),
        folder=fmu_dir,
    ) as (slave, md):
        inputs = [
            v.valueReference
            for v in md.modelVariables
            if v.causality in ("input", "parameter") and v.type == "Real"
        ]
        outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
        yield slave, inputs, outputs, log


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_random_inputs_through_fmi_give_outputs_or_a_logged_discard(instance, data):
    slave, inputs, outputs, log = instance
    values = data.draw(
        st.lists(
            st.floats(allow_nan=True, allow_infinity=True)
            | st.sampled_from([0.0, 1e308, -1e308, 5e-324]),
            min_size=len(inputs),
            max_size=len(inputs),
        )
    )
    slave.reset()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal(inputs, values)
    slave.exitInitializationMode()
    slave.getReal(outputs)
    log.clear()
    try:
        slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    except FMICallException as exc:
        assert exc.status == 2, exc  # fmi2Discard: never fmi2Error or fmi2Fatal
        assert log and log[-1][0] == 3 and log[-1][1]  # with its reason, as an error
    slave.getReal(outputs)  # still answers
    slave.terminate()
