"""Tune specs: which parameters to search, on which runs, for which objective, under which
constraints. A spec is TOML data; every key is checked and an error names it::

    scenarios = ["helix", "broken-line"]   # names, or paths relative to this file
    controllers = ["hybrid", "backstepping"]   # the same parameters apply to each
    stop_time = 30.0                   # optional: each scenario's own otherwise
    trials = 40                        # budget (--trials overrides)
    seed = 0                           # sampler seed (--seed overrides)
    sampler = "tpe"                    # "tpe" (constrained TPE) or "random"
    startup_trials = 10                # TPE: random trials before it models
    parallel_trials = 1                # trials asked at once (never depends on --workers)

    [search]                           # "component.parameter" = one of:
    "velocity.k_v" = { log_uniform = [0.05, 5.0] }
    "velocity.A" = { uniform = [1.0, 8.0] }
    "smc.switching_law" = { values = [true, false] }   # categorical
    "velocity.B" = { same_as = "velocity.D" }          # tied to a searched parameter

    [fixed]                            # set on every run, not searched
    "plant.thrust_saturation" = false

    [cases]                            # every run repeated at each combination (a grid)
    "plant.psi0" = { values = [0.0, 0.5] }     # on every scenario
    [cases.helix]                      # or on one scenario's runs only
    "plant.x0" = { range = [0.0, 2.0, 3] }     # start, stop, count

    [objective]
    metric = "rms_position_error_after"   # any metric of docs/metrics.md, or peak_thrust
    aggregate = "max"                  # over the runs: max, mean or min
    direction = "minimize"             # or "maximize"
    controllers = ["hybrid"]           # optional: the runs it is taken over

    [constraints]                      # on every run: metric = { max = x } and/or { min = x }
    peak_thrust = { max = 1.0 }
    [constraints.backstepping]         # only on the runs of that controller
    peak_thrust = { min = 1.0 }
    [constraints."broken-line/backstepping"]   # or of one scenario (and controller)
    peak_u_c_start = { min = 5.0 }
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from cosim.base import plugins
from cosim.base.errors import InputError
from cosim.campaigns.campaign import GRIDS, check_vary, grid, run_timeout, scenario_reference
from cosim.config import fields
from cosim.config.fields import finite
from cosim.config.parameters import ParameterSet, ParameterValue, checked, split_name, values_table

_TOP = {
    "scenarios",
    "controllers",
    "stop_time",
    "trials",
    "seed",
    "sampler",
    "startup_trials",
    "parallel_trials",
    "search",
    "fixed",
    "objective",
    "constraints",
    "scenario_controllers",
    "run_timeout",
    "cases",
}
_OBJECTIVE = {"metric", "aggregate", "direction", "controllers", "scenarios"}
SAMPLERS = ("tpe", "random")
AGGREGATES = ("max", "mean", "min")
DIRECTIONS = ("minimize", "maximize")
MAX_TRIALS = 1_000_000
MAX_RUNS_PER_TRIAL = 1000


@dataclass(frozen=True)
class Constraint:
    """``metric <= bound`` (``kind == "max"``) or ``>=`` (``"min"``) on every run of
    ``controller`` on ``scenario`` (None: any). Its Optuna value is the worst run's
    violation relative to the bound (to 1 when the bound is 0): <= 0 is met."""

    metric: str
    kind: str
    bound: float
    controller: str | None = None
    scenario: str | None = None  # a scenario's name as the spec lists it (file stem)

    @property
    def id(self) -> str:
        sign = "<=" if self.kind == "max" else ">="
        scope = "/".join(p for p in (self.scenario, self.controller) if p)
        return (
            f"{scope}:{self.metric}{sign}{self.bound:g}"
            if scope
            else f"{self.metric}{sign}{self.bound:g}"
        )

    def applies(self, controller: str | None, scenario: str | None = None) -> bool:
        return (self.controller is None or self.controller == controller) and (
            self.scenario is None or self.scenario == scenario
        )

    def worst(self, values: Sequence[float]) -> float:
        """The worst of the runs' values (NaN if any run has none)."""
        if not values or any(not math.isfinite(v) for v in values):
            return math.nan
        return max(values) if self.kind == "max" else min(values)

    def violation(self, worst: float) -> float:
        """Relative violation of the worst value: <= 0 met, inf if it has no value."""
        if not math.isfinite(worst):
            return math.inf
        excess = worst - self.bound if self.kind == "max" else self.bound - worst
        return excess / (abs(self.bound) or 1.0)


