"""Validation campaigns: many runs of one scenario with varied parameters, pass/fail per run.

A campaign file (TOML, data only) names a scenario and what to vary::

    scenario = "helix"             # name, or path relative to the campaign file
    controller = "hybrid"          # optional
    runs = 20                      # samples of the distributions per grid point (default 1)
    seed = 1
    stop_time = 60.0               # optional
    replace = { plant = "AUVPlantRealistic" }  # optional: role (or component) = FMU
    names = { plant = "plant-names.toml" }     # optional: role (or component) = names map
    run_timeout = 120.0            # optional [s]: a run taking longer is an error row

    [vary]                         # "component.parameter" = one of:
    "plant.x0" = { uniform = [-1.0, 0.0] }
    "plant.m11" = { normal = [80.0, 8.0] }          # mean, standard deviation
    "velocity.k_v" = { values = [0.25, 0.5, 1.0] }  # grid
    "velocity.A" = { range = [1.0, 4.0, 4] }        # grid: start, stop, count
    "velocity.B" = { same_as = "velocity.D" }       # tied to another varied parameter
    "events.loss.at" = { uniform = [10.0, 40.0] }   # a field of an event (cosim.config.events)

    [criteria]                     # metric = { max = ... } and/or { min = ... }
    peak_thrust = { max = 1.0 }
    rms_position_error_after = { max = 0.05 }
    # cosim.campaigns.criteria:
    max_position_error = { max = 1.0, after_event = "loss", window = 20.0 }
    recovery_time = { max = 15.0, event = "loss", within = 0.5 }

Grids are full factorial; run ``i`` draws its distribution samples from
``numpy.random.default_rng([seed, i])``, so a run's inputs never depend on which worker
runs it or in what order. A run is known by a hash of its inputs.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Iterator, Set
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosim import api
from cosim.base.errors import InputError
from cosim.campaigns.criteria import Criterion
from cosim.campaigns.criteria import parse as parse_criterion
from cosim.config import fields, paths
from cosim.config.fields import finite, positive
from cosim.config.parameters import ParameterSet

_TOP = {
    "scenario",
    "controller",
    "replace",
    "names",
    "runs",
    "seed",
    "stop_time",
    "vary",
    "criteria",
    "baseline",
    "run_timeout",
}
DISTRIBUTIONS = ("uniform", "normal")
#: The most runs a campaign may have (``--max-runs`` raises it): counted before any is made.
MAX_RUNS = 100_000
GRIDS = ("values", "range")


@dataclass(frozen=True, slots=True)
class RunSpec:
    """One run: its inputs (``component.parameter`` -> value) and its identity."""

    index: int
    run_id: str
    label: str
    controller: str | None
    inputs: dict[str, Any]


@dataclass(frozen=True)
class Campaign:
    """A validated campaign."""

    path: Path
    scenario: Path | str
    controller: str | None
    runs: int
    seed: int
    stop_time: float | None
    vary: dict[str, dict]
    criteria: dict[str, Criterion]
    baseline: dict[str, str]
    parameter_sets: tuple[ParameterSet, ...] = ()  # --parameters, --set: under the samples
    replace: dict[str, Path] = field(default_factory=dict)  # role -> FMU, as --replace
    names: dict[str, Path] = field(default_factory=dict)  # role -> names map, as --names
    run_timeout: float | None = None  # [s] a run taking longer is an error row
    #: the scenario's noise events without a seed: each run draws one (``events.NAME.noise.seed``)
    noise_events: tuple[str, ...] = ()
    #: ``controller = [...]``: the grid runs for each (the first is :attr:`controller`)
    controllers: tuple[str, ...] = ()

    def count(self) -> int:
        """How many runs :meth:`specs` gives, counted without making them."""
        points = 1
        for spec in self.vary.values():
            kind = _kind(spec)
            if kind == "values":
                points *= len(spec["values"])
            elif kind == "range":
                points *= int(spec["range"][2])
        return points * self.runs * max(len(self.controllers), 1) + len(self.baseline)

    def specs(self) -> list[RunSpec]:
        """Every run of the campaign, in a fixed order (baselines last)."""
        return list(self.iter_specs())

    def iter_specs(self) -> Iterator[RunSpec]:
        """:meth:`specs` one at a time (100000 runs take about 5 s and 100 MiB in all)."""
        grid_keys = [k for k, v in self.vary.items() if _kind(v) in GRIDS]
        grid_values = [grid(self.vary[k]) for k in grid_keys]
        i = -1
        points = list(itertools.product(*grid_values)) if grid_keys else [()]
        for controller in self.controllers or (self.controller,):
            sample = -1  # the same samples for every controller
            for point in points:
                for repeat in range(self.runs):
                    i, sample = i + 1, sample + 1
                    inputs = self._inputs(grid_keys, point, sample)
                    yield self._spec(i, "run", controller, inputs, repeat)
        for label, controller in self.baseline.items():
            i += 1
            yield self._spec(i, label, controller, {}, 0)

    def _inputs(self, grid_keys: list[str], point: tuple, sample: int) -> dict[str, Any]:
        """The inputs of grid ``point``'s run drawing sample ``sample``."""
        rng = np.random.default_rng([self.seed, sample])
        inputs: dict[str, Any] = {
            k: v if isinstance(v, str) else float(v) for k, v in zip(grid_keys, point)
        }
        for key, spec in self.vary.items():
            kind = _kind(spec)
            if kind == "uniform":
                inputs[key] = float(rng.uniform(*spec["uniform"]))
            elif kind == "normal":
                inputs[key] = float(rng.normal(*spec["normal"]))
        for key, spec in self.vary.items():
            if _kind(spec) == "same_as":
                inputs[key] = inputs[spec["same_as"]]
        for name in self.noise_events:  # drawn last: the other samples stay the same
            key = f"events.{name}.noise.seed"
            if key not in inputs:
                inputs[key] = int(rng.integers(0, 2**31 - 1))
        return inputs

    def _spec(
        self, i: int, label: str, controller: str | None, inputs: dict, repeat: int
    ) -> RunSpec:
        # the repeat number keeps repeated grid points (no distribution) distinct runs
        key = json.dumps(
            [str(self.scenario), controller, self.stop_time, repeat, sorted(inputs.items())],
            sort_keys=True,
        )
        if self.parameter_sets:  # (kept out of the key when empty: older run ids stay valid)
            key += json.dumps([[p.layer, sorted(p.values.items())] for p in self.parameter_sets])
        return RunSpec(i, hashlib.sha256(key.encode()).hexdigest()[:16], label, controller, inputs)

    def passed(self, metrics: dict[str, float], not_judged: Set[str] = frozenset()) -> bool:
        """Whether a run's metrics meet every criterion it can judge (NaN fails; the
        columns ``not_judged``, past the end of a run that ended early, are left out)."""
        return all(
            c.column in not_judged or c.met(metrics.get(c.column, math.nan))
            for c in self.criteria.values()
        )


