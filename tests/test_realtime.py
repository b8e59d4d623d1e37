"""Real time: paced runs, late steps, step timing, the UDP stream.

The fast tier asserts what no load can break: a paced run never ends before its time (the
lower bounds). That it ends on time, and how late a late step is at most, depend on the
machine's load: those upper bounds are in the slow tier, with generous margins."""

from __future__ import annotations

import json
import math
import shutil
import socket
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli


def _scenario(folder: Path, probes: Path, stop: float = 2.0, h: float = 0.01) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("Sleeper", "Echo"):
        shutil.copy(probes / f"{name}.fmu", folder / f"{name}.fmu")
    path = folder / "paced.toml"
    path.write_text(
        f'name = "paced"\nstop_time = {stop}\nstep_size = {h}\n'
        '[components.clock]\nfmu = "Sleeper.fmu"\nparameters = { sleep_at = 100.0 }\n'
        '[components.echo]\nfmu = "Echo.fmu"\n'
        '[[connections]]\nfrom = "clock"\nto = "echo"\nvariables = ["s"]\n'
        'to_variables = ["u1"]\n'
    )
    return path


def _run(path: Path, *extra: str) -> tuple[dict, str]:
    out = path.parent / "out.csv"
    done = run_cli("run", str(path), "--out", str(out), "--quiet", *extra)
    assert done.returncode == 0, done.stderr
    return json.loads(out.with_suffix(".json").read_text()), done.stderr


def test_a_paced_run_is_never_ahead_of_the_wall_clock(probe_fmus, tmp_path):
    sidecar, err = _run(_scenario(tmp_path, probe_fmus), "--realtime", "1")
    paced = sidecar["realtime"]
    assert paced["wall_time_s"] >= 2.0, paced
    assert paced["steps"] == 200 and paced["factor"] == 1.0
    assert paced["achieved_factor"] == pytest.approx(2.0 / paced["wall_time_s"])
    assert set(paced["lateness_s"]) == {"p50", "p99", "p99.9", "max"}
    assert set(sidecar["step_wall_s"]) == {"clock", "echo"}
    assert all(q["max"] >= q["p50"] > 0 for q in sidecar["step_wall_s"].values())
    (line,) = [x for x in err.splitlines() if x.startswith("realtime x1:")]
    assert "200 steps in" in line and "deadline misses" in line


@pytest.mark.slow
def test_a_paced_run_ends_on_time(probe_fmus, tmp_path):
    paced = _run(_scenario(tmp_path, probe_fmus), "--realtime", "1")[0]["realtime"]
    assert 2.0 <= paced["wall_time_s"] <= 2.5, paced


@pytest.mark.slow
def test_a_faster_factor_takes_proportionally_less(probe_fmus, tmp_path):
    sidecar, _ = _run(_scenario(tmp_path, probe_fmus, stop=4.0), "--realtime", "4")
    assert 1.0 <= sidecar["realtime"]["wall_time_s"] <= 1.5


def _late_step(probe_fmus, tmp_path) -> dict:
    """One step takes 50 ms more than its 10 ms: it and the few after it (they run at once)
    are late, then the run is back on its deadlines."""
    path = _scenario(tmp_path, probe_fmus)
    path.write_text(path.read_text().replace("sleep_at = 100.0", "sleep_at = 0.5, sleep_s = 0.05"))
    return _run(path, "--realtime", "1")[0]["realtime"]


def test_a_late_step_is_counted(probe_fmus, tmp_path):
    paced = _late_step(probe_fmus, tmp_path)
    assert paced["deadline_misses"] >= 1, paced
    assert paced["lateness_s"]["max"] >= 0.035, paced
    assert paced["wall_time_s"] >= 2.0, paced


@pytest.mark.slow
def test_a_late_steps_lateness_does_not_accumulate(probe_fmus, tmp_path):
    paced = _late_step(probe_fmus, tmp_path)
    assert 1 <= paced["deadline_misses"] <= 8, paced
    assert 0.035 <= paced["lateness_s"]["max"] <= 0.2, paced
    assert 2.0 <= paced["wall_time_s"] <= 2.5, paced  # no drift: the grid stays


def test_an_unpaced_run_has_no_pacing_figures(probe_fmus, tmp_path):
    sidecar, _ = _run(_scenario(tmp_path, probe_fmus))
    assert "realtime" not in sidecar and "step_wall_s" not in sidecar


@pytest.mark.parametrize("factor", ["0", "-1", "nan"])
def test_a_bad_factor_is_one_line(probe_fmus, tmp_path, factor):
    done = run_cli("run", str(_scenario(tmp_path, probe_fmus)), "--realtime", factor)
    assert done.returncode == 2
    assert "--realtime" in done.stderr and len(done.stderr.strip().splitlines()) == 1