@dataclass(frozen=True)
class Objective:
    metric: str
    aggregate: str = "max"
    direction: str = "minimize"
    controllers: tuple[str, ...] | None = None
    scenarios: tuple[str, ...] | None = None  # scenario labels (None: all)

    def takes(self, scenario: str, controller: str | None) -> bool:
        """Whether the run of ``controller`` on ``scenario`` counts towards the objective."""
        return (self.controllers is None or controller in self.controllers) and (
            self.scenarios is None or scenario in self.scenarios
        )

    def value(self, values: Sequence[float]) -> float:
        """The aggregate of the runs' values; the worst possible if any run has none."""
        if not values or any(not math.isfinite(v) for v in values):
            return math.inf if self.direction == "minimize" else -math.inf
        if self.aggregate == "mean":
            return math.fsum(values) / len(values)
        return max(values) if self.aggregate == "max" else min(values)


@dataclass(frozen=True)
class TuneSpec:
    """A validated tune spec."""

    path: Path
    scenarios: tuple[Path | str, ...]
    controllers: tuple[str | None, ...]
    stop_time: float | None
    trials: int
    seed: int
    sampler: str
    startup_trials: int
    parallel_trials: int
    search: dict[str, dict]
    fixed: dict[str, ParameterValue]
    objective: Objective
    constraints: tuple[Constraint, ...]
    parameter_sets: tuple[ParameterSet, ...] = ()
    content: str = ""  # the spec as canonical JSON, without the trial budget
    scenario_controllers: dict[str, tuple[str, ...]] = field(default_factory=dict)
    run_timeout: float | None = None  # [s] a run taking longer is an error (not identity)
    #: the ``[cases]`` grid of each scenario (by label; none: one case with no values): each
    #: run of a trial once per entry, constraints and objective taken over them all
    cases: dict[str, tuple[dict[str, ParameterValue], ...]] = field(default_factory=dict)

    def cases_of(self, scenario: Path | str) -> tuple[dict[str, ParameterValue], ...]:
        """The cases each run on ``scenario`` is repeated over."""
        return self.cases.get(scenario_label(scenario), ({},))

    def runs(self) -> list[tuple[int, Path | str, int, str | None]]:
        """``(i, scenario, j, controller)`` of every run of a trial, in a fixed order: each
        scenario with each controller, or with those ``scenario_controllers`` names."""
        out = []
        for i, scenario in enumerate(self.scenarios):
            only = self.scenario_controllers.get(scenario_label(scenario))
            out += [
                (i, scenario, j, c)
                for j, c in enumerate(self.controllers)
                if only is None or c in only
            ]
        return out

    def sha256(self, scenario_digests: Sequence[str] = ()) -> str:
        """Identity of the search: the spec (not its budget), the seed, the parameter sets
        given on the command line and the scenarios' content."""
        key = json.dumps(
            [
                self.content,
                self.seed,
                [[p.layer, sorted(p.values.items())] for p in self.parameter_sets],
                list(scenario_digests),
            ],
            sort_keys=True,
        )
        return hashlib.sha256(key.encode()).hexdigest()

    def inputs(
        self, params: dict[str, ParameterValue], case: dict[str, ParameterValue] | None = None
    ) -> dict[str, ParameterValue]:
        """Every value a trial sets: the fixed ones, the sampled ones, the tied ones, and a
        run's ``case`` when given."""
        out = {**self.fixed, **params}
        for key, spec in self.search.items():
            if "same_as" in spec:
                out[key] = params[spec["same_as"]]
        return {**out, **(case or {})}


