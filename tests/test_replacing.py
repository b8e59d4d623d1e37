"""A component that replaces several of its base's (cosim.config.replacing), read from scenario
files alone: no FMU is built or opened."""

from __future__ import annotations

import pytest
from conftest import run_cli

from cosim import api
from cosim.base.errors import InputError
from cosim.config import scenario as scenarios
from cosim.config.events import Event
from cosim.config.parameters import ParameterSet

BASE = """
stop_time = 1.0
step_size = 0.1
record = ["a.y", "b.y", "c.y", "b.z"]
[components.src]
fmu = "Src"
[components.a]
fmu = "A"
parameters = { k = 1.0, shared = 2.0 }
[components.b]
fmu = "B"
parameters = { shared = 2.0, m = 3.0 }
[components.c]
fmu = "C"
[controllers.fast]
a = { k = 5.0 }
b = { m = 6.0 }
[[connections]]
from = "src"
to = "a"
variables = ["x", "v"]
[[connections]]
from = "src"
to = "b"
variables = ["v"]
[[connections]]
from = "a"
to = "b"
variables = ["y"]
to_variables = ["u"]
[[connections]]
from = "b"
to = "c"
variables = ["y"]
[[events]]
name = "kick"
at = 0.5
target = "a.k"
set = 2.0
"""
ONE = """
base = "base.toml"
name = "one"
[components.ab]
fmu = "AB"
replaces = ["a", "b"]
parameters = { m = 4.0 }
"""


def _load(tmp_path, child: str = ONE, base: str = BASE) -> scenarios.Scenario:
    (tmp_path / "base.toml").write_text(base)
    (tmp_path / "one.toml").write_text(child)
    return api.load(tmp_path / "one.toml")


def test_it_steps_where_the_first_it_replaces_stepped(tmp_path):
    sc = _load(tmp_path)
    assert [c.name for c in sc.components] == ["src", "ab", "c"]
    assert sc.aliases == {"a": "ab", "b": "ab"}
    ordered = BASE.replace("record =", 'order = ["c", "b", "src", "a"]\nrecord =')
    assert [c.name for c in _load(tmp_path, base=ordered).components] == ["c", "ab", "src"]


def test_its_wiring_is_theirs_without_what_runs_inside_it(tmp_path):
    sc = _load(tmp_path)
    assert [str(c) for c in sc.connections] == [
        "src.x -> ab.x",
        "src.v -> ab.v",  # reached twice (src -> a and src -> b), kept once
        "ab.y -> c.y",  # a -> b is inside ab
    ]
    assert sc.record == ("ab.y", "c.y", "ab.z")


def test_their_parameters_and_controllers_are_its_own(tmp_path):
    sc = _load(tmp_path)
    assert sc.component("ab").parameters == {"k": 1.0, "shared": 2.0, "m": 4.0}  # its own win
    assert sc.controllers["fast"] == {"ab": {"k": 5.0, "m": 6.0}}
    assert sc.component("a").name == "ab"  # an old name finds it
    sc = sc.with_parameters(ParameterSet({"a.k": 7.0, "b.m": 8.0, "c.q": 1.0}, "--set"))
    assert sc.component("ab").parameters["k"] == 7.0
    assert sc.component("ab").parameters["m"] == 8.0
    assert sc.component("ab").set_by("k") == "--set"


def test_events_and_input_tables_act_on_it(tmp_path):
    sc = _load(tmp_path)
    assert [e.target for e in sc.events] == ["ab.k"]
    more = Event(name="hold", at=0.2, target="src.v -> b.v", action="hold")
    assert sc.with_events([more]).events[-1].target == "src.v -> ab.v"
    inner = Event(name="cut", at=0.2, target="a.y -> b.u", action="hold")
    with pytest.raises(InputError, match="the connection a.y -> b.u is inside 'ab' here"):
        sc.with_events([inner])


SECOND = '\n[components.c2]\nfmu = "C2"\nreplaces = '


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ('replaces = "a"', "components.ab.replaces must be a non-empty list of component names"),
        ("replaces = []", "must be a non-empty list"),
        ('replaces = ["a", 1]', "must be a non-empty list"),
        ('replaces = ["a", "zz"]', "no other component 'zz' to replace"),
        ('replaces = ["ab"]', "no other component 'ab' to replace"),
        ('replaces = ["a", "b"]' + SECOND + '["b"]', "'b' is replaced twice"),
        ('replaces = ["a", "b"]' + SECOND + '["ab"]', "'ab' replaces components itself"),
    ],
)
def test_a_bad_replaces_is_an_error_naming_it(tmp_path, change, message):
    child = ONE.replace('replaces = ["a", "b"]', change)
    with pytest.raises(InputError, match=message):
        _load(tmp_path, child)


def test_two_values_for_one_parameter_is_an_error(tmp_path):
    base = BASE.replace("parameters = { shared = 2.0, m = 3.0 }", "parameters = { shared = 9.0 }")
    with pytest.raises(
        InputError, match=r"shared is given twice: a.shared = 2.0 and b.shared = 9.0"
    ):
        _load(tmp_path, base=base)
    clash = BASE.replace("b = { m = 6.0 }", "b = { k = 6.0 }")
    with pytest.raises(
        InputError, match=r"controllers.fast: k is given twice: a.k = 5.0 and b.k = 6.0"
    ):
        _load(tmp_path, base=clash)
    sc = _load(tmp_path)
    with pytest.raises(InputError, match=r"--set: k is given twice: a.k = 1.0 and b.k = 2.0"):
        sc.with_parameters(ParameterSet({"a.k": 1.0, "b.k": 2.0}, "--set"))
    same = sc.with_parameters(ParameterSet({"a.k": 1.5, "b.k": 1.5}, "--set"))
    assert same.component("ab").parameters["k"] == 1.5


def test_two_sources_for_one_of_its_inputs_is_an_error(tmp_path):
    base = BASE.replace('from = "src"\nto = "b"', 'from = "c"\nto = "b"')
    with pytest.raises(InputError, match="input ab.v is connected twice"):
        _load(tmp_path, base=base)


def test_a_scenario_without_replaces_is_untouched(tmp_path):
    (tmp_path / "base.toml").write_text(BASE)
    sc = api.load(tmp_path / "base.toml")
    assert sc.aliases == {}
    assert [c.name for c in sc.components] == ["src", "a", "b", "c"]
    assert len(sc.connections) == 5


def test_on_the_command_line_a_bad_one_is_one_line_and_exit_2(tmp_path):
    (tmp_path / "base.toml").write_text(BASE)
    (tmp_path / "one.toml").write_text(ONE.replace('["a", "b"]', '["a", "zz"]'))
    done = run_cli("run", str(tmp_path / "one.toml"), "--out", str(tmp_path / "o.csv"))
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "no other component 'zz' to replace" in done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["base.toml", "one.toml"]
