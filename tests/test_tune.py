"""tune: a small constrained search on the real co-simulation; resume, determinism,
infeasible budgets, bad specs, engines, and the best set run back through run and SSP."""

from __future__ import annotations

import json
import os
import resource
import signal
import sqlite3
import subprocess
import sys
import time
from contextlib import closing
from pathlib import Path

import numpy as np
import optuna
import pandas as pd
import pytest
from conftest import ROOT, run_cli, tune_ended

import cosim
from cosim import api
from cosim.campaigns import tune, tune_spec
from cosim.config.parameters import ParameterSet

# A 5 s helix, one gain: the final error falls as k_v grows, while the surge
# command's peak (0.50 m/s at k_v = 0.05, 0.71 at 5) passes 0.6 m/s near k_v = 2.3: only
# part of the range is feasible, and the best feasible point sits at its edge.
SMALL = """
scenarios = ["helix"]
controllers = ["hybrid"]
stop_time = 5.0
trials = 12
seed = 3
startup_trials = 4

[search]
"velocity.k_v" = { log_uniform = [0.05, 5.0] }

[objective]
metric = "final_position_error"

[constraints]
peak_u_c = { max = 0.6 }
"""


def _spec(folder, text=SMALL, name="spec.toml"):
    path = folder / name
    path.write_text(text)
    return path


def _trials(folder) -> pd.DataFrame:
    return pd.read_csv(folder / "trials.csv").drop(columns=["wall_time"])


def _env(folder, name="tmp-killed"):
    """This environment with a private TMPDIR ``folder/name`` (a killed tune leaves its
    temporary folders there, not in the machine's /tmp)."""
    (folder / name).mkdir(exist_ok=True)
    return {**os.environ, "TMPDIR": str(folder / name)}


