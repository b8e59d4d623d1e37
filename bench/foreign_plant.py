"""The foreign plant (tests/foreign_plant: C, Modelica-style names, Model Exchange) against
the project's own plant, in the paper's closed loop: how far apart the paths are, and what
each way of integrating it costs, measured side by side in this one run.

    python bench/foreign_plant.py [--quick]

Prints ``name: value`` lines: ``gap_<scenario>_<how>_mm``, the largest distance between
the two paths [mm], and ``time_<how>_vs_own``, the helix's wall time over the own plant's
(the median of adjacent pairs). docs/own-plant.md keeps the table these give.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from cosim import api
from cosim.config import names
from cosim.config.integration import Solver

ROOT = Path(__file__).resolve().parents[1]
_SPEC = importlib.util.spec_from_file_location("foreign", ROOT / "tests/foreign_plant/build.py")
assert _SPEC is not None and _SPEC.loader is not None
foreign = sys.modules["foreign"] = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(foreign)  # tests/foreign_plant/build.py

MAP = names.read(ROOT / "tests" / "foreign_plant" / "names.toml", "bench")
#: how -> (FMU key, solver): the ways of running the foreign plant compared
WAYS = {
    "cvode_1e-5": ("me", Solver()),
    "cvode_1e-7": ("me", Solver("cvode", 1e-7)),
    "cvode_1e-9": ("me", Solver("cvode", 1e-9)),
    "rk4": ("me", Solver("rk4")),
    "euler_1ms": ("me", Solver("euler", step=1e-3)),
    "cs_euler_0.1ms": ("cs", Solver()),
}


DEFAULT = Solver()


def scenario(name: str, fmu: Path | None, solver: Solver = DEFAULT):
    """The paper scenario ``name``, with the foreign plant ``fmu`` (and its map) if given."""
    sc = api.prepare(name)
    if fmu is None:
        return sc
    sc = sc.with_options(replace={"plant": fmu}).with_names("plant", MAP, "bench")
    comps = tuple(replace(c, solver=solver) if c.role == "plant" else c for c in sc.components)
    return replace(sc, components=comps)


def path_of(sc) -> np.ndarray:
    frame = api.simulate(sc)[0].to_dataframe()
    return frame[["x", "y", "z"]].to_numpy()


def timed(sc) -> float:
    start = time.perf_counter()
    api.simulate(sc)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one pair per time ratio")
    args = parser.parse_args()
    pairs = 1 if args.quick else 3
    with tempfile.TemporaryDirectory(prefix="bench-foreign-") as tmp:
        fmus = {
            "me": foreign.build(Path(tmp) / "me"),
            "cs": foreign.build(Path(tmp) / "cs", co_simulation=True),
        }
        for base in ("helix", "broken-line"):
            own = path_of(scenario(base, None))
            ways = WAYS if base == "helix" else {"cvode_1e-5": WAYS["cvode_1e-5"]}
            for how, (key, solver) in ways.items():
                theirs = path_of(scenario(base, fmus[key], solver))
                gap = float(np.sqrt(((own - theirs) ** 2).sum(axis=1)).max())
                print(f"gap_{base}_{how}_mm: {gap * 1e3:.3g}", flush=True)
        own_sc = scenario("helix", None)
        for how, (key, solver) in WAYS.items():
            foreign_sc = scenario("helix", fmus[key], solver)
            ratios = []
            for i in range(pairs):  # adjacent pairs, the order alternating
                if i % 2:
                    b, a = timed(own_sc), timed(foreign_sc)
                else:
                    a, b = timed(foreign_sc), timed(own_sc)
                ratios.append(a / b)
            print(f"time_{how}_vs_own: {float(np.median(ratios)):.3g}", flush=True)


if __name__ == "__main__":
    main()