def _kind(spec: dict) -> str:
    return next(iter(spec))


def grid(spec: dict) -> list[float]:
    if "values" in spec:
        return list(spec["values"])
    start, stop, count = spec["range"]
    return list(np.linspace(start, stop, int(count)))


def check_vary(key: str, spec, where: str, keys: set[str], table: str = "vary") -> dict:
    """A ``table`` entry ``key = { kind = args }`` of the file ``where``, checked."""
    w = f"{where}: {table}.{key}"
    if "." not in key:
        raise InputError(f"{w}: name it 'component.parameter'")
    kind, args = fields.distribution(
        key, spec, w, "uniform | normal | values | range", keys, "varied"
    )
    if kind == "same_as":
        return spec
    if kind not in DISTRIBUTIONS + GRIDS:
        raise InputError(f"{w}: unknown kind {kind!r}")
    if not isinstance(args, list) or not args:
        raise InputError(f"{w}: {kind} needs a non-empty list")
    if kind == "values" and key.startswith("events.") and key.endswith(".target"):
        if not all(isinstance(a, str) and a for a in args):
            raise InputError(f"{w}: an event's target is a string (a variable or a connection)")
        return {kind: list(args)}
    nums = [finite(a, w) for a in args]
    if kind == "uniform" and (len(nums) != 2 or nums[0] > nums[1]):
        raise InputError(f"{w}: uniform needs [low, high] with low <= high")
    if kind == "uniform" and not math.isfinite(nums[1] - nums[0]):
        raise InputError(f"{w}: uniform [low, high] spans more than a float can hold")
    if kind == "normal" and (len(nums) != 2 or nums[1] < 0):
        raise InputError(f"{w}: normal needs [mean, standard deviation >= 0]")
    if kind == "range" and (len(nums) != 3 or not nums[2].is_integer() or nums[2] < 1):
        raise InputError(f"{w}: range needs [start, stop, count >= 1] (count whole)")
    return {kind: nums}


