"""Events during a run (issue 14, part 1): every action on both target kinds, their timing
in both couplings, windows, delays, noise, and every bad event.

The probes: ``Clock`` outputs its time, ``Echo`` outputs what it was fed (``y1`` is the
``u1`` set before the step that ends at the row's time). With ``clock.s -> echo.u1``, the
row at ``t_{k+1}`` shows what ``echo.u1`` was fed at step ``k``: ``s(t_{k+1})`` in
Gauss-Seidel (the clock steps first), ``s(t_k)`` in Jacobi.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import run_cli

from cosim import api

H = 0.1
N = 20  # steps: t = 0 .. 2.0


def _scenario(folder: Path, probes: Path, events: str = "", algorithm: str = "gauss-seidel"):
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("Clock", "Echo"):
        shutil.copy(probes / f"{name}.fmu", folder / f"{name}.fmu")
    path = folder / "probe.toml"
    path.write_text(
        f'name = "probe"\nstop_time = {N * H}\nstep_size = {H}\nalgorithm = "{algorithm}"\n'
        '[components.clock]\nfmu = "Clock.fmu"\n'
        '[components.echo]\nfmu = "Echo.fmu"\nparameters = { p = 1.0, q = 2.0, u2 = 3.0 }\n'
        '[[connections]]\nfrom = "clock"\nto = "echo"\nvariables = ["s"]\n'
        'to_variables = ["u1"]\n' + events
    )
    return path


def _event(at: float, target: str, action: str, until: float | None = None, name="e") -> str:
    window = f"until = {until}\n" if until is not None else ""
    return f'[[events]]\nname = "{name}"\nat = {at}\n{window}target = "{target}"\n{action}\n'


def _run(path: Path, *extra: str) -> pd.DataFrame:
    out = path.parent / "out.csv"
    done = run_cli("run", str(path), "--out", str(out), "--quiet", *extra)
    assert done.returncode == 0, done.stderr
    return pd.read_csv(out)


def _fed(table: pd.DataFrame) -> np.ndarray:
    """What echo.u1 was fed at steps 0 .. N-1 (the rows after each)."""
    return table["y1"].to_numpy()[1:]


def _source(algorithm: str) -> np.ndarray:
    """What clock.s -> echo.u1 carries at steps 0 .. N-1 without events."""
    t = np.arange(N + 1) * H
    return t[1:] if algorithm == "gauss-seidel" else t[:-1]


K_AT, K_UNTIL = 5, 12  # at = 0.5, until = 1.2


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize(
    ("action", "expected"),
    [
        ("stuck = 7.5", lambda s, k: np.full_like(s, 7.5)),
        ("bias = 10.0", lambda s, k: s + 10.0),
        ("scale = -2.0", lambda s, k: s * -2.0),
        ("hold = true", None),  # the value fed at step K_AT - 1
        ("delay = 0.3", None),  # 3 steps, filled with the value at K_AT
    ],
    ids=["stuck", "bias", "scale", "hold", "delay"],
)
def test_a_connection_action_acts_in_its_window_only(
    probe_fmus, tmp_path, algorithm, action, expected
):
    path = _scenario(
        tmp_path, probe_fmus, _event(0.5, "clock.s -> echo.u1", action, 1.2), algorithm
    )
    fed, source = _fed(_run(path)), _source(algorithm)
    want = source.copy()
    window = slice(K_AT, K_UNTIL)
    if action.startswith("hold"):
        want[window] = source[K_AT - 1]
    elif action.startswith("delay"):
        line = np.concatenate([np.full(3, source[K_AT]), source[K_AT:K_UNTIL]])
        want[window] = line[: K_UNTIL - K_AT]
    else:
        want[window] = expected(source[window], K_AT)
    np.testing.assert_allclose(fed, want, rtol=0, atol=1e-12)


def test_the_row_at_an_events_time_shows_the_outputs_before_it(probe_fmus, tmp_path):
    path = _scenario(tmp_path, probe_fmus, _event(0.5, "clock.s -> echo.u1", "stuck = 99.0"))
    table = _run(path)
    assert table["y1"].iloc[K_AT] == pytest.approx(0.5)  # t_5: computed before the event
    assert table["y1"].iloc[K_AT + 1] == 99.0  # then stuck for the rest of the run
    assert (table["y1"].iloc[K_AT + 1 :] == 99.0).all()


@pytest.mark.parametrize(
    ("target", "action", "column", "before", "during"),
    [
        ("echo.p", "set = 4.0", "yp", 1.0, 4.0),  # a tunable parameter
        ("echo.p", "add = 4.0", "yp", 1.0, 5.0),
        ("echo.p", "scale = 3.0", "yp", 1.0, 3.0),
        ("echo.u2", "set = -1.0", "y2", 3.0, -1.0),  # an input nothing feeds
        ("echo.u2", "add = 0.5", "y2", 3.0, 3.5),
        ("echo.u2", "scale = 2.0", "y2", 3.0, 6.0),
        ("echo.u1", "set = 42.0", "y1", None, 42.0),  # overrides its connection
    ],
    ids=["set-p", "add-p", "scale-p", "set-u2", "add-u2", "scale-u2", "set-connected"],
)
def test_a_variable_action_acts_in_its_window_and_until_restores(
    probe_fmus, tmp_path, target, action, column, before, during
):
    path = _scenario(tmp_path, probe_fmus, _event(0.5, target, action, 1.2))
    values = _run(path)[column].to_numpy()[1:]  # during steps 0 .. N-1
    outside = np.r_[0:K_AT, K_UNTIL:N]
    if before is None:  # the connection's value, before and after the window
        np.testing.assert_allclose(values[outside], _source("gauss-seidel")[outside])
    else:
        assert (values[outside] == before).all()
    assert (values[K_AT:K_UNTIL] == during).all()


def test_events_at_the_first_and_at_the_last_step(probe_fmus, tmp_path):
    events = _event(0.0, "echo.u2", "set = 8.0", name="first") + _event(
        (N - 1) * H, "clock.s -> echo.u1", "stuck = -5.0", name="last"
    )
    table = _run(_scenario(tmp_path, probe_fmus, events))
    assert table["y2"].iloc[0] == 3.0 and (table["y2"].iloc[1:] == 8.0).all()
    assert table["y1"].iloc[-1] == -5.0 and table["y1"].iloc[-2] == pytest.approx((N - 1) * H)


def test_noise_is_seeded_and_deterministic(probe_fmus, tmp_path):
    action = "noise = { sd = 0.25, seed = 11 }"
    path = _scenario(tmp_path, probe_fmus, _event(0.5, "clock.s -> echo.u1", action, 1.2))
    first = _run(path)
    again = (path.parent / "out.csv").read_bytes()
    second = _run(path)
    assert (path.parent / "out.csv").read_bytes() == again  # byte for byte
    assert first.equals(second)
    fed, source = _fed(first), _source("gauss-seidel")
    draws = np.random.default_rng(11).standard_normal(K_UNTIL - K_AT) * 0.25
    np.testing.assert_allclose(fed[K_AT:K_UNTIL] - source[K_AT:K_UNTIL], draws, atol=1e-12)
    np.testing.assert_allclose(fed[K_UNTIL:], source[K_UNTIL:], rtol=0, atol=1e-12)
    other = _scenario(
        tmp_path / "other",
        probe_fmus,
        _event(0.5, "clock.s -> echo.u1", "noise = { sd = 0.25, seed = 12 }", 1.2),
    )
    assert not _fed(_run(other))[K_AT:K_UNTIL].tolist() == fed[K_AT:K_UNTIL].tolist()


def test_the_sidecar_lists_every_applied_event(probe_fmus, tmp_path):
    events = _event(0.5, "echo.p", "add = 1.0", 1.0, name="bump")
    path = _scenario(tmp_path, probe_fmus, events)
    _run(path, "--event", "at=1.5,target=clock.s -> echo.u1,noise.sd=0.1,noise.seed=3")
    listed = json.loads((tmp_path / "out.json").read_text())["events"]
    assert [e["name"] for e in listed] == ["bump", "cli1"]
    assert listed[0]["applied_at"] == 0.5 and listed[0]["restored_at"] == 1.0
    assert listed[1]["noise"] == {"sd": 0.1, "seed": 3} and "restored_at" not in listed[1]


def test_an_events_fields_can_be_set_like_parameters(probe_fmus, tmp_path):
    path = _scenario(tmp_path, probe_fmus, _event(0.5, "echo.p", "set = 4.0", name="p"))
    table = _run(path, "--set", "events.p.at=1.0", "--set", "events.p.set=9.0")
    assert (table["yp"].iloc[1:11] == 1.0).all() and (table["yp"].iloc[11:] == 9.0).all()


@pytest.mark.parametrize(
    ("event", "message"),
    [
        (_event(0.5, "echo.nosuch", "set = 1.0"), "echo has no variable 'nosuch'"),
        (_event(0.5, "nosuch.p", "set = 1.0"), "no component 'nosuch'"),
        (_event(0.5, "echo.y1 -> clock.s", "stuck = 1.0"), "no connection echo.y1 -> clock.s"),
        (_event(0.5, "echo.p", "bias = 1.0"), "'bias' does not act on a variable"),
        (_event(0.5, "clock.s -> echo.u1", "add = 1.0"), "'add' does not act on a connection"),
        (_event(0.5, "echo.q", "set = 1.0"), "parameter echo.q is not tunable (fixed)"),
        (_event(0.5, "echo.y1", "set = 1.0"), "echo.y1 is an output"),
        (_event(0.5, "echo.p", "set = 1.0", until=0.5), "until = 0.5 is not after at = 0.5"),
        (_event(0.55, "echo.p", "set = 1.0"), "at = 0.55 is not on the grid of step 0.1"),
        (_event(2.0, "echo.p", "set = 1.0"), "at = 2.0 is outside the run"),
        (_event(-0.1, "echo.p", "set = 1.0"), "at = -0.1 is outside the run"),
        (_event(0.5, "echo.p", "set = 1.0", until=2.5), "until = 2.5 is after the run's end"),
        (_event(0.5, "clock.s -> echo.u1", "delay = 0.25"), "delay = 0.25 is not on the grid"),
        (_event(0.5, "clock.s -> echo.u1", "noise = { sd = -1.0 }"), "noise.sd = -1.0 is negative"),
        (_event(0.5, "clock.s -> echo.u1", "hold = false"), "hold must be true"),
        ('[[events]]\nname = "e"\nat = 0.5\ntarget = "echo.p"\n', "exactly one action"),
        (_event(0.5, "echo.p", "set = 1.0\nadd = 2.0"), "exactly one action"),
        (
            _event(0.5, "echo.u1", "set = 1.0", 1.0, name="a")
            + _event(0.9, "clock.s -> echo.u1", "bias = 1.0", name="b"),
            "event 'b' (t = 0.9 on) and event 'a' act on echo.u1 at the same time",
        ),
        (
            _event(0.5, "echo.p", "set = 1.0", name="a") + _event(0.9, "echo.p", "add = 1.0"),
            "act on echo.p at the same time",
        ),
        (
            _event(0.5, "echo.p", "set = 1.0", name="a")
            + _event(0.9, "echo.u2", "set = 1.0", name="a"),
            "two events are called 'a'",
        ),
    ],
    ids=lambda x: x if isinstance(x, str) and "\n" not in x else None,
)
def test_a_bad_event_is_one_line_before_the_run(probe_fmus, tmp_path, event, message):
    path = _scenario(tmp_path, probe_fmus, event)
    done = run_cli("run", str(path), "--out", str(tmp_path / "out.csv"))
    assert done.returncode == 2, (done.stdout, done.stderr)
    (line,) = done.stderr.strip().splitlines()
    assert message in line, line
    assert not list(tmp_path.glob("out*"))


@pytest.mark.parametrize("later_first", [False, True])
def test_windows_of_one_input_that_do_not_overlap_are_fine(probe_fmus, tmp_path, later_first):
    """One ends where the other begins: the first is undone before the second acts,
    whichever the file lists first."""
    first = _event(0.5, "echo.u1", "set = 1.0", 1.0, name="a")
    second = _event(1.0, "clock.s -> echo.u1", "bias = 100.0", name="b")
    events = second + first if later_first else first + second
    fed = _fed(_run(_scenario(tmp_path, probe_fmus, events)))
    assert (fed[5:10] == 1.0).all() and fed[10] == pytest.approx(101.1)
    assert fed[-1] == pytest.approx(102.0)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("at=1,target=echo.p", "exactly one action"),
        ("at=1,echo.p,set=2", "write key=value pairs separated by commas"),
        ("at=abc,target=echo.p,set=2", "at must be a number"),
    ],
)
def test_a_bad_event_option_is_one_line(probe_fmus, tmp_path, text, message):
    path = _scenario(tmp_path, probe_fmus)
    done = run_cli("run", str(path), "--out", str(tmp_path / "out.csv"), "--event", text)
    assert done.returncode == 2
    (line,) = done.stderr.strip().splitlines()
    assert message in line, line


@pytest.mark.slow
def test_a_campaign_samples_event_fields_and_draws_noise_seeds(probe_fmus, tmp_path):
    """Event fields are campaign variables; a noise event without a seed gets one per run,
    drawn from [seed, run index] after the other samples (a column of the table)."""
    events = _event(0.5, "echo.p", "set = 4.0", name="step") + _event(
        0.5, "clock.s -> echo.u1", "noise = { sd = 0.1 }", name="jitter"
    )
    _scenario(tmp_path, probe_fmus, events)
    (tmp_path / "c.toml").write_text(
        'scenario = "probe.toml"\nruns = 2\nseed = 5\n'
        '[vary]\n"events.step.at" = { values = [0.5, 1.0] }\n'
        '"events.step.set" = { uniform = [5.0, 6.0] }\n'
    )
    env = {"COSIM_PLUGINS": ""}  # no metrics: the probes are no vehicle
    tables = {}
    for name, extra in (("serial", []), ("pool", ["--workers", "2"])):
        done = run_cli(
            "sweep",
            str(tmp_path / "c.toml"),
            "--out",
            str(tmp_path / name),
            "--quiet",
            *extra,
            process=True,
            env=env,
        )
        assert done.returncode == 0, done.stderr
        tables[name] = pd.read_csv(tmp_path / name / "table.csv").drop(columns="wall_time")
    table = tables["serial"]
    assert tables["pool"].equals(table)
    assert sorted(table["events.step.at"]) == [0.5, 0.5, 1.0, 1.0]
    assert table["events.jitter.noise.seed"].is_unique
    assert table["error"].isna().all()
    bad = tmp_path / "bad.toml"
    bad.write_text(
        'scenario = "probe.toml"\nruns = 1\n[vary]\n"events.step.bias" = { values = [1.0] }\n'
    )
    done = run_cli("sweep", str(bad), "--out", str(tmp_path / "b"), process=True, env=env)
    assert done.returncode == 2
    assert "event 'step' has no field 'bias' (fields: at, until, target, set)" in done.stderr


def test_events_survive_an_ssp_archive_that_stays_schema_valid(probe_fmus, tmp_path):
    from fmpy.ssp.ssd import read_ssd

    from cosim.config.ssp import load_ssp

    events = (
        _event(0.5, "echo.p", "add = 1.0", 1.0, name="bump")
        + _event(0.3, "clock.s -> echo.u1", "noise = { sd = 0.2, seed = 4 }", 1.5, name="n")
        + _event(1.6, "clock.s -> echo.u1", "hold = true", name="drop")
        + _event(0.2, "echo.u2", "scale = 2.0", name="double")
    )
    path = _scenario(tmp_path, probe_fmus, events)
    ssp = tmp_path / "probe.ssp"
    done = run_cli("export-ssp", str(path), "--out", str(ssp))
    assert done.returncode == 0, done.stderr
    assert "4 events go into a com.auv-cosim annotation" in done.stderr
    read_ssd(str(ssp), validate=True)
    loaded = load_ssp(ssp, api.catalog(), workdir=tmp_path / "x")

    assert loaded.events == api.load(path).events
    direct, archived = _run(path), _run_ssp(ssp)
    assert archived.equals(direct)


def _run_ssp(ssp: Path) -> pd.DataFrame:
    out = ssp.parent / "from-ssp.csv"
    done = run_cli("run", str(ssp), "--out", str(out), "--quiet")
    assert done.returncode == 0, done.stderr
    return pd.read_csv(out)
