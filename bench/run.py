"""Benchmarks of the co-simulation, each a ratio measured side by side in this one run.

    python bench/run.py [--quick] [--only master_vs_raw_ctypes]

Prints ``name: value`` lines. The machines are shared and noisy: a ratio is the median of
the ratios of several adjacent pairs of runs (the order alternating), a time the best of
its repeats. Targets are in the README, never asserted in tests.

* ``master_vs_raw_ctypes``: our master against the raw ctypes loop of ``bench/raw_loop.py``
  over the same five FMUs and wiring (target <= 1.1).
* ``master_vs_libcosim``: against libcosim (libcosimpy) stepping the same FMUs and wiring
  (target <= 0.4).
* ``fmi_overhead``: the co-simulation against the in-process composition of the same math
  (:mod:`auv.composition`).
* ``helix_realtime_factor``: simulated over wall-clock time for the helix (target >= 150).
* ``sweep_parallel_efficiency``: a campaign on 2 workers against 1: ``T1 / (2 T2)``, the
  median of 3 adjacent pairs (target >= 0.9).
* ``tune_overhead``: a serial tune (``scenarios/tunes/helix-gains.toml`` cut to a few
  trials) against the sum of its runs' own wall times: what the optimizer, its SQLite
  storage and the executor add (target <= 1.1); ``tune_trial_overhead_ms`` the same per
  trial.
* ``fmi3_vs_fmi2``: the helix with the FMI 3.0 builds (``build.py --fmi-version 3``, made
  into a temporary folder first) against the FMI 2.0 builds (target <= 1.1: the same code
  behind another API).
* ``controller_vs_chain``: the helix with the controller as one FMU
  (``scenarios/helix-controller.toml``: three components) against the five-component helix,
  equal results (target <= 0.75, stretch 0.6); ``controller_realtime_factor`` and
  ``chain_realtime_factor`` the two runs' simulated over wall-clock time.
* ``instantiate_ms`` / ``reset_ms``: extracting and instantiating one FMU, against
  ``fmi2Reset`` of an instance (the campaign workers reset).

Where the time of one helix step goes: ``step_us`` (the master's step), ``math_us`` (the
composition's step), ``fmu_python_us`` (the five FMU classes' ``set_real``, ``do_step`` and
``get_real`` called from Python, without FMI: the math plus our wrappers),
``fmi_call_floor_us`` (one pythonfmu call that does nothing, times the 14 calls of a step).
"""

from __future__ import annotations

import argparse
import ctypes
import dataclasses
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

import raw_loop  # noqa: E402  (the benchmark's own loop, next to this file)

from auv import composition  # noqa: E402
from auv.components import AdaptiveSMC, Plant, ThrusterAllocation, VelocityController  # noqa: E402
from auv.reference import Helix  # noqa: E402
from cosim.api import prepare, simulate  # noqa: E402
from cosim.campaigns import campaign as campaigns  # noqa: E402
from cosim.campaigns import sweep  # noqa: E402
from cosim.campaigns.options import EngineOptions  # noqa: E402
from cosim.config import paths  # noqa: E402

HELIX = ROOT / "scenarios" / "helix.toml"
HELIX_CONTROLLER = ROOT / "scenarios" / "helix-controller.toml"
CALLS_PER_STEP = 14  # five FMUs: set, step, get each; the reference has no inputs