def scenario_reference(text: str, spec: Path, where: str, kind: str = "campaign") -> Path | str:
    """A scenario named in a campaign or tune file ``spec``: a name, or a path relative to
    ``spec`` that must stay below its folder or a scenario folder."""
    if not (text.endswith((".toml", ".ssp")) or "/" in text):
        return text
    scenario = (spec.parent / text).resolve()
    roots = (spec.parent.resolve(), *(f.resolve() for f in api.catalog().folders()))
    if not any(scenario.is_relative_to(root) for root in roots):
        raise InputError(
            f"{where}: scenario {text!r} is outside the {kind}'s folder and the scenario folders"
        )
    return scenario


def load(path: Path) -> Campaign:
    """Read and check a campaign file (errors name the key)."""
    path = Path(path)
    data = fields.read_toml(path, "campaign file", _TOP)
    where = str(path)
    if "scenario" not in data or not isinstance(data["scenario"], str):
        raise InputError(f'{where}: needs scenario = "name or path"')
    scenario = scenario_reference(data["scenario"], path, where)
    runs = fields.whole(data.get("runs", 1), f"{where}: runs", 1)
    seed = fields.whole(data.get("seed", 0), f"{where}: seed", 0)
    stop = finite(data["stop_time"], f"{where}: stop_time") if "stop_time" in data else None
    vary_raw = data.get("vary", {})
    if not isinstance(vary_raw, dict):
        raise InputError(f"{where}: vary must be a table")
    vary = {k: check_vary(k, v, where, set(vary_raw)) for k, v in vary_raw.items()}
    for key, spec in vary.items():
        if _kind(spec) == "same_as" and _kind(vary[spec["same_as"]]) == "same_as":
            raise InputError(
                f"{where}: vary.{key}: same_as must name a parameter that is "
                "itself varied, not tied"
            )
    if not isinstance(data.get("criteria", {}), dict):
        raise InputError(f"{where}: criteria must be a table")
    criteria = {
        str(name): parse_criterion(name, bounds, f"{where}: criteria")
        for name, bounds in data.get("criteria", {}).items()
    }
    baseline = data.get("baseline", {})
    if not isinstance(baseline, dict) or not all(isinstance(v, str) for v in baseline.values()):
        raise InputError(f"{where}: baseline must map labels to controller names")
    controller = data.get("controller")
    controllers: tuple[str, ...] = ()
    if isinstance(controller, list):  # every run of the grid for each, on the same samples
        if not controller or not all(isinstance(c, str) for c in controller):
            raise InputError(f"{where}: controller must be a name or a list of names")
        if len(set(controller)) != len(controller):
            raise InputError(f"{where}: controller lists a name twice")
        controllers, controller = tuple(controller), controller[0]
    elif controller is not None and not isinstance(controller, str):
        raise InputError(f"{where}: controller must be a name or a list of names")
    return Campaign(
        path,
        scenario,
        controller,
        runs,
        seed,
        stop,
        vary,
        criteria,
        baseline,
        replace=_replace(data.get("replace", {}), path, where),
        names=_names(data.get("names", {}), path, where),
        run_timeout=run_timeout(data.get("run_timeout"), f"{where}: run_timeout"),
        controllers=controllers,
    )


def _names(value, path: Path, where: str) -> dict[str, Path]:
    """The ``names`` table: role (or component) -> a names map file (from the file's
    folder), as ``--names``."""
    if not isinstance(value, dict):
        raise InputError(f"{where}: names must be a table of role = names map file")
    out = {}
    for name, file in value.items():
        if not isinstance(file, str) or not file:
            raise InputError(f"{where}: names.{name} must be the path of a names map file")
        out[name] = path.parent / file
    return out


def run_timeout(value: Any, where: str) -> float | None:
    """A run timeout [s]: None, or a positive finite number."""
    return None if value is None else positive(value, where)


def _replace(value, path: Path, where: str) -> dict[str, Path]:
    """The ``replace`` table: role (or component) -> an FMU by name (in the build folder)
    or a path from the file."""
    if not isinstance(value, dict):
        raise InputError(f"{where}: replace must be a table of role = FMU")
    out = {}
    for name, fmu in value.items():
        if not isinstance(fmu, str) or not fmu:
            raise InputError(f"{where}: replace.{name} must be an FMU name or path")
        plain = not (fmu.endswith(".fmu") or "/" in fmu)
        out[name] = paths.fmu_dir() / f"{fmu}.fmu" if plain else path.parent / fmu
    return out
