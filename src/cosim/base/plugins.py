"""What a study adds to the engine: metrics, subcommands and options, registered, not imported.

A plugin is a function ``register(registry: Registry) -> None`` named by an entry point of
the group ``cosim.plugins`` (``[project.entry-points."cosim.plugins"]`` in its
``pyproject.toml``). The engine loads every such plugin once per process, on first use,
in the order of the entry points' names. Through the registry a plugin may

* add metrics (:meth:`Registry.add_metrics`): a function of a run's result table and of
  the scenario's ``[metrics]`` options, returning named numbers; campaigns, tunes and
  their criteria, objectives and constraints then know them by name;
* add subcommands of ``python -m cosim`` (:meth:`Registry.add_command`);
* add options to an engine command (:meth:`Registry.add_option`): the option's arguments,
  and a function that turns them into the command's own arguments before it runs;
* add a folder of named scenarios (:meth:`Registry.add_scenarios`).

The engine names no metric, command or option of a plugin. ``COSIM_PLUGINS`` (a
comma-separated list of ``module:function``), when set, is used instead of the entry
points (a plugin not installed as a package, or none at all: ``COSIM_PLUGINS=``).
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib import import_module
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from cosim.base.errors import InputError

GROUP = "cosim.plugins"
#: The engine's own subcommands: never a plugin's.
#: (the names of :data:`cosim.cli.commands.ENGINE`, in its order: the scenario loader, below
#: the command line, needs them; a test ties the two)
ENGINE_COMMANDS = (
    *("run", "list", "timing", "converge", "check", "export-ssp", "export-osp", "sweep"),
    "tune",
)
#: A metric function: (result table, the scenario's [metrics] options) -> {key: value}.
MetricFunction = Callable[..., Mapping[str, float]]


@dataclass(frozen=True)
class MetricSet:
    """Metrics a plugin computes from a run's result table (a pandas DataFrame).

    ``units`` names every key the function returns, in order, with its unit; ``options``
    the keys a scenario's ``[metrics]`` table may set (passed to the function as keyword
    arguments), each ``"positive"`` or ``"finite"``. ``histograms`` are the keys a
    campaign plots as distributions, ``pareto`` an (error, cost) pair plotted against each
    other with its Pareto front (both minimized; the error also ranks a campaign's worst
    runs). ``why_nan(metric)`` says why a metric of runs that ran can have no value;
    ``starts(metric, options)`` the time a metric's window starts (and the option that sets
    it), if it has one: a run that ends before it can never give the metric a value.
    """

    name: str
    compute: MetricFunction
    units: Mapping[str, str]
    options: Mapping[str, str] = field(default_factory=dict)
    histograms: tuple[str, ...] = ()
    pareto: tuple[str, str] | None = None
    why_nan: Callable[[str], str | None] = field(default=lambda metric: None)
    starts: Callable[[str, Mapping[str, float]], tuple[float, str] | None] = field(
        default=lambda metric, options: None
    )


@dataclass(frozen=True)
class Command:
    """A subcommand: ``configure`` adds its arguments, ``run`` runs it (exit status)."""

    name: str
    help: str
    description: str | None  # None: none (the help line only)
    configure: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


@dataclass(frozen=True)
class Option:
    """Options added to the engine command ``command``: ``configure`` adds the arguments,
    ``apply`` rewrites the parsed arguments into the command's own before it runs, and
    ``finish`` (if given) is called after it succeeded with what it wrote (``run``: the CSV,
    ``export-*``: the archive or structure, ``sweep``: ``table.csv``, ``tune``:
    ``best.ssv``), e.g. to plot it."""

    command: str
    configure: Callable[[argparse.ArgumentParser], None]
    apply: Callable[[argparse.Namespace], None] = field(default=lambda args: None)
    finish: Callable[[argparse.Namespace, Path], None] | None = None


class Registry:
    """Everything the plugins registered."""

    def __init__(self) -> None:
        self.metric_sets: list[MetricSet] = []
        self.commands: dict[str, Command] = {}
        self.options: list[Option] = []
        self.scenario_folders: list[Path] = []

    def add_metrics(self, metric_set: MetricSet) -> None:
        """Register a metric set; a key another set already has is an error."""
        taken = set(self.metric_units())
        clash = [k for k in metric_set.units if k in taken]
        if clash:
            raise ValueError(f"metric {clash[0]!r} of {metric_set.name} is registered already")
        self.metric_sets.append(metric_set)

    def add_command(self, command: Command) -> None:
        """Register a subcommand; a name taken already (by the engine too) is an error."""
        if command.name in self.commands or command.name in ENGINE_COMMANDS:
            raise ValueError(f"command {command.name!r} is registered already")
        self.commands[command.name] = command

    def add_option(self, option: Option) -> None:
        """Register options of an engine command."""
        self.options.append(option)

    def add_scenarios(self, folder: Path) -> None:
        """Register a folder of named scenarios (searched after ``COSIM_SCENARIO_DIR``)."""
        self.scenario_folders.append(Path(folder))

    def metric_units(self) -> dict[str, str]:
        """Every registered metric with its unit, in registration order."""
        return {k: u for s in self.metric_sets for k, u in s.units.items()}

    def error_metric(self) -> str | None:
        """The error of the first registered ``pareto`` pair (ranks a campaign's worst runs)."""
        return next((s.pareto[0] for s in self.metric_sets if s.pareto), None)

    def why_nan(self, metric: str) -> str | None:
        """Why ``metric`` can be NaN for runs that ran, as its metric set explains it."""
        for s in self.metric_sets:
            if metric in s.units:
                return s.why_nan(metric)
        return None

    def starts(self, metric: str, options: Mapping[str, float]) -> tuple[float, str] | None:
        """When ``metric``'s window starts with ``options``, and the option that sets it
        (None: it has no window of its own)."""
        for s in self.metric_sets:
            if metric in s.units:
                return s.starts(metric, options)
        return None

    def metric_options(self) -> dict[str, str]:
        """Every ``[metrics]`` option of the registered metric sets, with its kind."""
        return {k: kind for s in self.metric_sets for k, kind in s.options.items()}

    def metrics(self, table: Any, options: Mapping[str, float]) -> dict[str, float]:
        """Every registered metric of one run's result table (``options``: its scenario's
        ``[metrics]`` table; each set gets the options it declares)."""
        found: dict[str, float] = {}
        for s in self.metric_sets:
            mine = {k: v for k, v in options.items() if k in s.options}
            found.update({k: float(v) for k, v in s.compute(table, **mine).items()})
        return found


_REGISTRY: list[Registry] = []  # the process's registry, built once on first use


def registry() -> Registry:
    """The registry of this process, with every plugin loaded (once)."""
    if not _REGISTRY:
        reg = Registry()
        for name, target in _targets():
            function = _load(name, target)
            try:
                function(reg)
            except Exception as exc:  # a broken plugin is the user's to fix: one line
                raise InputError(
                    f"plugin {name!r} ({target}) failed to register: {type(exc).__name__}: {exc}"
                ) from None
        _REGISTRY.append(reg)
    return _REGISTRY[0]


def _targets() -> list[tuple[str, str]]:
    listed = os.environ.get("COSIM_PLUGINS")
    if listed is not None:
        return [(t.strip(), t.strip()) for t in listed.split(",") if t.strip()]
    found: dict[str, str] = {}
    for ep in entry_points(group=GROUP):  # the first of a name on sys.path wins
        found.setdefault(ep.name, ep.value)
    return sorted(found.items())


def _load(name: str, target: str) -> Callable[[Registry], None]:
    module, _, attribute = target.partition(":")
    try:
        function = getattr(import_module(module), attribute or "register")
    except Exception as exc:  # missing, broken (a syntax error, an error at import), empty
        raise InputError(
            f"plugin {name!r} ({target}) cannot be loaded: {type(exc).__name__}: {exc}"
        ) from None
    if not callable(function):
        raise InputError(f"plugin {name!r} ({target}) is not a function")
    return function


def metric_names() -> tuple[str, ...]:
    """The names of every registered metric."""
    return tuple(registry().metric_units())


def check_metric(name: Any, where: str) -> str:
    """``name`` if it is a registered metric, else an :class:`InputError` saying ``where``."""
    known = metric_names()
    if name not in known:
        listed = ", ".join(known[:6]) + (", ..." if len(known) > 6 else "") or "none registered"
        raise InputError(f"{where}: unknown metric {name!r} (known: {listed})")
    return str(name)