def _search(key: str, spec, where: str, keys: set[str]) -> dict:
    w = f"{where}: search.{key}"
    split_name(key, w)
    kind, args = fields.distribution(
        key, spec, w, "uniform | log_uniform | values", keys, "searched"
    )
    if kind == "same_as":
        return spec
    if kind in ("normal", "range"):
        raise InputError(
            f"{w}: {kind} is for campaigns; a search needs uniform, log_uniform or values"
        )
    if kind == "values":
        if not isinstance(args, list) or not args:
            raise InputError(f"{w}: values needs a non-empty list")
        for v in args:
            if not isinstance(v, bool | str | int | float):
                raise InputError(f"{w}: values must be numbers, true/false or text")
        values = [finite(v, w) if fields.is_number(v) else checked(v, w) for v in args]
        if len(set(map(repr, values))) != len(values):
            raise InputError(f"{w}: values must be distinct")
        return {kind: values}
    if kind not in ("uniform", "log_uniform"):
        raise InputError(f"{w}: unknown kind {kind!r}")
    if not isinstance(args, list) or len(args) != 2:
        raise InputError(f"{w}: {kind} needs [low, high]")
    low, high = (finite(a, w) for a in args)
    if not low < high:
        raise InputError(f"{w}: {kind} needs [low, high] with low < high")
    if not math.isfinite(high - low):
        raise InputError(f"{w}: {kind} spans more than the largest float")
    if kind == "log_uniform" and low <= 0:
        raise InputError(f"{w}: log_uniform needs low > 0")
    return {kind: [low, high]}


def _fixed(data, where: str) -> dict[str, ParameterValue]:
    if not isinstance(data, dict):
        raise InputError(f"{where}: fixed must be a table")
    for key in data:
        split_name(key, f"{where}: fixed")
    return values_table(data, f"{where}: fixed")


def _grid_table(data: dict, where: str, table: str, taken: dict[str, str]) -> list[tuple]:
    """The ``table`` rows ``key = { values = [...] }`` or ``{ range = [a, b, n] }`` of the
    spec ``where``, checked (each key not in ``taken``: key -> what has it)."""
    out = []
    for key, spec in data.items():
        w = f"{where}: {table}.{key}"
        if key in taken:
            raise InputError(f"{w} is also {taken[key]}")
        if not (isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in GRIDS):
            raise InputError(
                f"{w} must be {{ values = [...] }} or {{ range = [start, stop, count] }}"
            )
        spec = check_vary(key, spec, where, set(data), table)
        size = len(spec["values"]) if "values" in spec else spec["range"][2]
        if size > MAX_RUNS_PER_TRIAL:  # before the grid is made
            raise InputError(f"{w} has {size:g} points, more than {MAX_RUNS_PER_TRIAL}")
        out.append((key, [v if isinstance(v, str) else float(v) for v in grid(spec)]))
    return out


def _cases(
    data, where: str, taken: dict[str, str], scenarios: tuple[str, ...]
) -> dict[str, tuple[dict[str, ParameterValue], ...]]:
    """The ``[cases]`` grid of each scenario: the rows for all, times the scenario's own."""
    w = f"{where}: cases"
    if not isinstance(data, dict):
        raise InputError(f"{w} must be a table")
    common = {k: v for k, v in data.items() if k not in scenarios}
    for key, value in common.items():
        if isinstance(value, dict) and value and all(isinstance(v, dict) for v in value.values()):
            raise InputError(
                f"{w}.{key}: {key!r} is not one of the spec's scenarios ({', '.join(scenarios)})"
            )
    rows = _grid_table(common, where, "cases", taken)
    out = {}
    for label in scenarios:
        own = data.get(label, {})
        if not isinstance(own, dict):
            raise InputError(f"{w}.{label} must be a table of grids")
        these = rows + _grid_table(
            own, where, f"cases.{label}", taken | dict.fromkeys(common, "in [cases]")
        )
        count = math.prod(len(values) for _, values in these)
        if count > MAX_RUNS_PER_TRIAL:
            raise InputError(f"{w}: {label} has {count} cases, more than {MAX_RUNS_PER_TRIAL}")
        out[label] = tuple(
            dict(zip([k for k, _ in these], point))
            for point in itertools.product(*(values for _, values in these))
        )
    return out


def _metric(name, where: str) -> str:
    return plugins.check_metric(name, where)


def _bounds(
    metric: str, bounds, where: str, controller: str | None = None, scenario: str | None = None
) -> list[Constraint]:
    if not isinstance(bounds, dict) or not bounds or set(bounds) - {"max", "min"}:
        raise InputError(f"{where} must be {{ max = x }} and/or {{ min = x }}")
    _metric(metric, where)
    found = [
        Constraint(metric, kind, finite(bounds[kind], f"{where}.{kind}"), controller, scenario)
        for kind in ("max", "min")
        if kind in bounds
    ]
    if len(found) == 2 and found[1].bound > found[0].bound:
        raise InputError(
            f"{where}: min = {found[1].bound!r} is above max = {found[0].bound!r}: "
            "no run can meet it"
        )
    return found