def test_the_stream_sends_every_communication_point_as_flat_json(probe_fmus, tmp_path):
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(5.0)
    port = listener.getsockname()[1]
    path = _scenario(tmp_path, probe_fmus, stop=0.5, h=0.1)
    sidecar, _ = _run(path, "--stream", f"udp://127.0.0.1:{port}")
    got = []
    try:
        while len(got) < 6:
            got.append(json.loads(listener.recv(65536)))
    finally:
        listener.close()
    assert [d["timestamp"] for d in got] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    assert list(got[0]) == ["timestamp", "s", "y1", "y2", "yp", "yq"]  # the CSV's columns
    assert got[3]["s"] == pytest.approx(0.3)
    assert sidecar["stream"] == {"url": f"udp://127.0.0.1:{port}", "sent": 6, "failed": 0}


def test_a_stream_without_a_listener_does_not_stop_the_run(probe_fmus, tmp_path):
    closed = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    closed.bind(("127.0.0.1", 0))
    port = closed.getsockname()[1]
    closed.close()  # nobody listens there now
    sidecar, _ = _run(_scenario(tmp_path, probe_fmus), "--stream", f"udp://127.0.0.1:{port}")
    assert sidecar["stream"]["sent"] + sidecar["stream"]["failed"] == 201


def test_a_non_finite_value_is_streamed_as_null():
    from cosim.run.stream import UdpStream

    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(5.0)
    stream = UdpStream(f"udp://127.0.0.1:{listener.getsockname()[1]}")
    stream.keys = ['"a"', '"b"', '"c"']
    stream.view, stream.index = np.array([1.5, math.nan, math.inf]), np.arange(3)
    stream.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stream.where, stream.sent, stream.failed = listener.getsockname(), 0, 0
    stream.after_step(1, 0.25)
    assert json.loads(listener.recv(65536)) == {"timestamp": 0.25, "a": 1.5, "b": None, "c": None}
    listener.close()
    stream.socket.close()


@pytest.mark.parametrize("url", ["tcp://127.0.0.1:9", "udp://127.0.0.1", "udp://:5", "nonsense"])
def test_a_bad_stream_address_is_one_line(probe_fmus, tmp_path, url):
    done = run_cli("run", str(_scenario(tmp_path, probe_fmus)), "--stream", url)
    assert done.returncode == 2
    (line,) = done.stderr.strip().splitlines()
    assert "give udp://HOST:PORT" in line


def test_timing_reports_each_component_and_the_chain(probe_fmus, tmp_path):
    path = _scenario(tmp_path, probe_fmus, stop=1.0)
    out = tmp_path / "timing.json"
    done = run_cli("timing", str(path), "--runs", "2", "--components", "echo", "--out", str(out))
    assert done.returncode == 0, done.stderr
    found = json.loads(out.read_text())
    assert set(found) == {"scenario", "step_size_s", "runs", "steps", "components", "chain"}
    assert found["steps"] == 200 and found["runs"] == 2
    assert set(found["components"]) == {"clock", "echo"}
    assert set(found["chain"]) == {
        "components",
        "p50",
        "p99",
        "p99.9",
        "max",
        "max_over_h",
        "margin_s",
    }
    assert found["chain"]["components"] == ["echo"]
    assert found["chain"]["max"] == pytest.approx(found["components"]["echo"]["max"])
    assert "| chain: echo |" in done.stdout
    bad = run_cli("timing", str(path), "--components", "nosuch")
    assert bad.returncode == 2 and "no component 'nosuch'" in bad.stderr


@pytest.mark.slow  # a wall-clock bound: how soon it ends depends on the load
def test_an_interrupt_ends_a_slowly_paced_run_at_once(probe_fmus, tmp_path):
    """At FACTOR 0.001 one 10 ms step is held for 10 s: SIGINT still ends the run within
    about a second, with its partial result."""
    import os
    import signal
    import subprocess
    import sys
    import time

    path = _scenario(tmp_path, probe_fmus)
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim", "run", str(path), "--realtime", "0.001"]
        + ["--out", str(tmp_path / "slow.csv"), "--quiet"],
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    time.sleep(4.0)  # loaded and initialized: inside the first step's 10 s wait
    sent = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert time.monotonic() - sent < 3.0
    assert (tmp_path / "slow.incomplete.csv").is_file()


def test_a_stream_whose_datagrams_could_not_fit_is_refused_before_the_run(
    probe_fmus, tmp_path, monkeypatch
):
    """The cap lowered here (65507 bytes would need thousands of columns)."""
    from cosim.run import stream

    monkeypatch.setattr(stream, "MAX_DATAGRAM", 100)
    out = tmp_path / "out.csv"
    done = run_cli(
        "run",
        str(_scenario(tmp_path, probe_fmus)),
        "--out",
        str(out),
        "--stream",
        "udp://127.0.0.1:9",
    )
    assert done.returncode == 2
    (line,) = done.stderr.strip().splitlines()
    assert "more than UDP's 100: record fewer columns" in line
    assert not out.exists()
