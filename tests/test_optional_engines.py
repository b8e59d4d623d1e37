"""Optional engines name their extra, and a mistyped command is named ."""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import run_cli


@pytest.mark.parametrize("engine", ["libcosimpy", "ecospy"])
def test_xcheck_without_an_engine_names_the_extra(engine, tmp_path):
    """The engine blocked as if not installed: one line naming the extra, nothing written."""
    code = (
        f"import sys; sys.modules[{engine!r}] = None\n"
        "from cosim.cli import main\n"
        "sys.exit(main(['xcheck', 'helix', '--stop', '0.1']))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=300
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr == (
        f"cosim: error: {engine}, an optional engine, is not installed: pip install "
        "'auv-cosim[engines]' (or pip install -e '.[engines]' in a clone)\n"
    )
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    "word, command", [("rnu", "run"), ("lsit", "list"), ("chek", "check"), ("sweeep", "sweep")]
)
def test_a_word_close_to_a_command_is_named(word, command, tmp_path):
    done = run_cli(word, "helix", cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr == (
        f"cosim: error: {word!r} is neither a command nor a scenario: did you mean {command!r}?\n"
    )


def test_a_word_close_to_a_scenario_is_named(tmp_path):
    done = run_cli("helixx", cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.count("\n") == 1
    assert "unknown scenario 'helixx': did you mean 'helix'? (known: " in done.stderr


def test_a_scenario_named_like_a_command_still_runs(tmp_path):
    """A scenario file wins over the likeness of its name to a command."""
    (tmp_path / "runs.toml").write_text("")  # a path: resolved as a scenario, then loaded
    done = run_cli("runs.toml", cwd=tmp_path)
    assert "did you mean" not in done.stderr
