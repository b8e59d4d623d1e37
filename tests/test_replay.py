"""The exact open-loop replay (scenarios/helix-replay.toml): the controller chain driven by
a recorded run's plant signals reproduces that run's thrust commands bit for bit; a naive
table that also replaces the reference FMU does not (it feeds the reference at t_k where
the closed loop's Gauss-Seidel order feeds t_{k+1})."""

from __future__ import annotations

import csv
from pathlib import Path

from conftest import SCENARIOS, run_cli

CHAIN = ("u_c", "w_c", "r_c", "tau_X", "tau_Z", "tau_N", "T1", "T2", "T3", "T4")
PLANT = ("time", "x", "y", "z", "psi", "u", "w", "r")


def columns(path: Path) -> dict[str, list[str]]:
    """A CSV's columns as text (bit for bit: the shortest round-trip form)."""
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    return {name: [r[j] for r in rows[1:]] for j, name in enumerate(rows[0])}


def test_the_replay_reproduces_the_closed_loop_thrust_commands_bit_for_bit(fmu_dir, tmp_path):
    done = run_cli("run", "helix", "--out", str(tmp_path / "closed.csv"), "--quiet")
    assert done.returncode == 0, done.stderr
    closed = columns(tmp_path / "closed.csv")
    # the shipped log is that run's plant signals (regenerate it when the FMUs change:
    # docs/foreign-fmus.md)
    log = columns(SCENARIOS / "logs" / "helix-plant.csv")
    assert tuple(log) == PLANT and all(log[c] == closed[c] for c in PLANT)

    done = run_cli("run", "helix-replay", "--out", str(tmp_path / "open.csv"), "--quiet")
    assert done.returncode == 0, done.stderr
    replay = columns(tmp_path / "open.csv")
    assert replay["time"] == closed["time"] and len(replay["time"]) == 6001
    for name in CHAIN:
        assert replay[name] == closed[name], name


def test_a_naive_table_of_the_same_rows_is_not_exact(fmu_dir, tmp_path):
    """Replacing the reference FMU by its recorded columns too shifts it by one step."""
    done = run_cli("run", "helix", "--stop", "10", "--out", str(tmp_path / "c.csv"), "--quiet")
    assert done.returncode == 0, done.stderr
    closed = columns(tmp_path / "c.csv")
    fed = (*PLANT, "x_d", "y_d", "z_d", "psi_d", "u_d", "w_d", "r_d")
    with open(tmp_path / "naive.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(fed)
        writer.writerows(zip(*(closed[c] for c in fed)))
    text = (SCENARIOS / "helix-replay.toml").read_text()
    start = text.index("[components.reference]")
    text = text[:start] + text[text.index("[components.velocity]") :]
    start = text.index('[[connections]]\nfrom = "reference"')
    text = text[:start] + text[text.index('[[connections]]\nfrom = "velocity"') :]
    text = text.replace('"logs/helix-plant.csv"', '"naive.csv"').replace("stop_time = 60.0", "")
    text = "\n".join(line for line in text.splitlines() if '"reference.' not in line)
    (tmp_path / "naive.toml").write_text("stop_time = 10.0\n" + text)
    done = run_cli("run", str(tmp_path / "naive.toml"), "--out", str(tmp_path / "n.csv"))
    assert done.returncode == 0, done.stderr
    naive = columns(tmp_path / "n.csv")
    worst = max(abs(float(a) - float(b)) for a, b in zip(naive["T1"], closed["T1"]))
    assert worst > 1e-3  # measured 0.024 over 10 s (docs/foreign-fmus.md)
