"""Soak: instantiate/initialize/step/terminate/free cycles of the helix's five FMUs.

    python tests/faults/soak.py new|reset|raw [CYCLES] [WARMUP]

Each cycle is one run of the master over the helix's five FMUs: initialization, 5 steps,
fmi2Terminate. ``new``: every cycle instantiates and frees the five instances
(fmi2Instantiate ... fmi2FreeInstance), the archives extracted once for the process (an
``InstancePool`` that does not reuse instances). ``reset``: the instances are made once and
reset between cycles (``fmi2Reset``, what campaign workers do). ``raw``: the ``new`` cycle
written with plain fmpy calls (no master, inputs left at their start values), to tell what
pythonfmu itself keeps from what the master adds. A last 20 runs without any pool extract
and remove the archives every time. Prints one JSON line: memory growth after
the warm-up, file descriptors, ``sys.path`` entries and temporary folders before and after.
"""

from __future__ import annotations

import gc
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

from fmpy.fmi2 import FMU2Slave

from cosim.api import prepare
from cosim.fmi.pool import InstancePool, release_shared
from cosim.run.master import Master

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "helix.toml"


def rss_mib() -> float:
    """Resident set size of this process [MiB]."""
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * resource.getpagesize() / 2**20


def temp_folders() -> set[str]:
    return {p.name for p in Path(tempfile.gettempdir()).glob("cosim-*")}


def raw_cycle(pool: InstancePool, sc) -> None:
    """Instantiate, initialize, step 5 times, terminate and free each FMU with fmpy."""
    for comp in sc.components:
        md, unzipdir = pool.archive(comp)
        slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=comp.name,
        )
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        for k in range(5):
            slave.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
        slave.terminate()
        slave.fmi2FreeInstance(slave.component)
        resources = os.path.join(unzipdir, "resources")
        while sys.path.count(resources) > 1:
            sys.path.remove(resources)
    pool.instantiated += len(sc.components)


def main(mode: str = "new", cycles: int = 1000, warmup: int = 100) -> dict:
    sc = prepare(SCENARIO, stop=0.05)
    fds0, path0, tmp0 = len(os.listdir("/proc/self/fd")), len(sys.path), temp_folders()
    pool = InstancePool(reuse=mode == "reset")
    start = time.perf_counter()
    for i in range(cycles):
        if mode == "raw":
            raw_cycle(pool, sc)
        else:
            Master(sc, pool).run()
        if i + 1 == warmup:
            gc.collect()
            warm = rss_mib()
    gc.collect()
    end = rss_mib()
    seconds = time.perf_counter() - start
    made = pool.instantiated
    pool.close()
    for _ in range(20):
        Master(sc).run()  # runs without a pool: the process's shared pool (cosim.fmi.pool)
    release_shared()  # as a command does when it ends: then nothing may stay
    return {
        "mode": mode,
        "cycles": cycles,
        "warmup": warmup,
        "instances_made": made,
        "rss_after_warmup_mib": round(warm, 2),
        "rss_end_mib": round(end, 2),
        "growth_mib": round(end - warm, 3),
        "seconds": round(seconds, 1),
        "fds_before": fds0,
        "fds_after": len(os.listdir("/proc/self/fd")),
        "sys_path_before": path0,
        "sys_path_after": len(sys.path),
        "temp_folders_left": sorted(temp_folders() - tmp0),
    }


if __name__ == "__main__":
    figures = main(sys.argv[1], *(int(a) for a in sys.argv[2:4]))
    print(json.dumps(figures), flush=True)
    os._exit(0)  # skip interpreter teardown (see cosim.cli.exit_with)
