"""Run and engine options: built once from the command line, typed, and the same run whether
given whole (RunOptions) or as the API's keyword arguments."""

from __future__ import annotations

import pytest

from cosim import api
from cosim.base.errors import InputError
from cosim.campaigns.options import EngineOptions
from cosim.cli import program
from cosim.cli.options import engine_of, run_options
from cosim.config.options import RunOptions


def _args(*argv: str):
    return program._parser().parse_args(list(argv))


def test_the_command_line_builds_the_run_options_once_from_its_arguments(tmp_path):
    fmu = tmp_path / "Mine.fmu"
    args = _args(
        "run", "helix", "--controller", "backstepping", "--step", "0.01", "--stop", "2",
        "--algorithm", "jacobi", "--set", "velocity.k_v=1.5", "--replace", f"plant={fmu}",
    )  # fmt: skip
    o = run_options(args)
    assert (o.controller, o.step, o.stop, o.algorithm) == ("backstepping", 0.01, 2.0, "jacobi")
    assert o.replace == {"plant": fmu} and o.names == {} and o.events == () and o.inputs == ()
    assert [dict(p.values) for p in o.parameter_sets] == [{"velocity.k_v": 1.5}]
    # a command without those options leaves them at their defaults
    assert run_options(_args("list")) == RunOptions()


def test_keywords_and_options_prepare_the_same_scenario(fmu_dir):
    def seen(sc) -> tuple:
        return sc.controller, sc.stop_time, [(c.name, c.parameters) for c in sc.components]

    whole = api.prepare("helix", RunOptions(controller="backstepping", stop=3.0))
    keywords = api.prepare("helix", controller="backstepping", stop=3.0)
    over = api.prepare(
        "helix", RunOptions(controller="hybrid", stop=9.0), controller="backstepping", stop=3.0
    )
    assert seen(whole) == seen(keywords) == seen(over) != seen(api.prepare("helix"))
    with pytest.raises(TypeError, match="controler"):
        api.prepare("helix", controler="backstepping")


def test_the_engine_options_are_checked_as_they_are_built():
    spec = ("tune", "spec.toml", "--out", "o")
    assert engine_of(_args(*spec, "--workers", "2", "--quiet")) == EngineOptions(2, quiet=True)
    assert engine_of(_args(*spec, "--run-timeout", "30")).run_timeout == 30.0
    with pytest.raises(InputError, match="--workers must be at least 1"):
        engine_of(_args(*spec, "--workers", "0"))
    with pytest.raises(InputError, match="--run-timeout"):
        engine_of(_args(*spec, "--run-timeout", "-1"))
