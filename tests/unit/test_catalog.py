"""The loaders are handed what they know of the plugins (a Catalog): reading a scenario
loads no plugin, and what a scenario may say follows the catalog it is read with."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from cosim import api
from cosim.base.errors import InputError
from cosim.config import scenario as scenarios
from cosim.config.catalog import BARE, Catalog

SCENARIO = """
name = "tiny"
stop_time = 1.0
step_size = 0.1
[metrics]
after = 0.5
[components.a]
fmu = "A"
"""


def _write(folder: Path, text: str = SCENARIO, name: str = "tiny.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def test_reading_a_scenario_loads_no_plugin(tmp_path):
    path = _write(tmp_path, SCENARIO.replace("[metrics]\nafter = 0.5\n", ""))
    code = textwrap.dedent(
        f"""
        import sys
        from cosim.base import plugins
        from cosim.config import scenario
        from cosim.config.catalog import BARE
        sc = scenario.load({str(path)!r}, BARE)
        assert sc.name == "tiny", sc.name
        assert not plugins._REGISTRY, "the registry was built"
        study = sorted(m for m in sys.modules if m.split(".")[0] in ("auv", "auv_study"))
        assert not study, study
        print("ok")
        """
    )
    env = {k: v for k, v in os.environ.items() if k != "COSIM_PLUGINS"}  # the entry points
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"


def test_metric_options_are_the_catalogs(tmp_path):
    path = _write(tmp_path)
    with pytest.raises(InputError, match=r"metrics: unknown key 'after'"):
        scenarios.load(path, BARE)
    mine = Catalog(metric_options={"after": "positive"})
    assert scenarios.load(path, mine).metric_options == {"after": 0.5}
    negative = _write(tmp_path, SCENARIO.replace("after = 0.5", "after = -1.0"), "neg.toml")
    with pytest.raises(InputError, match=r"metrics\.after"):
        scenarios.load(negative, mine)
    assert scenarios.load(negative, Catalog(metric_options={"after": "finite"})).metric_options


def test_named_scenarios_and_commands_are_the_catalogs(tmp_path, monkeypatch):
    monkeypatch.delenv("COSIM_SCENARIO_DIR", raising=False)
    _write(tmp_path)
    _write(tmp_path, SCENARIO.replace("tiny", "run"), "run.toml")
    with pytest.raises(InputError, match=r"unknown scenario 'tiny'.*known: none"):
        scenarios.resolve("tiny", BARE)
    mine = Catalog(scenario_folders=(tmp_path,), commands=("run",))
    assert scenarios.resolve("tiny", mine) == tmp_path / "tiny.toml"
    assert scenarios.available(mine) == ["run", "tiny"]
    with pytest.raises(InputError, match=r"'run' is a command, not a scenario"):
        scenarios.resolve("run", mine)
    monkeypatch.setenv("COSIM_SCENARIO_DIR", str(tmp_path))  # the environment's come first
    assert scenarios.available(BARE) == ["run", "tiny"]


def test_a_base_is_found_in_the_catalogs_folders(tmp_path):
    shared, mine = tmp_path / "shared", tmp_path / "mine"
    shared.mkdir()
    mine.mkdir()
    _write(shared, SCENARIO, "_base.toml")
    child = _write(mine, 'base = "_base.toml"\nname = "child"\n', "child.toml")
    with pytest.raises(InputError, match=r"base '_base.toml' not found"):
        scenarios.load(child, BARE)
    sc = scenarios.load(
        child, Catalog(scenario_folders=(shared,), metric_options={"after": "positive"})
    )
    assert sc.name == "child" and sc.stop_time == 1.0


def test_the_apis_catalog_is_the_registrys():
    from cosim.base import plugins

    catalog = api.catalog()
    registry = plugins.registry()
    assert catalog.scenario_folders == tuple(registry.scenario_folders)
    assert catalog.commands == (*plugins.ENGINE_COMMANDS, *registry.commands)
    assert dict(catalog.metric_options) == registry.metric_options()