def _wait_for_trials(out, count: int, timeout: float = 120.0) -> None:
    """Wait until the tune writing ``out`` has finished ``count`` trials. The storage is
    read through a read-only connection: Optuna's own loader would create its tables, and
    racing the tune doing the same fails one of them."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        time.sleep(0.2)
        try:
            with closing(sqlite3.connect(f"file:{out / 'tune.db'}?mode=ro", uri=True)) as db:
                done = db.execute("SELECT count(*) FROM trials WHERE state = 'COMPLETE'")
                if done.fetchone()[0] >= count:
                    return
        except sqlite3.Error:  # not there yet, or its tables not yet made
            continue
    raise AssertionError(f"no {count} trials in {timeout} s")


def _start_long_tune(folder):
    """A 400-trial tune into ``folder/out``, started in the background."""
    spec = _spec(folder, SMALL.replace("trials = 12", "trials = 400"))
    out = folder / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim", "tune", str(spec), "--out", str(out), "--quiet"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=_env(folder),
    )
    return spec, out, proc


def _tune(spec, out, *extra, cwd):
    return run_cli(
        "tune", str(spec), "--out", str(out), "--quiet", *extra, cwd=cwd, tmpdir=cwd / "tmp"
    )


@pytest.fixture(scope="module")
def small(fmu_dir, tmp_path_factory):
    """The small tune, run once (serially) into ``out``."""
    root = tmp_path_factory.mktemp("tune")
    spec = _spec(root)
    done = _tune(spec, root / "out", cwd=root)
    assert done.returncode == 0, done.stderr
    return root, spec, done


def test_finds_a_feasible_point_within_a_few_trials(small):
    root, _, done = small
    trials = _trials(root / "out")
    assert len(trials) == 12 and trials.trial.is_unique
    # the constraint really splits the range: some trials meet it and some do not
    assert 0 < trials.feasible.sum() < len(trials)
    assert (trials.feasible == (trials["peak_u_c<=0.6"] <= 0.6)).all()
    summary = json.loads((root / "out" / "summary.json").read_text())
    best = trials.loc[trials.feasible].sort_values("objective:final_position_error").iloc[0]
    assert summary["best"]["trial"] == best.trial and summary["best"]["feasible"]
    assert summary["feasible"] == trials.feasible.sum() and summary["trials"] == 12
    assert f"best feasible trial {best.trial}" in done.stdout
    # the search homed in: the best feasible gain lies where the final error is small
    assert best["objective:final_position_error"] < 1.1  # 1.47 at the lowest gain
    assert 1.5 < best["velocity.k_v"] < 2.4
    assert (root / "out" / "tune.png").stat().st_size > 10_000


def test_best_ssv_runs_back_through_run_and_export_ssp(small):
    root, _, _ = small
    best = json.loads((root / "out" / "summary.json").read_text())["best"]
    ssv = root / "out" / "best.ssv"
    assert "feasible" in ssv.read_text() and "INFEASIBLE" not in ssv.read_text()
    done = run_cli(
        "run",
        "helix",
        "--stop",
        "5",
        "--parameters",
        str(ssv),
        "--quiet",
        "--out",
        str(root / "best.csv"),
        cwd=root,
        tmpdir=root / "tmp",
    )
    assert done.returncode == 0, done.stderr
    velocity = json.loads((root / "best.json").read_text())["fmus"]["velocity"]
    assert velocity["parameters"]["k_v"] == best["parameters"]["velocity.k_v"]  # every bit
    assert velocity["set_by"]["k_v"] == "--parameters best.ssv"
    from auv_study.metrics import metrics

    found = metrics(pd.read_csv(root / "best.csv"))
    assert found["final_position_error"] == best["objective"]  # the trial, reproduced
    assert found["peak_u_c"] == best["worst"]["peak_u_c<=0.6"]
    ssp = root / "best.ssp"
    assert (
        run_cli(
            "export-ssp", "helix", "--parameters", str(ssv), "--out", str(ssp), cwd=root
        ).returncode
        == 0
    )
    done = run_cli(
        str(ssp),
        "--stop",
        "5",
        "--quiet",
        "--out",
        str(root / "ssp.csv"),
        cwd=root,
        tmpdir=root / "tmp",
    )
    assert done.returncode == 0, done.stderr
    direct = pd.read_csv(root / "best.csv")
    assert np.array_equal(
        direct.to_numpy(), pd.read_csv(root / "ssp.csv")[direct.columns].to_numpy()
    )


@pytest.mark.slow
def test_same_seed_same_trials_and_another_seed_others(small):
    root, spec, _ = small
    again = _tune(spec, root / "again", cwd=root)
    assert again.returncode == 0, again.stderr
    assert _trials(root / "again").equals(_trials(root / "out"))
    other = _tune(spec, root / "other", "--seed", "4", cwd=root)
    assert other.returncode == 0, other.stderr
    assert not np.allclose(
        _trials(root / "other")["velocity.k_v"], _trials(root / "out")["velocity.k_v"]
    )


@pytest.mark.slow
def test_resume_repeats_no_finished_trial_and_asks_a_killed_one_again(small):
    root, spec, _ = small
    out = root / "resumed"
    assert _tune(spec, out, "--trials", "5", cwd=root).returncode == 0
    first = _trials(out)
    # a trial left RUNNING, as a kill leaves it
    study = optuna.load_study(study_name=tune.STUDY, storage=f"sqlite:///{out / 'tune.db'}")
    plan = tune_spec.load(spec)
    study.sampler = tune._sampler(plan, 5)
    killed = study.ask(tune._distributions(plan))
    done = _tune(spec, out, cwd=root)
    assert done.returncode == 0, done.stderr
    resumed = _trials(out)
    assert resumed.head(5).equals(first)  # kept, not rerun
    assert killed.number not in set(resumed.trial)
    assert resumed.trial.iloc[5] == killed.number + 1  # its parameters, asked again first
    assert resumed["velocity.k_v"].iloc[5] == killed.params["velocity.k_v"]
    states = [
        t.state
        for t in optuna.load_study(
            study_name=tune.STUDY, storage=f"sqlite:///{out / 'tune.db'}"
        ).trials
    ]
    assert states.count(optuna.trial.TrialState.FAIL) == 1
    assert states.count(optuna.trial.TrialState.COMPLETE) == 12
    # and the trials are those of the uninterrupted tune, in order
    uninterrupted = _trials(root / "out")
    assert resumed.drop(columns="trial").equals(uninterrupted.drop(columns="trial"))
    # a finished tune run again runs nothing and gives the same results
    again = _tune(spec, out, cwd=root)
    assert again.returncode == 0 and _trials(out).equals(resumed)


@pytest.mark.slow
def test_a_real_kill_loses_no_finished_trial(fmu_dir, tmp_path):
    spec, out, proc = _start_long_tune(tmp_path)
    storage = f"sqlite:///{out / 'tune.db'}"
    try:
        _wait_for_trials(out, 4)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    before = {
        t.number: t.params
        for t in optuna.load_study(study_name=tune.STUDY, storage=storage).trials
        if t.state == optuna.trial.TrialState.COMPLETE
    }
    assert len(before) >= 4
    assert list((tmp_path / "tmp-killed").glob("cosim-runs-*"))  # what the kill left
    done = run_cli(
        "tune",
        str(spec),
        "--out",
        str(out),
        "--quiet",
        "--trials",
        str(len(before) + 3),
        cwd=tmp_path,
        tmpdir=tmp_path / "tmp-killed",
    )
    assert done.returncode == 0, done.stderr  # and the resume removed it (tmpdir is empty)
    after = optuna.load_study(study_name=tune.STUDY, storage=storage).trials
    assert not [t for t in after if t.state == optuna.trial.TrialState.RUNNING]
    complete = {t.number: t.params for t in after if t.state == optuna.trial.TrialState.COMPLETE}
    assert len(complete) == len(before) + 3
    assert all(complete[n] == p for n, p in before.items())  # none repeated, none lost
    assert len(pd.read_csv(out / "trials.csv")) == len(before) + 3


def test_no_feasible_trial_exits_1_naming_the_least_violating(fmu_dir, tmp_path):
    spec = _spec(tmp_path, SMALL.replace("max = 0.6", "max = 0.3"))
    done = _tune(spec, tmp_path / "out", "--trials", "5", cwd=tmp_path)
    assert done.returncode == 1
    (line,) = done.stderr.strip().splitlines()
    trials = _trials(tmp_path / "out")
    least = trials.sort_values("peak_u_c<=0.3").iloc[0]
    assert f"no feasible trial in 5: the least-violating is trial {least.trial}" in line
    miss = least["peak_u_c<=0.3"] - 0.3
    assert f"peak_u_c = {least['peak_u_c<=0.3']:.4g} > 0.3 on helix/hybrid" in line
    assert f"(by {miss:.3g})" in line
    ssv = (tmp_path / "out" / "best.ssv").read_text()
    assert f"trial {least.trial} of spec.toml" in ssv and "INFEASIBLE" in ssv
    assert repr(float(least["velocity.k_v"])) in ssv


@pytest.mark.slow
def test_engines_give_the_serial_trials(fmu_dir, tmp_path):
    text = SMALL.replace('controllers = ["hybrid"]', 'controllers = ["hybrid", "backstepping"]')
    text = text.replace("trials = 12", "trials = 6").replace("stop_time = 5.0", "stop_time = 2.0")
    spec = _spec(tmp_path, text)
    tables = {}
    for name, extra in (
        ("serial", []),
        ("pool", ["--workers", "2"]),
        ("dask", ["--workers", "2", "--dask", "local"]),
    ):
        done = run_cli(
            "tune", str(spec), "--out", str(tmp_path / name), "--quiet", *extra, cwd=tmp_path
        )
        tune_ended(done, tmp_path / name, feasible=True)
        tables[name] = _trials(tmp_path / name)
    assert len(tables["serial"]) == 6
    assert tables["pool"].equals(tables["serial"])
    assert tables["dask"].equals(tables["serial"])


@pytest.mark.slow
def test_two_tunes_into_one_folder_the_second_is_refused(fmu_dir, tmp_path):
    spec, out, first = _start_long_tune(tmp_path)
    try:
        deadline = time.monotonic() + 60
        while not (out / "tune.db").exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        second = _tune(spec, out, cwd=tmp_path)
        assert first.poll() is None, "the first tune ended before the second started"
    finally:
        first.kill()
        first.wait(timeout=30)
    assert second.returncode == 2 and "in use by another tune" in second.stderr


def test_another_spec_or_seed_into_a_used_folder_is_refused(small):
    root, spec, _ = small
    before = _trials(root / "out")
    changed = _spec(root, SMALL.replace("max = 0.6", "max = 0.8"), "changed.toml")
    for args in ([str(changed)], [str(spec), "--seed", "5"], [str(spec), "--set", "plant.x0=-0.4"]):
        done = run_cli("tune", *args, "--out", str(root / "out"), "--quiet", cwd=root)
        assert done.returncode == 2 and "another spec" in done.stderr, done.stderr
    assert _trials(root / "out").equals(before)  # untouched


def _limit_file_size():
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (150_000, 150_000))


@pytest.mark.slow
def test_a_full_disk_stops_the_tune_and_costs_no_trial(small):
    root, spec, _ = small
    out = root / "full"
    env = {**os.environ, "TMPDIR": str(root / "tmp")}
    done = subprocess.run(
        [sys.executable, "-m", "cosim", "tune", str(spec), "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        env=env,
        preexec_fn=_limit_file_size,
        timeout=300,
    )
    assert done.returncode == 1, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert "could not run here" in line and "File too large" in line
    assert not (out / "trials.csv").exists()
    resumed = _tune(spec, out, cwd=root)
    assert resumed.returncode == 0, resumed.stderr
    assert _trials(out).drop(columns="trial").equals(_trials(root / "out").drop(columns="trial"))


SEARCHED = '"velocity.k_v" = { log_uniform = [0.05, 5.0] }'
BAD = [  # (text of SMALL, replaced by, what the one line names)
    ('scenarios = ["helix"]', "scenarios = []", "scenarios"),
    ('scenarios = ["helix"]', 'scenarios = ["nosuch"]', "nosuch"),
    ('scenarios = ["helix"]', 'scenarios = ["../../../etc/x.toml"]', "outside"),
    ('controllers = ["hybrid"]', 'controllers = ["nosuch"]', "nosuch"),
    ("trials = 12", "trials = 0", "trials"),
    ("trials = 12", "trials = 1.5", "trials"),
    ("trials = 12", "trials = 100000000", "trials"),
    ("stop_time = 5.0", "stop_time = 5.003", "whole number of steps"),
    ("stop_time = 5.0", "stop_time = 1e12", "more than"),
    ("seed = 3", 'seed = 3\nsampler = "grid"', "sampler"),
    ("seed = 3", "seed = 3\nunknown = 1", "unknown key 'unknown'"),
    ("{ log_uniform = [0.05, 5.0] }", "{ normal = [1.0, 0.1] }", "for campaigns"),
    ("[0.05, 5.0]", "[0.0, 1.0]", "low > 0"),
    ("{ log_uniform = [0.05, 5.0] }", "{ uniform = [2.0, 1.0] }", "low < high"),
    ('"velocity.k_v" =', '"velocity.k_vv" =', "k_vv"),
    ('"velocity.k_v" =', '"nocomp.k_v" =', "nocomp"),
    (SEARCHED, '"velocity.neurodynamics" = { uniform = [0.0, 1.0] }', "is Boolean"),
    ("{ log_uniform = [0.05, 5.0] }", '{ values = ["fast"] }', "is Real"),
    ("{ log_uniform = [0.05, 5.0] }", '{ values = [1.0, "fast"] }', "k_v = 'fast'"),
    (
        SEARCHED,
        '"velocity.k_v" = { values = [1.0] }\n"velocity.neurodynamics" = '
        '{ same_as = "velocity.k_v" }',
        "is Boolean",
    ),
    (SEARCHED, '"velocity.A" = { same_as = "velocity.B" }', "same_as"),
    ('metric = "final_position_error"', 'metric = "nope"', "unknown metric 'nope'"),
    (
        'metric = "final_position_error"',
        'metric = "final_position_error"\naggregate = "median"',
        "aggregate",
    ),
    (
        'metric = "final_position_error"',
        'metric = "final_position_error"\ncontrollers = ["backstepping"]',
        "not one of the spec's controllers",
    ),
    ("{ max = 0.6 }", "{ below = 1.0 }", "max = x"),
    ("peak_u_c = { max = 0.6 }", "nope = { max = 1.0 }", "unknown metric 'nope'"),
    ("[constraints]\npeak_u_c", "[constraints.backstepping]\npeak_u_c", "not one of the spec's"),
    (
        "[constraints]\npeak_u_c",
        '[constraints."helix/nosuch"]\npeak_u_c',
        "must be 'scenario/controller'",
    ),
    (
        'scenarios = ["helix"]',
        f'scenarios = ["helix", "{ROOT / "scenarios" / "helix.toml"}"]',
        "distinct",
    ),
    ("[objective]", '[fixed]\n"velocity.k_v" = 1.0\n[objective]', "also searched"),
    ("[objective]", '[fixed]\n"plant.x0" = "far"\n[objective]', "is Real"),
    ("[objective]", "[objective]\n[objective]", "not valid TOML"),
    ("stop_time = 5.0", "stop_time = 1" + "0" * 400, "too large"),
    ("[0.05, 5.0]", "[0.05, 1" + "0" * 400 + "]", "too large"),
    ("{ log_uniform = [0.05, 5.0] }", "{ uniform = [-1.7e308, 1.7e308] }", "largest float"),
    ('"velocity.k_v" =', '"velocity.k\\nv" =', "control character"),
    ("stop_time = 5.0", "stop_time = 1e-300", "less than one step"),
    (
        "[objective]",
        '[scenario_controllers]\nnosuch = ["hybrid"]\n[objective]',
        "'nosuch' is not one of the spec's scenarios",
    ),
    (
        "[objective]",
        '[scenario_controllers]\nhelix = ["backstepping"]\n[objective]',
        "'backstepping' is not one of the spec's controllers",
    ),
    (
        "[objective]",
        '[scenario_controllers]\nhelix = "hybrid"\n[objective]',
        "scenario_controllers.helix",
    ),
    (
        'metric = "final_position_error"',
        'metric = "final_position_error"\nscenarios = ["broken-line"]',
        "objective.scenarios: 'broken-line' is not one of",
    ),
    ("[objective]", '[cases]\n"velocity.k_v" = { values = [1.0] }\n[objective]', "also searched"),
    ("[objective]", '[cases]\n"plant.x0" = { uniform = [0, 1] }\n[objective]', "values = [...]"),
    ("[objective]", '[cases]\n"plant.x0" = { range = [0, 1, 0] }\n[objective]', "count >= 1"),
    ("[objective]", "[cases]\nhelix = 3\n[objective]", "cases.helix must be a table"),
    ("[objective]", "[cases]\nx0 = { values = [1.0] }\n[objective]", "component.parameter"),
    (
        "[objective]",
        '[cases.helix]\n"plant.x0" = { range = [0, 1, 40] }\n"plant.y0" = { range = [0, 1, 40] }'
        "\n[objective]",
        "helix has 1600 cases, more than 1000",
    ),
    ("[objective]", '[cases]\n"plant.x0" = "far"\n[objective]', "cases.plant.x0 must be"),
    (
        "[objective]",
        '[cases]\n"plant.x0" = { range = [0, 1, 1e12] }\n[objective]',
        "has 1e+12 points, more than 1000",
    ),
    (
        "[objective]",
        '[cases.nothelix]\n"plant.x0" = { values = [1.0] }\n[objective]',
        "'nothelix' is not one of the spec's scenarios",
    ),
    (
        "[objective]",
        '[cases]\n"plant.x0" = { values = [1.0] }\n[cases.helix]\n"plant.x0" = { values = [2.0] }'
        "\n[objective]",
        "cases.helix.plant.x0 is also in [cases]",
    ),
    ("[objective]", '[cases]\n"plant.x0" = { values = ["a"] }\n[objective]', ": cases.plant.x0"),
]


@pytest.mark.parametrize(("old", "new", "needle"), BAD)
def test_malformed_specs_fail_before_any_run(fmu_dir, tmp_path, old, new, needle):
    assert SMALL.count(old) == 1
    spec = _spec(tmp_path, SMALL.replace(old, new))
    done = _tune(spec, tmp_path / "out", cwd=tmp_path)
    assert done.returncode == 2, (done.returncode, done.stderr)
    assert len(done.stderr.strip().splitlines()) == 1 and needle in done.stderr, done.stderr
    assert not (tmp_path / "out").exists()


def test_constraint_violation_is_relative_and_failed_runs_are_worst():
    con = tune_spec.Constraint("peak_thrust", "max", 2.0)
    assert con.violation(con.worst([1.0, 3.0])) == 0.5
    assert con.violation(con.worst([1.0, float("nan")])) == float("inf")
    low = tune_spec.Constraint("peak_thrust", "min", 0.0, "backstepping")
    assert low.violation(low.worst([0.5, -0.25])) == 0.25  # a zero bound: absolute
    assert low.applies("backstepping") and not low.applies("hybrid") and con.applies("x")
    scoped = tune_spec.Constraint("peak_u_c_start", "min", 5.0, "backstepping", "broken-line")
    assert scoped.applies("backstepping", "broken-line")
    assert not scoped.applies("backstepping", "helix") and not scoped.applies(
        "hybrid", "broken-line"
    )
    assert scoped.id == "broken-line/backstepping:peak_u_c_start>=5"
    objective = tune_spec.Objective("rms_position_error_after", "mean", "maximize")
    assert objective.value([1.0, 2.0]) == 1.5 and objective.value([1.0, float("nan")]) == -float(
        "inf"
    )


@pytest.mark.slow
@pytest.mark.parametrize("workers", ["1", "2"])
def test_ctrl_c_keeps_the_finished_trials_and_resumes(fmu_dir, tmp_path, workers):
    spec = _spec(tmp_path, SMALL.replace("trials = 12", "trials = 400"))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cosim",
            "tune",
            str(spec),
            "--out",
            str(out),
            "--quiet",
            "--workers",
            workers,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(tmp_path, "tmp"),
    )
    storage = f"sqlite:///{out / 'tune.db'}"
    _wait_for_trials(out, 3)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    (line,) = stderr.strip().splitlines()  # one line: no warning of leaked semaphores either
    assert "tune interrupted" in line and "resume" in line
    assert not list((tmp_path / "tmp").iterdir())  # extraction folders removed
    kept = len(tune._finished(optuna.load_study(study_name=tune.STUDY, storage=storage)))
    assert kept >= 3
    done = _tune(spec, out, "--trials", str(kept + 2), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert len(pd.read_csv(out / "trials.csv")) == kept + 2


FILL_DISK_AT_TRIAL_4 = """
import os, resource, signal, sys
from cosim import cli
from cosim.campaigns import tune
real, calls = tune._tell, []
def tell(*args):
    calls.append(1)
    if len(calls) == 4:  # from now on no file may grow: the storage's next write fails
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (0, resource.RLIM_INFINITY))
    return real(*args)