def scenario_label(reference: Path | str) -> str:
    """How a spec's constraints and messages name one of its scenarios: the file stem."""
    return Path(str(reference)).stem


def _scope(
    key: str, w: str, controllers: tuple[str | None, ...], scenarios: tuple[str, ...]
) -> tuple[str | None, str | None]:
    """(controller, scenario) of a constraints sub-table: ``controller``, ``scenario`` or
    ``"scenario/controller"``."""
    scenario, slash, controller = key.rpartition("/")
    if slash:
        if scenario not in scenarios or controller not in controllers:
            raise InputError(
                f"{w}: {key!r} must be 'scenario/controller' of the spec's "
                f"scenarios ({', '.join(scenarios)}) and controllers"
            )
        return controller, scenario
    if key in controllers:
        return key, None
    if key in scenarios:
        return None, key
    raise InputError(f"{w}: {key!r} is not one of the spec's controllers or scenarios")


def _constraints(
    data, where: str, controllers: tuple[str | None, ...], scenarios: tuple[str, ...]
) -> tuple[Constraint, ...]:
    if not isinstance(data, dict):
        raise InputError(f"{where}: constraints must be a table")
    out: list[Constraint] = []
    for key, value in data.items():
        w = f"{where}: constraints.{key}"
        scoped = (
            isinstance(value, dict)
            and value
            and not set(value) <= {"max", "min"}
            and all(isinstance(v, dict) for v in value.values())
        )
        if scoped or "/" in key or key in controllers or key in scenarios:
            controller, scenario = _scope(key, w, controllers, scenarios)
            if not isinstance(value, dict) or not value:
                raise InputError(f"{w} must be a table of metric = {{ max/min = x }}")
            for metric, bounds in value.items():
                out += _bounds(metric, bounds, f"{w}.{metric}", controller, scenario)
        else:
            out += _bounds(key, value, w)
    return tuple(out)


def _objective(
    data, where: str, controllers: tuple[str | None, ...], scenarios: tuple[str, ...]
) -> Objective:
    if not isinstance(data, dict):
        raise InputError(f'{where}: needs an [objective] table with metric = "..."')
    unknown = sorted(set(data) - _OBJECTIVE)
    if unknown:
        raise InputError(f"{where}: objective: unknown key {unknown[0]!r}")
    if "metric" not in data:
        raise InputError(f'{where}: objective needs metric = "..."')
    return Objective(
        _metric(data["metric"], f"{where}: objective.metric"),
        fields.choice(data.get("aggregate", "max"), f"{where}: objective: aggregate", AGGREGATES),
        fields.choice(
            data.get("direction", "minimize"), f"{where}: objective: direction", DIRECTIONS
        ),
        _subset(data, "controllers", controllers, f"{where}: objective"),
        _subset(data, "scenarios", scenarios, f"{where}: objective"),
    )


def _subset(
    data: dict, key: str, known: tuple[str | None, ...], where: str, kind: str | None = None
) -> tuple[str, ...] | None:
    """``data[key]``: names among the spec's ``known`` ``kind`` (controllers or scenarios;
    default: ``key``); None when ``data`` has no ``key``."""
    if key not in data:
        return None
    names = fields.names(data[key], f"{where}.{key}")
    for name in names:
        if name not in known:
            raise InputError(
                f"{where}.{key}: {name!r} is not one of the spec's "
                f"{kind or key} ({', '.join(str(k) for k in known)})"
            )
    return names


def _scenario_controllers(
    data, where: str, controllers: tuple[str | None, ...], scenarios: tuple[str, ...]
) -> dict[str, tuple[str, ...]]:
    w = f"{where}: scenario_controllers"
    if not isinstance(data, dict):
        raise InputError(f"{w} must be a table of scenario = [controllers]")
    out: dict[str, tuple[str, ...]] = {}
    for key in data:
        if key not in scenarios:
            raise InputError(
                f"{w}: {key!r} is not one of the spec's scenarios ({', '.join(scenarios)})"
            )
        out[key] = _subset(data, key, controllers, w, "controllers") or ()
    return out


