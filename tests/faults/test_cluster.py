"""A Dask cluster that shares no filesystem with the client (issue 13, family 8).

A live ``dask scheduler`` and a ``dask worker`` in its own mount namespace, where the
client's scenario folder, its FMU folders and its table file are empty tmpfs mounts: the
worker gets everything a run reads from the client, as data and bytes. A worker without
the package, or with another version of it, gives error rows, not a hang.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import ROOT, SCENARIOS, run_cli

from faults.helpers import mount_namespace

pytestmark = pytest.mark.slow


class Cluster:
    """A scheduler and one worker process, stopped at the end."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.file = folder / "scheduler.json"
        self.processes: list[subprocess.Popen] = []
        self.logs: list[Path] = []

    def start(self, *command: str, name: str) -> None:
        log = self.folder / f"{name}.log"
        self.logs.append(log)
        self.processes.append(
            subprocess.Popen(
                command, stdout=log.open("w"), stderr=subprocess.STDOUT, start_new_session=True
            )
        )

    def scheduler(self) -> str:
        self.start(
            sys.executable,
            "-m",
            "distributed.cli.dask_scheduler",
            "--scheduler-file",
            str(self.file),
            "--port",
            "0",
            "--no-dashboard",
            name="scheduler",
        )
        deadline = time.monotonic() + 60
        while not self.file.is_file() or not self.file.read_text().strip():
            assert time.monotonic() < deadline, self.logs[0].read_text()
            time.sleep(0.2)
        time.sleep(0.2)  # written at once, but read it whole
        return json.loads(self.file.read_text())["address"]

    def worker(self, prefix: list[str] = (), hidden: list[Path] = (), preload: str = "") -> None:
        """A worker (one process, one thread); ``hidden`` folders are empty for it."""
        dask_worker = [
            sys.executable,
            "-m",
            "distributed.cli.dask_worker",
            "--scheduler-file",
            str(self.file),
            "--nworkers",
            "1",
            "--nthreads",
            "1",
            "--no-dashboard",
            "--local-directory",
            str(self.folder / "worker-space"),
        ]
        if preload:
            dask_worker += ["--preload", preload]
        mounts = "".join(f"mount -t tmpfs none '{p}' && " for p in hidden)
        empty = "".join(f"test -z \"$(ls -A '{p}')\" && " for p in hidden)
        script = f"{mounts}{empty}exec {' '.join(dask_worker)}"
        self.start(*prefix, "sh", "-c", script, name=f"worker{len(self.processes)}")

    def wait_for_worker(self, address: str) -> None:
        from distributed import Client

        with Client(address, timeout="20s") as client:
            client.wait_for_workers(1, timeout=60)

    def stop(self) -> None:
        for process in reversed(self.processes):
            try:
                os.killpg(process.pid, 9)
            except ProcessLookupError:
                pass
            process.wait(timeout=30)


@pytest.fixture
def cluster(tmp_path):
    running = Cluster(tmp_path)
    yield running
    running.stop()


def _case(tmp_path: Path) -> Path:
    """A campaign of 3 runs of the helix's controllers on a reference read from a table."""
    case = tmp_path / "case"
    case.mkdir()
    t = np.arange(0.0, 80.0, 0.5)
    table = pd.DataFrame(
        {"time": t, "x_d": 0.4 * t, "y_d": 0.0 * t, "z_d": 0.05 * t, "psi_d": 0.0 * t}
    )
    table["u_d"], table["w_d"], table["r_d"] = 0.4, 0.05, 0.0
    table.to_csv(case / "line.csv", index=False)
    (case / "c.toml").write_text(
        f'scenario = "{SCENARIOS / "helix.toml"}"\ncontroller = "hybrid"\nruns = 3\n'
        'seed = 7\n[vary]\n"plant.x0" = { uniform = [-1.0, 1.0] }\n'
    )
    return case


def _sweep(case: Path, out: Path, *extra: str):
    return run_cli(
        "sweep",
        str(case / "c.toml"),
        "--out",
        str(out),
        "--quiet",
        "--set",
        'reference.path="table"',
        "--set",
        f'reference.table_file="{case / "line.csv"}"',
        *extra,
        process=True,
    )


def _table(folder: Path) -> pd.DataFrame:
    return pd.read_csv(folder / "table.csv").drop(columns=["wall_time"])


def test_a_worker_that_sees_none_of_the_clients_files_gives_the_serial_table(
    fmu_dir, tmp_path, cluster
):
    prefix = mount_namespace()
    if prefix is None:
        pytest.skip("no mount namespace here (unshare --mount is not permitted)")
    case = _case(tmp_path)
    serial = _sweep(case, tmp_path / "serial")
    assert serial.returncode == 0, serial.stderr
    address = cluster.scheduler()
    hidden = [case, SCENARIOS, fmu_dir, ROOT / "build" / "fmus"]
    cluster.worker(prefix, [p for p in hidden if p.is_dir()])
    cluster.wait_for_worker(address)
    remote = _sweep(case, tmp_path / "remote", "--scheduler", address)
    assert remote.returncode == 0, remote.stderr + cluster.logs[-1].read_text()[-3000:]
    assert _table(tmp_path / "remote").equals(_table(tmp_path / "serial"))
    assert (_table(tmp_path / "serial")["error"].isna()).all()  # all three ran, on the table


def _preload(tmp_path: Path, text: str) -> str:
    path = tmp_path / "preload_worker.py"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(
    ("preload", "message"),
    [
        ("import sys\nsys.modules['cosim'] = None\n", "cannot import the engine"),
        (
            "import cosim\ncosim.__version__ = '0.0.0-other'\n",
            "runs another auv-cosim than the client: engine 0.0.0-other",
        ),
    ],
    ids=["package-missing", "version-mismatch"],
)
def test_a_worker_without_the_package_or_with_another_gives_error_rows(
    fmu_dir, tmp_path, cluster, preload, message
):
    case = _case(tmp_path)
    address = cluster.scheduler()
    cluster.worker(preload=_preload(tmp_path, preload))
    cluster.wait_for_worker(address)
    done = _sweep(case, tmp_path / "out", "--scheduler", address)
    assert done.returncode == 1, done.stderr  # environment rows: the campaign is not done
    rows = [json.loads(line) for line in (tmp_path / "out" / "runs.jsonl").read_text().splitlines()]
    assert len(rows) == 3
    assert all(r["error_kind"] == "environment" and message in r["error"] for r in rows), rows