def best(fn, repeats: int) -> float:
    """Best wall time of ``fn()`` over ``repeats`` calls [s]."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def paired(a, b, repeats: int) -> tuple[float, float, float]:
    """Median over ``repeats`` adjacent pairs of ``time(a) / time(b)``; best times of each."""
    ratios, times_a, times_b = [], [], []
    for i in range(repeats):
        pair = {}
        for name, fn in (("a", a), ("b", b)) if i % 2 == 0 else (("b", b), ("a", a)):
            start = time.perf_counter()
            fn()
            pair[name] = time.perf_counter() - start
        ratios.append(pair["a"] / pair["b"])
        times_a.append(pair["a"])
        times_b.append(pair["b"])
    return statistics.median(ratios), min(times_a), min(times_b)


def compose_helix() -> None:
    """The helix scenario's loop in-process (hybrid controller, the scenario's start pose)."""
    sc = prepare(HELIX)
    p = sc.component("plant").parameters
    plant = Plant()
    plant.reset([p["x0"], p["y0"], p["z0"], p["psi0"]])
    composition.compose(
        Helix(),
        plant,
        VelocityController(),
        AdaptiveSMC(),
        ThrusterAllocation(),
        sc.start_time,
        sc.step_size,
        sc.n_steps,
    )


def libcosim_helix() -> None:
    from cosim.interop.engines import run_libcosim

    run_libcosim(HELIX)


def fmu_python_us(repeats: int) -> float:
    """One helix-like step of the five FMU classes called in-process, no FMI [us]."""
    sys.path.insert(0, str(ROOT / "fmus"))
    from adaptive_smc import AdaptiveSMC as SMCSlave
    from auv_plant import AUVPlant
    from neuro_velocity_controller import NeuroVelocityController
    from reference_trajectory import ReferenceTrajectory
    from thruster_allocation import ThrusterAllocation as AllocationSlave

    plan = []
    for cls in (ReferenceTrajectory, NeuroVelocityController, SMCSlave, AllocationSlave, AUVPlant):
        slave = cls(instance_name=cls.__name__, resources=tempfile.gettempdir())
        slave.setup_experiment(0.0, None, None)
        slave.enter_initialization_mode()
        slave.exit_initialization_mode()
        ins = [vr for vr, v in slave.vars.items() if v.causality.name == "input"]
        outs = [vr for vr, v in slave.vars.items() if v.causality.name == "output"]
        plan.append((slave, ins, [0.1] * len(ins), outs))
    n = 2000

    def steps():
        t = 0.0
        for _ in range(n):
            for slave, ins, values, outs in plan:
                if ins:
                    slave.set_real(list(ins), list(values))
                slave.do_step(t, 0.01)
                slave.get_real(list(outs))
            t += 0.01

    return best(steps, repeats) / n * 1e6


def call_floor_us(repeats: int) -> float:
    """One fmi2GetReal of one variable on the allocation FMU (outputs up to date) [us]."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path = ROOT / "build" / "fmus" / "ThrusterAllocation.fmu"
    md = read_model_description(str(path), validate=False)
    unzipdir = extract(str(path), tempfile.mkdtemp(prefix="bench-floor-"))
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzipdir,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="floor",
    )
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    vr = (ctypes.c_uint * 1)(md.modelVariables[0].valueReference)
    value = (ctypes.c_double * 1)()
    get, component, n = slave.dll.fmi2GetReal, slave.component, 20000

    def calls():
        for _ in range(n):
            get(component, vr, 1, value)

    try:
        return best(calls, repeats) / n * 1e6
    finally:
        slave.terminate()
        slave.fmi2FreeInstance(slave.component)
        shutil.rmtree(unzipdir, ignore_errors=True)


