"""The engine's folders by layer: the step loop in one folder, nothing flat beside it, and
every module's name from before the layers still importing as the same module."""

from __future__ import annotations

import importlib
from pathlib import Path

import cosim

SRC = Path(cosim.__file__).parent
LAYERS = ("base", "config", "fmi", "run", "interop", "tools", "campaigns", "cli")


def test_the_engine_is_folders_by_layer_with_only_the_api_beside_them():
    top = sorted(p.name for p in SRC.glob("*.py"))
    assert top == ["__init__.py", "__main__.py", "api.py"]
    folders = sorted(p.name for p in SRC.iterdir() if p.is_dir() and p.name != "__pycache__")
    assert folders == sorted(LAYERS)
    loop = {p.stem for p in (SRC / "run").glob("*.py")}
    assert {"master", "system", "algorithms", "observers", "event_runner"} <= loop


def test_the_old_module_names_import_as_the_moved_modules():
    for old, new in cosim.MOVED.items():
        module = importlib.import_module(f"cosim.{old}")
        assert module is importlib.import_module(f"cosim.{new}"), old
        assert getattr(cosim, old) is module
    from cosim.engines import load_ecospy, run_libcosim  # the documented API
    from cosim.pages import campaign_body

    from cosim import sweep

    assert sweep.__name__ == "cosim.campaigns.sweep"
    assert run_libcosim.__module__ == load_ecospy.__module__ == "cosim.interop.engines"
    assert campaign_body.__module__ == "cosim.campaigns.pages"


def test_every_moved_module_is_named_and_the_new_packages_are_not_shadowed():
    moved = {
        f"{layer}.{p.stem}"
        for layer in LAYERS
        for p in (SRC / layer).glob("*.py")
        if p.stem != "__init__"
    }
    assert set(cosim.MOVED.values()) <= moved
    assert "fmi" not in cosim.MOVED and "cli" not in cosim.MOVED
    fmi, cli = (importlib.import_module(f"cosim.{name}") for name in ("fmi", "cli"))
    assert fmi.__path__ and callable(cli.main)  # the packages, not the old modules


def test_the_engine_commands_are_declared_once():
    """Each engine command is one Command record; the parser lists them in their order, then
    the plugins' (the base layer's list of names, which the scenario loader reads, is theirs)."""
    from cosim.base import plugins
    from cosim.cli import program
    from cosim.cli.commands import ENGINE

    names = tuple(c.name for c in ENGINE)
    assert plugins.ENGINE_COMMANDS == names == program.ENGINE_COMMANDS
    sub = next(a for a in program._parser()._actions if a.dest == "command")
    assert tuple(sub.choices)[: len(names)] == names
    assert set(sub.choices) - set(names) == set(plugins.registry().commands)
