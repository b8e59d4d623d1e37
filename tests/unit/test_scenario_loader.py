"""The scenario loader on its own (no FMU is built or opened): every key is checked, and a
bad one is an InputError whose message names the file and the key. The command line's
one line and exit 2 for the same errors are tested in tests/test_bad_input.py."""

from __future__ import annotations

from pathlib import Path

import pytest

from cosim.base.errors import InputError
from cosim.config import scenario as scenarios
from cosim.config.catalog import BARE, Catalog

BASE = """
name = "tiny"
stop_time = 1.0
step_size = 0.1

[components.a]
fmu = "A"
parameters = { k = 1.0, on = true, label = "x" }

[components.b]
fmu = "B"
role = "plant"

[[connections]]
from = "a"
to = "b"
variables = ["y"]
to_variables = ["u"]

[controllers.fast]
a = { k = 2.0 }

[controllers.slow]
a = { k = 0.5 }
"""
CATALOG = Catalog(metric_options={"after": "finite", "tol": "positive"})


def _load(tmp_path: Path, old: str = "", new: str = "", extra: str = ""):
    text = BASE
    if old:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = tmp_path / "tiny.toml"
    path.write_text(text + extra)
    return scenarios.load(path, CATALOG)


def test_the_base_reads_as_written(tmp_path):
    sc = _load(tmp_path)
    assert sc.name == "tiny" and (sc.start_time, sc.stop_time, sc.step_size) == (0.0, 1.0, 0.1)
    assert [c.name for c in sc.components] == ["a", "b"]
    assert sc.component("a").parameters == {"k": 1.0, "on": True, "label": "x"}
    assert sc.component("a").fmu.name == "A.fmu" and sc.component("b").role == "plant"
    assert [str(c) for c in sc.connections] == ["a.y -> b.u"]
    assert sc.controllers == {"fast": {"a": {"k": 2.0}}, "slow": {"a": {"k": 0.5}}}
    assert sc.default_controller is None and len(sc.sha256) == 64


TOP = 'name = "tiny"'
A = 'fmu = "A"'
CONNECTION = 'from = "a"'


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (TOP, f"{TOP}\nbogus = 1", r"tiny\.toml: unknown key 'bogus'"),
        (A, f"{A}\nbogus = 1", r"components\.a: unknown key 'bogus'"),
        (CONNECTION, f"{CONNECTION}\nbogus = 1", r"connections\[0\]: unknown key 'bogus'"),
        ("stop_time = 1.0\n", "", r"missing key 'stop_time'"),
        (A, "", r"components\.a: missing key 'fmu'"),
        ('variables = ["y"]\n', "", r"connections\[0\]: missing key 'variables'"),
        (TOP, 'name = "a/b"', r"name 'a/b' must be a plain name"),
        ("stop_time = 1.0", 'stop_time = "1"', r"stop_time must be a number, not '1'"),
        ("stop_time = 1.0", "stop_time = true", r"stop_time must be a number, not True"),
        ("stop_time = 1.0", "stop_time = nan", r"stop_time must be finite"),
        ("step_size = 0.1", "step_size = 0.0", r"step_size must be positive"),
        ("step_size = 0.1", "step_size = 0.3", r"whole number of steps"),
        (TOP, f'{TOP}\nalgorithm = "newton"', r"algorithm must be one of gauss-seidel, jacobi"),
        ("[components.b]", "[components.parameter_set]", r"'parameter_set' is a reserved name"),
        ("[components.b]", '[components."b.c"]', r"must be a component name"),
        ('role = "plant"', "role = 3", r"components\.b\.role must be a non-empty string"),
        ('to = "b"', 'to = "c"', r"connections\[0\]: unknown component 'c'"),
        ('to_variables = ["u"]', 'to_variables = ["u", "v"]', r"to_variables must be as long"),
        ('variables = ["y"]', "variables = []", r"variables must be a non-empty list of strings"),
        ("[controllers.fast]\na", "[controllers.fast]\nc", r"controllers\.fast: unknown compon"),
        ("[controllers.fast]", '[controllers."a b"]', r"controller name 'a b' must be a plain"),
    ],
)
def test_a_bad_key_is_named(tmp_path, old, new, message):
    with pytest.raises(InputError, match=message):
        _load(tmp_path, old, new)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ('order = ["a"]\n', r"order must list every component exactly once"),
        ('order = ["b", "a", "a"]\n', r"order must list every component exactly once"),
        ('record = ["a"]\n', r"record entry 'a' must be 'component\.variable'"),
        ('record = ["c.x"]\n', r"record entry 'c\.x' must be"),
        ('default_controller = "medium"\n', r"default_controller 'medium' is not in controllers"),
        ("description = 3\n", r"description must be a string"),
        ("[metrics]\nwindow = 2.0\n", r"metrics: unknown key 'window'"),
        ("[metrics]\ntol = 0.0\n", r"metrics\.tol must be positive"),
        ('[metrics]\nafter = "late"\n', r"metrics\.after must be a number"),
        (
            '[[connections]]\nfrom = "a"\nto = "b"\nvariables = ["z"]\nto_variables = ["u"]\n',
            r"input b\.u is connected twice",
        ),
        ('[[events]]\nname = "e"\nat = 0.5\ntarget = "a.k"\n', r"exactly one action"),
        (
            '[[events]]\nname = "e"\nat = 0.5\ntarget = "a.y -> b.u"\nadd = 1.0\n',
            r"'add' does not act on a connection",
        ),
        (
            '[[events]]\nname = "e"\nat = 0.5\nuntil = 0.2\ntarget = "a.k"\nset = 1.0\n',
            r"until = 0\.2 is not after at = 0\.5",
        ),
    ],
    ids=lambda v: v.split("\n")[0][:30] if "\n" in v else v[:30],
)
def test_a_bad_table_is_named(tmp_path, extra, message):
    # top-level keys before the first table, tables after the others
    tables = extra.startswith(("[[", "[metrics]"))
    text = (
        BASE + "\n" + extra
        if tables
        else BASE.replace("[components.a]", extra + "\n[components.a]")
    )
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        scenarios.load(path, CATALOG)