def instantiate_and_reset_ms(repeats: int) -> tuple[float, float]:
    """Mean over the five FMUs of (extract + instantiate, fmi2Reset) [ms], best of repeats."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    sc = prepare(HELIX)
    new_ms, reset_ms = [], []
    for comp in sc.components:
        md = read_model_description(str(comp.fmu), validate=False)
        made, resets = [], []
        for i in range(repeats):
            start = time.perf_counter()
            unzipdir = extract(str(comp.fmu), tempfile.mkdtemp(prefix="bench-inst-"))
            slave = FMU2Slave(
                guid=md.guid,
                unzipDirectory=unzipdir,
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=f"{comp.name}{i}",
            )
            slave.instantiate()
            made.append(time.perf_counter() - start)
            start = time.perf_counter()
            slave.reset()
            resets.append(time.perf_counter() - start)
            slave.fmi2FreeInstance(slave.component)
            shutil.rmtree(unzipdir, ignore_errors=True)
        new_ms.append(min(made) * 1e3)
        reset_ms.append(min(resets) * 1e3)
    return sum(new_ms) / len(new_ms), sum(reset_ms) / len(reset_ms)


def sweep_seconds(workers: int, runs: int) -> float:
    """Wall time of the helix Monte Carlo campaign cut to ``runs`` runs [s]."""
    base = campaigns.load(ROOT / "scenarios" / "campaigns" / "helix-monte-carlo.toml")
    campaign = dataclasses.replace(base, runs=runs)
    out = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    try:
        start = time.perf_counter()
        sweep.run(campaign, out, EngineOptions(workers=workers, quiet=True))
        return time.perf_counter() - start
    finally:
        shutil.rmtree(out, ignore_errors=True)


def tune_overhead(trials: int) -> tuple[float, float]:
    """Wall time of a serial tune over its runs' wall times, and the difference per trial
    [ms]."""
    import pandas as pd

    from cosim.campaigns import tune, tune_spec

    spec = tune_spec.load(ROOT / "scenarios" / "tunes" / "helix-gains.toml", trials=trials)
    out = Path(tempfile.mkdtemp(prefix="bench-tune-"))
    try:
        start = time.perf_counter()
        tune.run(spec, out, EngineOptions(quiet=True))
        wall = time.perf_counter() - start
        runs = pd.read_csv(out / "trials.csv").wall_time.sum()
        return wall / runs, (wall - runs) / trials * 1e3
    finally:
        shutil.rmtree(out, ignore_errors=True)


def fmi3_helix(folder: Path):
    """The helix on the FMI 3.0 builds in ``folder``."""

    def run() -> None:
        with paths.fmu_dir_of(folder):
            simulate(HELIX)

    return run


def build_fmi3(root: Path) -> Path:
    """Build the FMI 3.0 FMUs into ``root/fmus3``."""
    import subprocess

    out = root / "fmus3"
    subprocess.run(
        [sys.executable, str(ROOT / "build.py"), "--fmi-version", "3", "--out", str(out)],
        check=True,
        capture_output=True,
    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats and runs")
    parser.add_argument(
        "--only",
        choices=("master_vs_raw_ctypes", "fmi3_vs_fmi2", "controller_vs_chain"),
        help="measure only this figure (with step_us)",
    )
    parser.add_argument("--repeats", type=int, help="pairs per ratio (default 9, --quick 3)")
    args = parser.parse_args()
    repeats, runs = (3, 6) if args.quick else (9, 24)
    repeats = args.repeats or repeats

    def line(name: str, value: float, digits: int = 3) -> None:
        print(f"{name}: {value:.{digits}g}", flush=True)

    def master() -> None:
        simulate(HELIX)

    def raw() -> None:
        raw_loop.run(HELIX)

    def controller_vs_chain() -> None:
        ratio, one_s, chain_s = paired(lambda: simulate(HELIX_CONTROLLER), master, repeats)
        sc = prepare(HELIX)
        span = sc.stop_time - sc.start_time
        line("controller_vs_chain", ratio)
        line("controller_realtime_factor", span / one_s)
        line("chain_realtime_factor", span / chain_s)

    if args.only == "controller_vs_chain":
        controller_vs_chain()
        line("step_us", best(master, 1) / prepare(HELIX).n_steps * 1e6)
        return
    if args.only == "fmi3_vs_fmi2":
        with tempfile.TemporaryDirectory(prefix="bench-fmi3-") as tmp:
            vs_fmi2, three_s, _ = paired(fmi3_helix(build_fmi3(Path(tmp))), master, repeats)
        line("fmi3_vs_fmi2", vs_fmi2)
        line("step_us", three_s / prepare(HELIX).n_steps * 1e6)
        return
    vs_raw, master_s, _ = paired(master, raw, repeats)
    if args.only == "master_vs_raw_ctypes":
        line("master_vs_raw_ctypes", vs_raw)
        line("step_us", master_s / prepare(HELIX).n_steps * 1e6)
        return
    vs_compose, master_2, compose_s = paired(master, compose_helix, repeats)
    vs_libcosim, master_3, _ = paired(master, libcosim_helix, max(3, repeats // 2))
    master_s = min(master_s, master_2, master_3)
    sc = prepare(HELIX)
    line("master_vs_raw_ctypes", vs_raw)
    line("master_vs_libcosim", vs_libcosim)
    line("fmi_overhead", vs_compose)
    line("helix_realtime_factor", (sc.stop_time - sc.start_time) / master_s)
    floor = call_floor_us(repeats)
    line("step_us", master_s / sc.n_steps * 1e6)
    line("math_us", compose_s / sc.n_steps * 1e6)
    line("fmu_python_us", fmu_python_us(repeats))
    line("fmi_call_floor_us", floor * CALLS_PER_STEP)
    with tempfile.TemporaryDirectory(prefix="bench-fmi3-") as tmp:
        vs_fmi2, _, _ = paired(fmi3_helix(build_fmi3(Path(tmp))), master, repeats)
    line("fmi3_vs_fmi2", vs_fmi2)
    controller_vs_chain()
    new_ms, reset_ms = instantiate_and_reset_ms(repeats)
    line("instantiate_ms", new_ms)
    line("reset_ms", reset_ms)
    # the median of adjacent pairs (1 worker / 2 workers), as for the other ratios
    speedup, _, _ = paired(
        lambda: sweep_seconds(1, runs), lambda: sweep_seconds(2, runs), 1 if args.quick else 3
    )
    line("sweep_parallel_efficiency", speedup / 2)
    ratio, per_trial = tune_overhead(8 if args.quick else 24)
    line("tune_overhead", ratio)
    line("tune_trial_overhead_ms", per_trial)


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)  # skip interpreter teardown: see cosim.cli.exit_with (pythonfmu at exit)
