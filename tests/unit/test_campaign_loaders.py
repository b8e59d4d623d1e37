"""Campaign files and tune specs read on their own (no FMU, no run): the shared grammar of
``vary`` and ``search`` (``{ kind = args }``, ``same_as``), whole numbers and choices, each
bad key named."""

from __future__ import annotations

import pytest

from cosim.base.errors import InputError
from cosim.campaigns import campaign, tune_spec

CAMPAIGN = """
scenario = "helix"
runs = 4
seed = 7
[vary]
"plant.x0" = { uniform = [-1.0, 1.0] }
"plant.y0" = { same_as = "plant.x0" }
"""
TUNE = """
scenarios = ["helix"]
trials = 5
[search]
"velocity.k_v" = { log_uniform = [0.1, 10.0] }
"velocity.k_r" = { same_as = "velocity.k_v" }
[objective]
metric = "final_position_error"
"""


def _campaign(tmp_path, old: str = "", new: str = ""):
    path = tmp_path / "c.toml"
    path.write_text(CAMPAIGN.replace(old, new) if old else CAMPAIGN)
    return campaign.load(path)


def _tune(tmp_path, old: str = "", new: str = ""):
    path = tmp_path / "t.toml"
    path.write_text(TUNE.replace(old, new) if old else TUNE)
    return tune_spec.load(path)


def test_a_campaign_reads_as_written(tmp_path):
    c = _campaign(tmp_path)
    assert (c.scenario, c.runs, c.seed) == ("helix", 4, 7)
    assert c.vary == {"plant.x0": {"uniform": [-1.0, 1.0]}, "plant.y0": {"same_as": "plant.x0"}}


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("runs = 4", "runs = 0", r"runs must be a whole number >= 1"),
        ("runs = 4", "runs = true", r"runs must be a whole number >= 1"),
        ("seed = 7", "seed = -1", r"seed must be a whole number >= 0"),
        ("seed = 7", "seed = 1.5", r"seed must be a whole number >= 0"),
        ("runs = 4", "runs = 4\nbogus = 1", r"c\.toml: unknown key 'bogus'"),
        ("{ uniform = [-1.0, 1.0] }", "{ uniform = [1.0, -1.0] }", r"low <= high"),
        ("{ uniform = [-1.0, 1.0] }", "{ bimodal = [1.0] }", r"unknown kind 'bimodal'"),
        ("{ uniform = [-1.0, 1.0] }", "{ uniform = [0, 1], normal = [0, 1] }", r"must be one of"),
        ("{ uniform = [-1.0, 1.0] }", "{ normal = [0.0, -1.0] }", r"standard deviation >= 0"),
        ("{ uniform = [-1.0, 1.0] }", "{ range = [0.0, 1.0, 2.5] }", r"count whole"),
        ('{ same_as = "plant.x0" }', '{ same_as = "plant.z0" }', r"another varied parameter"),
        ('"plant.y0"', '"y0"', r"vary\.y0: name it 'component\.parameter'"),
    ],
)
def test_a_bad_campaign_key_is_named(tmp_path, old, new, message):
    assert CAMPAIGN.count(old) == 1
    with pytest.raises(InputError, match=message):
        _campaign(tmp_path, old, new)


def test_a_tune_spec_reads_as_written(tmp_path):
    spec = _tune(tmp_path)
    assert spec.trials == 5 and spec.sampler == "tpe"
    assert spec.search["velocity.k_v"] == {"log_uniform": [0.1, 10.0]}


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("trials = 5", "trials = 0", r"trials must be a whole number from 1 to 1000000"),
        ("trials = 5", "trials = 5.0", r"trials must be a whole number from 1"),
        ("trials = 5", 'trials = 5\nsampler = "grid"', r"sampler must be one of tpe, random"),
        ("trials = 5", "trials = 5\nseed = -1", r"seed must be a whole number from 0 to"),
        (
            'metric = "final_position_error"',
            'metric = "final_position_error"\naggregate = "median"',
            r"aggregate must be one of max, mean, min",
        ),
        ('scenarios = ["helix"]', 'scenarios = ["helix", "helix"]', r"distinct names"),
        ("{ log_uniform = [0.1, 10.0] }", "{ log_uniform = [0.0, 10.0] }", r"low > 0"),
        ("{ log_uniform = [0.1, 10.0] }", "{ uniform = [1.0, 1.0] }", r"low < high"),
        ("{ log_uniform = [0.1, 10.0] }", "{ normal = [1.0, 1.0] }", r"normal is for campaigns"),
        ("{ log_uniform = [0.1, 10.0] }", "{ values = [1, 1] }", r"values must be distinct"),
        ("{ log_uniform = [0.1, 10.0] }", "[0.1, 10.0]", r"must be one of \{ uniform \|"),
        ('{ same_as = "velocity.k_v" }', '{ same_as = "velocity.k_r" }', r"another searched"),
    ],
)
def test_a_bad_tune_key_is_named(tmp_path, old, new, message):
    assert TUNE.count(old) == 1
    with pytest.raises(InputError, match=message):
        _tune(tmp_path, old, new)


def test_trials_and_seed_from_the_command_line_are_checked_as_the_files(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text(TUNE)
    assert tune_spec.load(path, trials=3, seed=9).trials == 3
    with pytest.raises(InputError, match=r"--trials: trials must be a whole number"):
        tune_spec.load(path, trials=0)
    with pytest.raises(InputError, match=r"--seed: seed must be a whole number"):
        tune_spec.load(path, seed=2**40)