def load(
    path: Path,
    trials: int | None = None,
    seed: int | None = None,
    parameter_sets: Sequence[ParameterSet] = (),
) -> TuneSpec:
    """Read and check a tune spec (errors name the key); ``trials`` and ``seed`` override
    the spec's, ``parameter_sets`` (``--parameters``, ``--set``) go under the trials'."""
    path = Path(path)
    data = fields.read_toml(path, "tune spec", _TOP)
    where = str(path)
    if "scenarios" not in data:
        raise InputError(f'{where}: needs scenarios = ["name or path", ...]')
    scenarios = tuple(
        scenario_reference(s, path, where, "tune spec")
        for s in fields.names(data["scenarios"], f"{where}: scenarios")
    )
    labels = [scenario_label(s) for s in scenarios]
    if len(set(labels)) != len(labels):
        raise InputError(
            f"{where}: scenarios must have distinct file names (constraints name them so)"
        )
    controllers: tuple[str | None, ...] = (
        fields.names(data["controllers"], f"{where}: controllers")
        if "controllers" in data
        else (None,)
    )
    stop = finite(data["stop_time"], f"{where}: stop_time") if "stop_time" in data else None
    search_raw = data.get("search")
    if not isinstance(search_raw, dict) or not search_raw:
        raise InputError(f"{where}: needs a [search] table naming at least one parameter")
    search = {k: _search(k, v, where, set(search_raw)) for k, v in search_raw.items()}
    for key, spec in search.items():
        if "same_as" in spec and "same_as" in search[spec["same_as"]]:
            raise InputError(
                f"{where}: search.{key}: same_as must name a searched parameter, not a tied one"
            )
    if all("same_as" in spec for spec in search.values()):
        raise InputError(f"{where}: search: nothing is searched, only tied")
    fixed = _fixed(data.get("fixed", {}), where)
    for key in fixed:
        if key in search:
            raise InputError(f"{where}: fixed.{key} is also searched")
    if "objective" not in data:
        raise InputError(f'{where}: needs an [objective] table with metric = "..."')
    taken = dict.fromkeys(search, "searched") | dict.fromkeys(fixed, "fixed")
    for pset in parameter_sets:
        taken |= dict.fromkeys(pset.values, f"set by {pset.layer}")
    cases = _cases(data.get("cases", {}), where, taken, tuple(labels))
    only = _scenario_controllers(
        data.get("scenario_controllers", {}), where, controllers, tuple(labels)
    )
    runs = sum(len(only.get(s, controllers)) * len(cases[s]) for s in labels)
    if runs > MAX_RUNS_PER_TRIAL:
        raise InputError(f"{where}: {runs} runs per trial is more than {MAX_RUNS_PER_TRIAL}")
    budget = fields.whole(data.get("trials", 20), f"{where}: trials", 1, MAX_TRIALS)
    if trials is not None:
        budget = fields.whole(trials, "--trials: trials", 1, MAX_TRIALS)
    seed_value = fields.whole(data.get("seed", 0), f"{where}: seed", 0, 2**32 - 1)
    if seed is not None:
        seed_value = fields.whole(seed, "--seed: seed", 0, 2**32 - 1)
    content = {k: v for k, v in data.items() if k not in ("trials", "run_timeout")}
    return TuneSpec(
        path=path,
        scenarios=scenarios,
        controllers=controllers,
        stop_time=stop,
        trials=budget,
        seed=seed_value,
        sampler=fields.choice(data.get("sampler", "tpe"), f"{where}: sampler", SAMPLERS),
        startup_trials=fields.whole(
            data.get("startup_trials", 10), f"{where}: startup_trials", 0, MAX_TRIALS
        ),
        parallel_trials=fields.whole(
            data.get("parallel_trials", 1), f"{where}: parallel_trials", 1, 1024
        ),
        search=search,
        fixed=fixed,
        objective=_objective(data["objective"], where, controllers, tuple(labels)),
        constraints=_constraints(data.get("constraints", {}), where, controllers, tuple(labels)),
        scenario_controllers=only,
        parameter_sets=tuple(parameter_sets),
        content=json.dumps(content, sort_keys=True, default=str),
        run_timeout=run_timeout(data.get("run_timeout"), f"{where}: run_timeout"),
        cases=cases,
    )
