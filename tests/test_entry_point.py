"""Smoke tests of the real entry point, ``python -m cosim``, in fresh processes (the other CLI
tests call :func:`cosim.cli.main` in this process)."""

from __future__ import annotations

from conftest import helix_text, run_cli


def test_a_run_prints_the_csv_path_and_exits_0(fmu_dir, tmp_path):
    out = tmp_path / "h.csv"
    done = run_cli(
        "helix", "--stop", "0.1", "--out", str(out), process=True, tmpdir=tmp_path / "tmp"
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == str(out) and out.is_file()


def test_bad_input_is_one_line_and_exit_2_without_a_traceback(tmp_path):
    done = run_cli("no-such-scenario", process=True, cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.startswith("cosim: error: unknown scenario 'no-such-scenario'")
    assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr


def test_the_study_registers_its_commands_in_a_fresh_process():
    done = run_cli("--help", process=True)
    assert done.returncode == 0
    for command in ("run", "sweep", "tune", "compare", "compare-plants", "report", "claims"):
        assert command in done.stdout


def test_without_plugins_the_engine_alone_runs_and_names_no_study_command(
    fmu_dir, tmp_path, monkeypatch
):
    """COSIM_PLUGINS= (empty) loads none: the engine's commands work, the study's are gone."""
    monkeypatch.setenv("COSIM_PLUGINS", "")
    listed = run_cli("--help", process=True)
    assert listed.returncode == 0 and "compare-plants" not in listed.stdout
    extended = tmp_path / "extended.toml"
    extended.write_text('base = "helix.toml"\nstop_time = 0.1\n')
    done = run_cli("run", str(extended), process=True)
    # without the study no scenario folder is registered: the shipped base is not found
    assert done.returncode == 2 and "base 'helix.toml' not found" in done.stderr
    whole = tmp_path / "whole.toml"
    whole.write_text(helix_text().replace("stop_time = 60.0", "stop_time = 0.1"))
    done = run_cli("run", str(whole), "--out", str(tmp_path / "h.csv"), process=True)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "h.csv").is_file()


def test_a_plugin_option_finishes_after_its_command(fmu_dir, tmp_path, monkeypatch):
    """An Option's finish gets the command's arguments and what it wrote (run: the CSV),
    after it succeeded; the CSV path stays the last line on stdout."""
    (tmp_path / "shout.py").write_text(
        "import sys\n"
        "from cosim.base.plugins import Option\n"
        "def register(registry):\n"
        "    registry.add_option(Option(\n"
        "        'run', lambda p: p.add_argument('--shout', action='store_true'),\n"
        "        finish=lambda args, path: sys.stderr.write(f'finished {path} {args.shout}\\n')))\n"
    )
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    monkeypatch.setenv("COSIM_PLUGINS", "auv_study.plugin:register,shout:register")
    out = tmp_path / "h.csv"
    done = run_cli("helix", "--stop", "0.05", "--shout", "--out", str(out), process=True)
    assert done.returncode == 0, done.stderr
    assert f"finished {out} True" in done.stderr
    assert done.stdout.strip().splitlines()[-1] == str(out)
    failed = run_cli("helix", "--stop", "-1", "--shout", process=True, cwd=tmp_path)
    assert failed.returncode == 2 and "finished" not in failed.stderr