tune._tell = tell
code = cli.main(sys.argv[1:])
sys.stderr.flush()
os._exit(code)
"""


@pytest.mark.slow
def test_a_storage_that_cannot_be_written_stops_with_one_line(small):
    root, spec, _ = small
    out = root / "storage"
    env = {**os.environ, "TMPDIR": str(root / "tmp")}
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            FILL_DISK_AT_TRIAL_4,
            "tune",
            str(spec),
            "--out",
            str(out),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert done.returncode == 1, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert f"cannot write {out / 'tune.db'}" in line and "kept" in line, line
    assert (
        len(
            tune._finished(
                optuna.load_study(study_name=tune.STUDY, storage=f"sqlite:///{out / 'tune.db'}")
            )
        )
        == 3
    )
    resumed = _tune(spec, out, cwd=root)
    assert resumed.returncode == 0, resumed.stderr
    assert _trials(out).drop(columns="trial").equals(_trials(root / "out").drop(columns="trial"))


def test_the_documented_spec_is_a_valid_spec(fmu_dir, tmp_path):
    text = (ROOT / "docs" / "tuning.md").read_text()
    block = text.split("```toml\n", 1)[1].split("```", 1)[0]
    spec = tune_spec.load(_spec(tmp_path, block.replace('"../helix.toml"', '"helix"')))
    assert set(spec.search) == {
        "velocity.k_v",
        "velocity.A",
        "velocity.D",
        "velocity.B",
        "smc.switching_law",
    }
    assert len(spec.constraints) == 2 and spec.objective.controllers == ("hybrid",)
    depends, types = tune.check(spec)  # every name exists in its FMU, with its type
    assert depends["scenario helix.toml"] == api.prepare("helix").sha256
    assert depends["engine"] == cosim.__version__
    assert sorted(
        Path(k.split(" ")[1]).name + " " + k.split(" ")[2] for k in depends if k.startswith("FMU ")
    ) == [
        "AUVPlant.fmu (plant)",
        "AdaptiveSMC.fmu (smc)",
        "NeuroVelocityController.fmu (velocity)",
        "ReferenceTrajectory.fmu (reference)",
        "ThrusterAllocation.fmu (allocation)",
    ]
    assert types == {
        "velocity.k_v": "Real",
        "velocity.A": "Real",
        "velocity.D": "Real",
        "velocity.B": "Real",
        "smc.switching_law": "Boolean",
        "plant.thrust_saturation": "Boolean",
        "plant.psi0": "Real",  # the cases' keys
        "plant.x0": "Real",
    }
    assert len(spec.cases_of("helix")) == 6
    shipped = tune_spec.load(ROOT / "scenarios" / "tunes" / "helix-gains.toml")
    assert set(tune.check(shipped)[1]) == set(shipped.inputs({k: 1.0 for k in shipped.search}))


def test_without_constraints_every_trial_is_feasible(fmu_dir, tmp_path):
    text = SMALL.split("[constraints]")[0].replace("trials = 12", "trials = 5")
    done = _tune(_spec(tmp_path, text), tmp_path / "out", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    trials = _trials(tmp_path / "out")
    assert trials.feasible.all() and trials.worst_violation.isna().all()
    best = trials.sort_values("objective:final_position_error").iloc[0]
    assert f"best feasible trial {best.trial}" in done.stdout


@pytest.mark.slow
def test_resume_after_a_kill_between_batches_with_parallel_trials(fmu_dir, tmp_path):
    text = SMALL.replace("seed = 3", "seed = 3\nparallel_trials = 2")
    spec = _spec(tmp_path, text)
    assert _tune(spec, tmp_path / "through", cwd=tmp_path).returncode == 0
    out = tmp_path / "resumed"
    assert _tune(spec, out, "--trials", "6", cwd=tmp_path).returncode == 0
    # killed while the next batch ran: both of its trials asked, as the tune asks them
    study = optuna.load_study(study_name=tune.STUDY, storage=f"sqlite:///{out / 'tune.db'}")
    plan = tune_spec.load(spec)
    for k in (6, 7):
        study.sampler = tune._sampler(plan, k)
        study.ask(tune._distributions(plan))
    assert _tune(spec, out, cwd=tmp_path).returncode == 0
    assert (
        _trials(out)
        .drop(columns="trial")
        .equals(_trials(tmp_path / "through").drop(columns="trial"))
    )


@pytest.mark.slow
def test_a_trial_killed_while_being_asked_is_asked_afresh(small):
    root, spec, _ = small
    out = root / "mid-ask"
    assert _tune(spec, out, "--trials", "4", cwd=root).returncode == 0
    study = optuna.load_study(study_name=tune.STUDY, storage=f"sqlite:///{out / 'tune.db'}")
    study._storage.create_new_trial(study._study_id)  # RUNNING, no parameters stored yet
    assert _tune(spec, out, cwd=root).returncode == 0
    assert _trials(out).drop(columns="trial").equals(_trials(root / "out").drop(columns="trial"))


def test_an_objective_no_run_gives_a_value_exits_1(fmu_dir, tmp_path):
    text = SMALL.replace(
        'metric = "final_position_error"', 'metric = "rms_position_error_after"'
    )  # needs t >= 20 s: 5 s runs
    done = _tune(_spec(tmp_path, text), tmp_path / "out", "--trials", "2", cwd=tmp_path)
    assert done.returncode == 1, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert "no feasible trial in 2 gave the objective a value" in line
    assert "taken after the scenario's metrics.after (20 s unless set)" in line


def test_outputs_in_the_way_and_lock_links_are_refused_before_any_run(fmu_dir, tmp_path):
    spec = _spec(tmp_path)
    out = tmp_path / "out"
    (out / "tune.png").mkdir(parents=True)
    done = _tune(spec, out, cwd=tmp_path)
    assert done.returncode == 2 and "tune.png is a folder" in done.stderr, done.stderr
    assert sorted(p.name for p in out.iterdir()) == ["tune.png"]
    (out / "tune.png").rmdir()
    precious = tmp_path / "precious.txt"
    precious.write_text("keep me")
    (out / ".lock").symlink_to(precious)
    done = _tune(spec, out, cwd=tmp_path)
    assert done.returncode == 2 and "cannot lock" in done.stderr, done.stderr
    assert precious.read_text() == "keep me"


@pytest.mark.slow
@pytest.mark.parametrize("address", ["notanaddress", "tcp://127.0.0.1:9"])
def test_a_bad_scheduler_is_refused_before_anything_is_written(fmu_dir, tmp_path, address):
    done = _tune(_spec(tmp_path), tmp_path / "out", "--scheduler", address, cwd=tmp_path)
    assert done.returncode == 2 and "unreachable" in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


def test_a_foreign_study_in_tune_db_is_refused(fmu_dir, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    optuna.create_study(
        storage=f"sqlite:///{out / 'tune.db'}",
        study_name=tune.STUDY,
        directions=["minimize", "minimize"],
    )
    done = _tune(_spec(tmp_path), out, cwd=tmp_path)
    assert done.returncode == 2 and "not a tune's storage" in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_constraints_scoped_to_a_scenario_and_controller(fmu_dir, tmp_path):
    text = SMALL.replace('scenarios = ["helix"]', 'scenarios = ["helix", "broken-line"]')
    text = text.replace('controllers = ["hybrid"]', 'controllers = ["hybrid", "backstepping"]')
    text = text.replace(
        "[constraints]\npeak_u_c = { max = 0.6 }",
        '[constraints."broken-line/backstepping"]\npeak_u_c = { max = 0.6 }',
    )
    text = text.replace("trials = 12", "trials = 3").replace("stop_time = 5.0", "stop_time = 1.0")
    done = _tune(_spec(tmp_path, text), tmp_path / "out", cwd=tmp_path)
    tune_ended(done, tmp_path / "out", feasible=True)
    trials = _trials(tmp_path / "out")
    column = "broken-line/backstepping:peak_u_c<=0.6"
    assert column in trials and len(trials) == 3
    # its worst value is that one run's peak, not the worst of all four runs
    best = json.loads((tmp_path / "out" / "summary.json").read_text())["best"]
    trial = trials.set_index("trial").loc[best["trial"]]
    done = run_cli(
        "run",
        "broken-line",
        "--controller",
        "backstepping",
        "--stop",
        "1",
        "--set",
        f"velocity.k_v={float(trial['velocity.k_v'])!r}",
        "--quiet",
        "--out",
        str(tmp_path / "bl.csv"),
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    from auv_study.metrics import metrics

    assert metrics(pd.read_csv(tmp_path / "bl.csv"))["peak_u_c"] == trial[column]


def test_scenario_controllers_and_objective_scenarios_choose_the_runs(fmu_dir, tmp_path):
    text = SMALL.replace('scenarios = ["helix"]', 'scenarios = ["helix", "broken-line"]')
    text = text.replace('controllers = ["hybrid"]', 'controllers = ["hybrid", "backstepping"]')
    text = text.replace("trials = 12", "trials = 2").replace("stop_time = 5.0", "stop_time = 1.0")
    text = text.replace(
        'metric = "final_position_error"', 'metric = "final_position_error"\nscenarios = ["helix"]'
    )
    text = text.replace(
        "[objective]", '[scenario_controllers]\n"broken-line" = ["hybrid"]\n\n[objective]'
    )
    spec = tune_spec.load(_spec(tmp_path, text))
    runs = [(tune_spec.scenario_label(s), c) for _, s, _, c in spec.runs()]
    assert runs == [("helix", "hybrid"), ("helix", "backstepping"), ("broken-line", "hybrid")]
    assert spec.objective.takes("helix", "backstepping")
    assert not spec.objective.takes("broken-line", "hybrid")
    done = _tune(spec.path, tmp_path / "out", cwd=tmp_path)
    tune_ended(done, tmp_path / "out", feasible=True)
    trials = _trials(tmp_path / "out").set_index("trial")
    k_v = float(trials.loc[0, "velocity.k_v"])
    finals = []
    for controller in ("hybrid", "backstepping"):  # the objective: the helix runs only
        out = tmp_path / f"{controller}.csv"
        done = run_cli(
            "run",
            "helix",
            "--controller",
            controller,
            "--stop",
            "1",
            "--quiet",
            "--set",
            f"velocity.k_v={k_v!r}",
            "--out",
            str(out),
            cwd=tmp_path,
        )
        assert done.returncode == 0, done.stderr
        from auv_study.metrics import metrics

        finals.append(metrics(pd.read_csv(out))["final_position_error"])
    assert trials.loc[0, "objective:final_position_error"] == max(finals)


def test_cases_repeat_each_run_and_multiply_over_common_and_own_grids(tmp_path):
    text = SMALL.replace('scenarios = ["helix"]', 'scenarios = ["helix", "broken-line"]')
    text = text.replace(
        "[objective]",
        '[cases]\n"plant.y0" = { values = [0.0, 1.0] }\n'
        '[cases.helix]\n"plant.x0" = { range = [0.0, 2.0, 3] }\n\n[objective]',
    )
    spec = tune_spec.load(_spec(tmp_path, text))
    assert spec.cases_of("helix") == tuple(
        {"plant.y0": y, "plant.x0": x} for y in (0.0, 1.0) for x in (0.0, 1.0, 2.0)
    )
    assert spec.cases_of("broken-line") == ({"plant.y0": 0.0}, {"plant.y0": 1.0})
    jobs = tune._jobs(spec, 7, {"velocity.k_v": 0.5})
    assert [j.run_id for j in jobs][:2] == ["7:0:0:0", "7:0:0:1"] and len(jobs) == 8
    assert jobs[5].inputs == {"velocity.k_v": 0.5, "plant.y0": 1.0, "plant.x0": 2.0}
    assert tune._case(spec, "7:1:0:1") == " [plant.y0=1]"
    # the tuned values alone go to best.ssv and the table: a case is not a result
    assert spec.inputs({"velocity.k_v": 0.5}) == {"velocity.k_v": 0.5}
    assert tune_spec.load(_spec(tmp_path, SMALL)).cases_of("helix") == ({},)


@pytest.mark.slow
def test_an_objective_and_a_constraint_over_cases_are_the_worst_case(fmu_dir, tmp_path):
    text = SMALL.replace("trials = 12", "trials = 1").replace("stop_time = 5.0", "stop_time = 2.0")
    text = text.replace("[objective]", '[cases]\n"plant.x0" = { values = [0.0, 3.0] }\n[objective]')
    done = _tune(_spec(tmp_path, text), tmp_path / "out", cwd=tmp_path)
    tune_ended(done, tmp_path / "out", feasible=True)
    best = json.loads((tmp_path / "out" / "summary.json").read_text())["best"]
    k_v = best["parameters"]["velocity.k_v"]
    finals, peaks = {}, {}
    from auv_study.metrics import metrics

    for x0 in (0.0, 3.0):
        out = tmp_path / f"x{x0}.csv"
        done = run_cli(
            "run",
            "helix",
            "--controller",
            "hybrid",
            "--stop",
            "2",
            "--quiet",
            "--out",
            str(out),
            "--set",
            f"velocity.k_v={k_v!r}",
            "--set",
            f"plant.x0={x0!r}",
            cwd=tmp_path,
        )
        assert done.returncode == 0, done.stderr
        m = metrics(pd.read_csv(out))
        finals[x0], peaks[x0] = m["final_position_error"], m["peak_u_c"]
    assert finals[0.0] != finals[3.0]
    assert best["objective"] == max(finals.values())
    assert best["worst"]["peak_u_c<=0.6"] == max(peaks.values())
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert "velocity.k_v" in best["parameters"] and "plant.x0" not in best["parameters"]
    assert summary["trials"] == 1


@pytest.mark.parametrize(
    "path", sorted((ROOT / "scenarios" / "tunes").glob("*.toml")), ids=lambda p: p.stem
)
def test_every_shipped_tune_spec_can_run(fmu_dir, path):
    """Each shipped spec loads and every run of a trial can be prepared with its values."""
    spec = tune_spec.load(path)
    depends, types = tune.check(spec)
    assert depends and set(spec.search) <= set(types)


def test_cases_are_bounded_by_the_runs_they_make_and_kept_apart_from_set(tmp_path):
    text = SMALL.replace('scenarios = ["helix"]', 'scenarios = ["helix", "broken-line"]')
    text = text.replace('controllers = ["hybrid"]', 'controllers = ["hybrid", "backstepping"]')
    text = text.replace(
        "[objective]",
        '[scenario_controllers]\n"broken-line" = ["hybrid"]\n'
        '[cases]\n"plant.x0" = { range = [0.0, 1.0, 300] }\n[objective]',
    )
    spec = tune_spec.load(_spec(tmp_path, text))  # 2 x 300 + 1 x 300 = 900 runs: allowed
    assert len(tune._jobs(spec, 0, {"velocity.k_v": 1.0})) == 900
    with pytest.raises(cosim.InputError, match="1200 runs per trial"):
        tune_spec.load(_spec(tmp_path, text.replace('"broken-line" = ["hybrid"]\n', "")))
    given = ParameterSet({"plant.x0": 1.0}, "--set")
    with pytest.raises(cosim.InputError, match="cases.plant.x0 is also set by --set"):
        tune_spec.load(spec.path, parameter_sets=[given])