def test_connections_must_be_an_array_of_tables(tmp_path):
    block = '[[connections]]\nfrom = "a"\nto = "b"\nvariables = ["y"]\nto_variables = ["u"]\n'
    assert BASE.count(block) == 1
    text = BASE.replace(block, "").replace(TOP, f'{TOP}\nconnections = "a.y -> b.u"')
    (tmp_path / "tiny.toml").write_text(text)
    with pytest.raises(InputError, match=r"connections must be an array of tables"):
        scenarios.load(tmp_path / "tiny.toml", CATALOG)


def test_the_order_and_record_are_kept(tmp_path):
    text = BASE.replace("[components.a]", 'order = ["b", "a"]\nrecord = ["b.x"]\n\n[components.a]')
    (tmp_path / "tiny.toml").write_text(text)
    sc = scenarios.load(tmp_path / "tiny.toml", CATALOG)
    assert [c.name for c in sc.components] == ["b", "a"] and sc.record == ("b.x",)


def test_an_fmu_or_a_file_outside_the_scenarios_folder_is_refused(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (tmp_path / "table.csv").write_text("time,x\n0,1\n")
    outside = BASE.replace('fmu = "A"', 'fmu = "../A.fmu"')
    (mine / "tiny.toml").write_text(outside)
    with pytest.raises(InputError, match=r"outside the scenario's folder and the build folder"):
        scenarios.load(mine / "tiny.toml", BARE)
    by_file = BASE.replace('label = "x"', 'label = { file = "../table.csv" }')
    (mine / "tiny.toml").write_text(by_file)
    with pytest.raises(InputError, match=r"outside the scenario's folder; give such a file"):
        scenarios.load(mine / "tiny.toml", BARE)
    (mine / "table.csv").write_text("time,x\n0,1\n")
    (mine / "tiny.toml").write_text(by_file.replace("../table.csv", "table.csv"))
    label = scenarios.load(mine / "tiny.toml", BARE).component("a").parameters["label"]
    assert label == str((mine / "table.csv").resolve())


def test_malformed_toml_names_the_file(tmp_path):
    (tmp_path / "broken.toml").write_text('name = "unterminated\n')
    with pytest.raises(InputError, match=r"broken\.toml: not valid TOML"):
        scenarios.load(tmp_path / "broken.toml", BARE)
    (tmp_path / "latin.toml").write_bytes(b'name = "caf\xe9"\n')
    with pytest.raises(InputError, match=r"latin\.toml: not valid TOML"):
        scenarios.load(tmp_path / "latin.toml", BARE)


def test_a_child_changes_its_bases_tables_key_by_key(tmp_path):
    (tmp_path / "_base.toml").write_text(BASE)
    (tmp_path / "child.toml").write_text(
        'base = "_base.toml"\nname = "child"\nstop_time = 2.0\n'
        "[components.a]\nparameters = { k = 3.0 }\n"
    )
    sc = scenarios.load(tmp_path / "child.toml", BARE)
    assert sc.name == "child" and sc.stop_time == 2.0 and sc.description == ""
    assert sc.component("a").parameters == {"k": 3.0, "on": True, "label": "x"}
    assert sc.component("a").fmu.name == "A.fmu"


def test_the_digest_covers_the_base(tmp_path):
    (tmp_path / "_base.toml").write_text(BASE)
    (tmp_path / "child.toml").write_text('base = "_base.toml"\nname = "child"\n')
    before = scenarios.load(tmp_path / "child.toml", BARE).sha256
    (tmp_path / "_base.toml").write_text(BASE.replace("k = 1.0", "k = 1.5"))
    assert scenarios.load(tmp_path / "child.toml", BARE).sha256 != before
