"""Scenario files: TOML data describing components, parameters, wiring and the experiment.

A scenario is data, never code. Every key is checked; an unknown key, a wrong type or a
non-finite number is an :class:`~cosim.base.errors.InputError` naming it. The format is
documented in docs/scenarios.md.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from dataclasses import replace as dataclass_replace
from pathlib import Path
from typing import Any

from cosim.base import files
from cosim.base.errors import InputError
from cosim.config import events, fields, inputs, integration, paths, replacing
from cosim.config import names as names_module
from cosim.config.catalog import Catalog
from cosim.config.events import Event
from cosim.config.inputs import InputTable
from cosim.config.integration import Solver
from cosim.config.parameters import ParameterSet, ParameterValue, read_ssv, values_table

ALGORITHMS = ("gauss-seidel", "jacobi")
MAX_STEPS = 1e9
#: Key of a controller table naming SSP parameter sets (it cannot be a component's name).
PARAMETER_SET_KEY = "parameter_set"

_TOP_KEYS = {
    "name",
    "description",
    "start_time",
    "stop_time",
    "step_size",
    "algorithm",
    "order",
    "record",
    "default_controller",
    "components",
    "connections",
    "controllers",
    "metrics",
    "events",
    "inputs",
}
_COMPONENT_KEYS = {"fmu", "parameters", "role", "interface", "solver", "names"}
_CONNECTION_KEYS = {"from", "to", "variables", "to_variables"}


@dataclass(frozen=True)
class Component:
    """One FMU instance: its name in the scenario, its file, its parameter values."""

    name: str
    fmu: Path
    parameters: dict[str, ParameterValue] = field(default_factory=dict)
    replaced: bool = False  # FMU swapped in from the command line (lenient parameters)
    origin: dict[str, str] = field(default_factory=dict)  # parameter -> layer that set it
    role: str | None = None  # the part it plays, named by the scenario (--replace ROLE=FMU)
    interface: str | None = None  # co-simulation or model-exchange; None: CS if offered
    solver: Solver = field(default_factory=Solver)  # a Model Exchange component's
    #: scenario name -> the FMU's variable name ("": none) (cosim.config.names), and where from
    names: dict[str, str] = field(default_factory=dict)
    names_from: str = ""

    def updated(self, values: dict[str, ParameterValue], layer: str) -> Component:
        """This component with ``values`` set on top, each recorded as set by ``layer``."""
        if not values:
            return self
        return dataclass_replace(
            self,
            parameters={**self.parameters, **values},
            origin={**self.origin, **dict.fromkeys(values, layer)},
        )

    def set_by(self, name: str) -> str:
        """The layer that set parameter ``name`` (``scenario`` unless recorded)."""
        return self.origin.get(name, "scenario")


@dataclass(frozen=True)
class Connection:
    """Output ``source.source_var`` feeds input ``target.target_var``."""

    source: str
    source_var: str
    target: str
    target_var: str

    def __str__(self) -> str:
        return f"{self.source}.{self.source_var} -> {self.target}.{self.target_var}"


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. Components are in stepping (signal-flow) order."""

    name: str
    path: Path
    sha256: str
    description: str
    start_time: float
    stop_time: float
    step_size: float
    algorithm: str
    components: tuple[Component, ...]
    connections: tuple[Connection, ...]
    record: tuple[str, ...]
    controllers: dict[str, dict[str, dict[str, ParameterValue]]]
    default_controller: str | None
    controller: str | None = None
    extracted: Path | None = None  # temporary folder of an SSP archive, removed after a run
    controller_sets: dict[str, tuple[ParameterSet, ...]] = field(default_factory=dict)
    metric_options: dict[str, float] = field(default_factory=dict)  # the [metrics] table
    events: tuple[Event, ...] = ()  # the [[events]] (cosim.config.events)
    inputs: tuple[InputTable, ...] = ()  # the [[inputs]] and --input tables (cosim.config.inputs)
    parameter_files: tuple[Path, ...] = ()  # the files of the parameter sets applied on top
    #: replaced component -> the one replacing it (cosim.config.replacing): old names address it
    aliases: dict[str, str] = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        """Number of macro steps from start to stop."""
        return steps_between(self.start_time, self.stop_time, self.step_size)

    def component(self, name: str) -> Component:
        """The component called ``name`` (or replacing the one so called)."""
        name = self.aliases.get(name, name)
        for c in self.components:
            if c.name == name:
                return c
        raise InputError(f"scenario {self.name}: no component named {name!r}")

    def with_grid(
        self, step: float | None = None, stop: float | None = None, algorithm: str | None = None
    ) -> Scenario:
        """The same scenario with another step, stop time or coupling (each checked)."""
        out = self
        if algorithm is not None:
            if algorithm not in ALGORITHMS:
                raise InputError(f"--algorithm must be one of {', '.join(ALGORITHMS)}")
            out = dataclass_replace(out, algorithm=algorithm)
        if step is not None:
            out = dataclass_replace(out, step_size=fields.positive(step, "--step"))
        if stop is not None:
            out = dataclass_replace(out, stop_time=fields.finite(stop, "--stop"))
        _check_grid(out.start_time, out.stop_time, out.step_size, f"scenario {out.name}")
        return out

    def with_options(
        self,
        controller: str | None = None,
        replace: Mapping[str, Path] | None = None,
        step: float | None = None,
        stop: float | None = None,
        algorithm: str | None = None,
    ) -> Scenario:
        """Apply the command-line options; each is checked like the file itself. A scenario
        whose controller was applied already keeps it unless another is named."""
        out = self.with_grid(step, stop, algorithm)
        chosen = controller or (out.default_controller if out.controller is None else None)
        if chosen is not None:
            if chosen not in out.controllers:
                known = ", ".join(sorted(out.controllers)) or "none"
                raise InputError(
                    f"scenario {out.name}: unknown controller {chosen!r} (known: {known})"
                )
            overrides = out.controllers[chosen]
            comps = tuple(
                c.updated(overrides.get(c.name, {}), f"controller {chosen}") for c in out.components
            )
            out = dataclass_replace(out, components=comps, controller=chosen)
            for pset in out.controller_sets.get(chosen, ()):
                out = out.with_parameters(pset)
        for name, fmu in (replace or {}).items():
            out = out.replaced(name, Path(fmu))
        return out

    def replaced(self, name: str, fmu: Path) -> Scenario:
        """The components playing the role ``name`` (or, if none does, the component called
        ``name``) run ``fmu`` instead; the scenario's values for parameters it lacks are
        dropped with a warning (:func:`cosim.run.checks.typed_parameters`). The new FMU's
        interface is its own (co-simulation if it offers it), and a names map of the old
        one is dropped: it described that FMU."""
        if not (fmu.suffix == ".fmu" or len(fmu.parts) > 1):  # a bare name, as in scenarios
            fmu = paths.fmu_dir() / f"{fmu}.fmu"
        names = self._chosen(name, "--replace")
        return dataclass_replace(
            self,
            components=tuple(
                dataclass_replace(c, fmu=fmu, replaced=True, interface=None, names={})
                if c.name in names
                else c
                for c in self.components
            ),
        )

    def _chosen(self, name: str, option: str) -> set[str]:
        """The components playing the role ``name`` or, if none does, the one called so."""
        chosen = [c for c in self.components if c.role == name] or [
            c for c in self.components if c.name == name
        ]
        if not chosen and name in self.aliases:
            raise InputError(
                f"scenario {self.name}: {option} {name}: {name!r} is part of "
                f"{self.aliases[name]!r} here, which replaces it"
            )
        if not chosen:
            roles = sorted({c.role for c in self.components if c.role})
            raise InputError(
                f"scenario {self.name}: {option} {name}: no component plays the role or is "
                f"called {name!r} (roles: {', '.join(roles) or 'none'}; components: "
                f"{', '.join(c.name for c in self.components)})"
            )
        return {c.name for c in chosen}

    def with_names(self, name: str, names: dict[str, str], source: str) -> Scenario:
        """The components playing the role ``name`` (or called ``name``) see their FMU's
        variables through the map ``names`` (:mod:`cosim.config.names`), read from ``source``."""
        chosen = self._chosen(name, "--names")
        return dataclass_replace(
            self,
            components=tuple(
                dataclass_replace(c, names=dict(names), names_from=source)
                if c.name in chosen
                else c
                for c in self.components
            ),
        )

    def with_inputs(self, more: Iterable[InputTable]) -> Scenario:
        """This scenario with the input tables ``more`` too (each ``to`` a component)."""
        more = tuple(replacing.table(self.aliases, t) for t in more)
        _check_feeds(more, {c.name for c in self.components}, f"scenario {self.name}")
        return dataclass_replace(self, inputs=(*self.inputs, *more))

    def with_events(self, more: Iterable[Event]) -> Scenario:
        """This scenario with ``more`` events too (names unique)."""
        more = (replacing.event(self.aliases, e, f"scenario {self.name}") for e in more)
        added = events.unique((*self.events, *more), f"scenario {self.name}")
        return dataclass_replace(self, events=added)

    def with_parameters(self, pset: ParameterSet) -> Scenario:
        """Set a parameter set's values (``component.parameter``) on the components.

        A name of no component is an :class:`InputError`; whether each parameter exists in
        its FMU, with that type, is checked when the FMUs are read.
        """
        by_component = replacing.by_component(self.aliases, dict(pset.by_component), pset.layer)
        out = self
        if events.PREFIX in by_component:  # events.NAME.FIELD: an event's field
            fields = by_component.pop(events.PREFIX)
            out = dataclass_replace(
                self, events=events.with_values(self.events, fields, pset.layer)
            )
        names = {c.name for c in self.components}
        for comp, params in by_component.items():
            if comp not in names:
                raise InputError(
                    f"{pset.layer}: {comp}.{next(iter(params))}: no component "
                    f"{comp!r} in scenario {self.name} (it has: "
                    f"{', '.join(sorted(names))})"
                )
        return dataclass_replace(
            out,
            components=tuple(
                c.updated(by_component.get(c.name, {}), pset.layer) for c in self.components
            ),
            parameter_files=(*out.parameter_files, *([pset.source] if pset.source else [])),
        )


def _check_feeds(tables: Iterable[InputTable], names: set[str], where: str) -> None:
    for table in tables:
        for comp in table.to:
            if comp not in names:
                raise InputError(
                    f"{where}: input table {table.source}: no component {comp!r} "
                    f"(components: {', '.join(sorted(names))})"
                )


def steps_between(start: float, stop: float, step: float) -> int:
    """Whole number of steps of size ``step`` in [start, stop] (checked by the loader)."""
    return int(round((stop - start) / step))


def _check_grid(start: float, stop: float, step: float, where: str) -> None:
    if stop <= start:
        raise InputError(f"{where}: stop_time {stop!r} must be greater than start_time {start!r}")
    steps = (stop - start) / step
    if not math.isfinite(steps) or steps > MAX_STEPS:
        raise InputError(f"{where}: {steps:.3g} steps of {step!r} is more than {MAX_STEPS:.0e}")
    n = round(steps)
    if n < 1:
        raise InputError(
            f"{where}: stop_time - start_time = {stop - start!r} is less than one step of {step!r}"
        )
    if abs(n * step - (stop - start)) > 1e-9 * max(1.0, abs(stop)):
        raise InputError(
            f"{where}: stop_time - start_time = {stop - start!r} is not a whole number of "
            f"steps of {step!r}"
        )
    spacing = math.ulp(max(abs(start), abs(stop)))
    if spacing > 1e-6 * step:  # t0 + k h would repeat times or round by more than 1e-6 h
        raise InputError(
            f"{where}: the grid t0 + k h cannot be represented: near t = "
            f"{max(abs(start), abs(stop))!r} float64's spacing {spacing!r} is more than "
            f"1e-6 of the step {step!r}; start nearer t = 0 or take a larger step"
        )


def _parameters(value: Any, where: str) -> dict[str, ParameterValue]:
    return values_table(fields.table(value, where), where)


def _resolve_files(data: dict, path: Path) -> None:
    """Each ``{ file = ... }`` parameter of one scenario file (before it is merged with
    its base) as the absolute path of that file, checked against the folder of the file
    that names it."""
    for where, values in _parameter_tables(data):
        for key, item in values.items():
            if isinstance(item, dict) and set(item) == {"file"}:
                values[key] = _file_parameter(item["file"], f"{path}: {where}.{key}", path.parent)
    feeds = data.get("inputs")
    for i, spec in enumerate(feeds if isinstance(feeds, list) else []):
        if isinstance(spec, dict) and isinstance(spec.get("file"), str) and spec["file"]:
            spec[inputs.SOURCE_KEY] = spec["file"]
            spec["file"] = _file_parameter(
                spec["file"], f"{path}: inputs[{i}].file", path.parent, "--input COMPONENT=FILE"
            )


def _parameter_tables(data: dict) -> list[tuple[str, dict]]:
    """The parameter tables of a scenario file not yet checked, with their keys: each
    component's ``parameters`` and each controller's tables (what is no table is left to
    :func:`load` to refuse)."""
    components, controllers = data.get("components"), data.get("controllers")
    found = [
        (f"components.{name}.parameters", spec.get("parameters"))
        for name, spec in (components.items() if isinstance(components, dict) else ())
        if isinstance(spec, dict)
    ]
    found += [
        (f"controllers.{ctrl}.{c}", values)
        for ctrl, overrides in (controllers.items() if isinstance(controllers, dict) else ())
        if isinstance(overrides, dict)
        for c, values in overrides.items()
    ]
    return [(where, values) for where, values in found if isinstance(values, dict)]


def _file_parameter(
    value: Any, where: str, base: Path, instead: str = "--set COMPONENT.PARAMETER=PATH"
) -> str:
    """A parameter written ``{ file = "tables/line.csv" }``: a file below the scenario's
    folder (like its FMUs), passed to the FMU as an absolute path. A plain string is text,
    passed as it is; files from elsewhere are given on the command line (``--set``)."""
    text = fields.string(value, f"{where}.file")
    path = Path(text) if Path(text).is_absolute() else base / text
    try:
        resolved = path.resolve()
    except (OSError, RuntimeError) as exc:  # RuntimeError: a loop of links
        raise InputError(f"{where}: {text!r} cannot be resolved: {exc}") from None
    if not resolved.is_relative_to(base.resolve()):
        raise InputError(
            f"{where}: {text!r} is outside the scenario's folder; give such a file on the "
            f"command line ({instead})"
        )
    if not _is_file(resolved):
        raise InputError(f"{where}: file {text!r} not found in the scenario's folder")
    return str(resolved)


def resolve(reference: str | Path, catalog: Catalog) -> Path:
    """Path of a scenario given by name (in the scenario folders, :mod:`cosim.config.paths`) or by
    path."""
    text = str(reference)
    candidate = Path(text)
    if candidate.suffix == ".toml" or candidate.parent != Path("."):
        files.checked(candidate, "text", "scenario file")
        return candidate
    if text in catalog.commands:
        raise InputError(f"{text!r} is a command, not a scenario")
    if not text.startswith("_"):
        for folder in catalog.folders():
            if _is_file(folder / f"{text}.toml"):
                return folder / f"{text}.toml"
    import difflib

    names = available(catalog)
    close = difflib.get_close_matches(text, names, n=1, cutoff=0.75)
    hint = f": did you mean {close[0]!r}?" if close else ""
    raise InputError(f"unknown scenario {text!r}{hint} (known: {', '.join(names) or 'none'})")


def available(catalog: Catalog) -> list[str]:
    """Names of the scenarios in the scenario folders (files starting with ``_`` are parts
    other scenarios start from, not scenarios)."""
    names = set()
    for folder in catalog.folders():
        try:
            names |= {
                p.stem for p in folder.glob("*.toml") if not p.name.startswith("_") and p.is_file()
            }
        except OSError:  # a folder that cannot be listed lists nothing
            continue
    return sorted(names)


def _fmu_path(value: Any, where: str, base: Path) -> Path:
    """An FMU by name (in the build folder) or by path, below the scenario's own folder or
    the build folder: a scenario file never points elsewhere (FMUs from elsewhere are given
    on the command line, ``--replace``)."""
    text = fields.string(value, where)
    if not (text.endswith(".fmu") or "/" in text):
        return paths.fmu_dir() / f"{text}.fmu"
    path = Path(text)
    path = path if path.is_absolute() else base / path
    resolved = path.resolve()
    if not any(resolved.is_relative_to(root.resolve()) for root in (base, paths.fmu_dir())):
        raise InputError(
            f"{where}: {text!r} is outside the scenario's folder and the build "
            "folder; give such an FMU on the command line (--replace NAME=FMU)"
        )
    return path


#: Tables a child scenario replaces whole: a solver's keys depend on its method, and a
#: names map describes one FMU.
_WHOLE = {"solver", "names"}


def _merge(base: dict, over: dict) -> dict:
    """``over`` on top of ``base``: tables merge key by key (but :data:`_WHOLE`), anything
    else is replaced."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict) and key not in _WHOLE:
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _is_file(path: Path) -> bool:
    """``path.is_file()``, False also when the path cannot be asked about (too long, a
    folder without permission)."""
    try:
        return path.is_file()
    except OSError:
        return False


MAX_BASE_DEPTH = 4


def _read(path: Path, digest, folders: list[Path], chain: tuple[Path, ...] = ()) -> dict:
    """Parse ``path`` and the chain of ``base`` files it extends (found in its folder, else
    in ``folders``)."""
    raw = files.read_bounded(path, "text", "scenario")
    digest.update(raw)
    try:
        source = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    data = fields.parse_toml(source, path)
    _resolve_files(data, path)
    if "base" not in data:
        return data
    chain = (*chain, path.resolve())
    inherited = _read(_base_of(path, data.pop("base"), folders, chain), digest, folders, chain)
    for key in ("name", "description"):
        inherited.pop(key, None)
    return _merge(inherited, data)


def _base_of(path: Path, name: Any, folders: list[Path], chain: tuple[Path, ...]) -> Path:
    """The file ``base = name`` of ``path`` names: in its folder, else the first of
    ``folders`` that has it; never ``path`` itself, a link out of its folder, a file of the
    ``chain`` read so far, or one more than :data:`MAX_BASE_DEPTH` deep."""
    if not isinstance(name, str) or Path(name).name != name or not name.endswith(".toml"):
        raise InputError(
            f"{path}: base must be the name of a .toml file (in the same folder "
            "or a scenario folder)"
        )
    found = [
        f / name
        for f in (path.parent, *folders)
        if _is_file(f / name) and (f / name).resolve() != path.resolve()
    ]
    if not found and (path.parent / name).resolve() == path.resolve():
        raise InputError(
            f"{path}: base {name!r} is this file itself, and no scenario folder has another: "
            "a cycle"
        )
    if not found:
        raise InputError(f"{path}: base {name!r} not found in its folder or the scenario folders")
    base = found[0]
    if not base.resolve().is_relative_to(base.parent.resolve()):
        raise InputError(f"{path}: base {name!r} is a link out of its folder; refused")
    if base.resolve() in chain:
        cycle = " -> ".join(p.name for p in (*chain, base.resolve()))
        raise InputError(f"{path}: base files extend each other in a cycle: {cycle}")
    if len(chain) > MAX_BASE_DEPTH:
        raise InputError(f"{path}: base files nested deeper than {MAX_BASE_DEPTH}")
    return base


def load(reference: str | Path, catalog: Catalog) -> Scenario:
    """Read and validate a scenario by name or path; ``catalog`` says what the plugins add
    (:func:`cosim.api.load` passes the registry's).

    A file may say ``base = "other.toml"`` (in its folder, else in a scenario folder): it
    then starts from that file's content (but its name and description) and changes or adds
    tables and keys.
    """
    path = resolve(reference, catalog)
    digest = hashlib.sha256()
    data = _read(path, digest, catalog.folders())
    where = str(path)
    fields.table(data, where, _TOP_KEYS)
    aliases = replacing.apply(data, where)
    fields.required(data, ("stop_time", "step_size", "components"), where)
    name = fields.plain_name(data.get("name", path.stem), f"{where}: name")
    start, stop, step = _time_grid(data, where)
    algorithm = fields.choice(
        data.get("algorithm", "gauss-seidel"), f"{where}: algorithm", ALGORITHMS
    )
    components = _components(data["components"], where, path.parent, digest)
    order = _order(data, components, where)
    connections = _connections(data.get("connections", []), components, where)
    record = _record(data, components, where)
    controllers, controller_sets = _controllers(
        data.get("controllers", {}), components, where, path.parent, digest
    )
    default = data.get("default_controller")
    if default is not None and default not in controllers:
        raise InputError(f"{where}: default_controller {default!r} is not in controllers")
    metric_options = metric_table(data.get("metrics", {}), f"{where}: metrics", catalog)
    scheduled = tuple(
        replacing.event(aliases, e, where)
        for e in events.parse(data.get("events", []), f"{where}: events")
    )
    tables = tuple(
        replacing.table(aliases, t) for t in inputs.from_scenario(data.get("inputs", []), where)
    )
    _check_feeds(tables, set(components), where)
    return Scenario(
        name=name,
        path=path,
        sha256=digest.hexdigest(),
        description=fields.text(data.get("description", ""), f"{where}: description"),
        start_time=start,
        stop_time=stop,
        step_size=step,
        algorithm=algorithm,
        components=tuple(components[n] for n in order),
        connections=connections,
        record=record,
        controllers=controllers,
        default_controller=default,
        controller_sets=controller_sets,
        metric_options=metric_options,
        events=scheduled,
        inputs=tables,
        aliases=aliases,
    )


def _time_grid(data: dict, where: str) -> tuple[float, float, float]:
    """Start, stop and step of a scenario's table, on a grid float64 can represent."""
    start = fields.finite(data.get("start_time", 0.0), f"{where}: start_time")
    stop = fields.finite(data["stop_time"], f"{where}: stop_time")
    step = fields.positive(data["step_size"], f"{where}: step_size")
    _check_grid(start, stop, step, where)
    return start, stop, step


def _components(value: Any, where: str, base: Path, digest) -> dict[str, Component]:
    """The ``[components]`` table, by name (at least one)."""
    components = {
        name: _component(name, spec, where, base, digest)
        for name, spec in fields.table(value, f"{where}: components").items()
    }
    if not components:
        raise InputError(f"{where}: no components")
    return components


def _component(name: Any, spec: Any, where: str, base: Path, digest) -> Component:
    """One component's table (FMU paths and names files below ``base``)."""
    cwhere = f"{where}: components.{fields.component_name(name, f'{where}: component name')}"
    spec = fields.table(spec, cwhere, _COMPONENT_KEYS)
    fields.required(spec, ("fmu",), cwhere)
    if name in (PARAMETER_SET_KEY, events.PREFIX):
        raise InputError(f"{cwhere}: {name!r} is a reserved name")
    params = _parameters(spec.get("parameters", {}), f"{cwhere}.parameters")
    role = fields.string(spec["role"], f"{cwhere}.role") if "role" in spec else None
    interface = spec.get("interface")
    return Component(
        name,
        _fmu_path(spec["fmu"], f"{cwhere}.fmu", base),
        params,
        origin=dict.fromkeys(params, "scenario"),
        role=role,
        interface=None
        if interface is None
        else integration.interface(interface, f"{cwhere}.interface"),
        solver=integration.solver(spec.get("solver", {}), f"{cwhere}.solver"),
        **_names(spec.get("names"), f"{cwhere}.names", base, digest),
    )


def _order(data: dict, components: Mapping[str, Component], where: str) -> tuple[str, ...]:
    """The stepping order: ``order`` (every component once), else the table's."""
    if "order" not in data:
        return tuple(components)
    order = fields.strings(data["order"], f"{where}: order")
    if sorted(order) != sorted(components):
        raise InputError(f"{where}: order must list every component exactly once")
    return order


def _connections(
    value: Any, components: Mapping[str, Component], where: str
) -> tuple[Connection, ...]:
    """The ``[[connections]]``, one per variable; no input is connected twice."""
    if not isinstance(value, list):
        raise InputError(f"{where}: connections must be an array of tables")
    connections = [
        c
        for i, spec in enumerate(value)
        for c in _connection(spec, components, f"{where}: connections[{i}]")
    ]
    targets = [(c.target, c.target_var) for c in connections]
    twice = next((t for t in targets if targets.count(t) > 1), None)
    if twice is not None:
        raise InputError(f"{where}: input {twice[0]}.{twice[1]} is connected twice")
    return tuple(connections)


def _connection(spec: Any, components: Mapping[str, Component], cw: str) -> list[Connection]:
    """One ``[[connections]]`` table: ``variables`` of ``from`` feed ``to_variables`` of
    ``to`` (the same names unless given)."""
    spec = fields.table(spec, cw, _CONNECTION_KEYS)
    fields.required(spec, ("from", "to", "variables"), cw)
    src, dst = fields.string(spec["from"], f"{cw}.from"), fields.string(spec["to"], f"{cw}.to")
    unknown = next((c for c in (src, dst) if c not in components), None)
    if unknown is not None:
        raise InputError(f"{cw}: unknown component {unknown!r}")
    out_vars = fields.strings(spec["variables"], f"{cw}.variables")
    in_vars = fields.strings(spec.get("to_variables", list(out_vars)), f"{cw}.to_variables")
    if len(in_vars) != len(out_vars):
        raise InputError(f"{cw}: to_variables must be as long as variables")
    return [Connection(src, a, dst, b) for a, b in zip(out_vars, in_vars)]


def _record(data: dict, components: Mapping[str, Component], where: str) -> tuple[str, ...]:
    """The ``record`` list: ``component.variable`` entries of known components."""
    record = fields.strings(data["record"], f"{where}: record") if "record" in data else ()
    for item in record:
        comp, _, variable = item.partition(".")
        if comp not in components or not variable:
            raise InputError(f"{where}: record entry {item!r} must be 'component.variable'")
    return record


def _controllers(
    value: Any, components: Mapping[str, Component], where: str, base: Path, digest
) -> tuple[dict[str, dict[str, dict[str, ParameterValue]]], dict[str, tuple[ParameterSet, ...]]]:
    """The ``[controllers]``: each one's parameters by component, and its parameter sets."""
    controllers: dict[str, dict[str, dict[str, ParameterValue]]] = {}
    controller_sets: dict[str, tuple[ParameterSet, ...]] = {}
    for ctrl, overrides in fields.table(value, f"{where}: controllers").items():
        cw = f"{where}: controllers.{fields.plain_name(ctrl, f'{where}: controller name')}"
        overrides = dict(fields.table(overrides, cw))
        if PARAMETER_SET_KEY in overrides:
            key = f"{cw}.{PARAMETER_SET_KEY}"
            controller_sets[ctrl] = _controller_sets(
                overrides.pop(PARAMETER_SET_KEY), key, base, ctrl, digest
            )
        unknown = next((c for c in overrides if c not in components), None)
        if unknown is not None:
            raise InputError(f"{cw}: unknown component {unknown!r}")
        controllers[ctrl] = {
            comp: _parameters(params, f"{cw}.{comp}") for comp, params in overrides.items()
        }
    return controllers, controller_sets


def metric_table(value: Any, where: str, catalog: Catalog) -> dict[str, float]:
    """A ``[metrics]`` table: options of the registered metrics (``catalog``), each checked
    as the metric set declares (``positive`` or ``finite``)."""
    if not value:
        return {}
    kinds = catalog.metric_options
    table = fields.table(value, where, set(kinds))
    return {
        key: (fields.positive if kinds[key] == "positive" else fields.finite)(v, f"{where}.{key}")
        for key, v in table.items()
    }


def _controller_sets(
    value: Any, where: str, base: Path, controller: str, digest
) -> tuple[ParameterSet, ...]:
    """The SSP parameter sets a controller table names (files below the scenario's folder);
    their content is part of the scenario's digest."""
    names = [value] if isinstance(value, str) else value
    if (
        not isinstance(names, list)
        or not names
        or not all(isinstance(n, str) and n.endswith(".ssv") for n in names)
    ):
        raise InputError(f"{where} must be an .ssv file name or a list of them")
    sets = []
    for name in names:
        path = (base / name).resolve()
        if not path.is_relative_to(base.resolve()):
            raise InputError(f"{where}: {name!r} is outside the scenario's folder")
        sets.append(read_ssv(path, layer=f"controller {controller}: {name}", digest=digest))
    return tuple(sets)


def _names(value: Any, where: str, base: Path, digest) -> dict[str, Any]:
    """A component's ``names``: a table, or a TOML file below the scenario's folder (its
    content is part of the scenario's digest)."""
    if value is None:
        return {}
    if isinstance(value, str):
        file = (base / value).resolve()
        if not file.is_relative_to(base.resolve()):
            raise InputError(
                f"{where}: {value!r} is outside the scenario's folder (give such a map on the "
                "command line: --names NAME=FILE)"
            )
        text = files.read_text(file, "text", f"{where}: names file")
        digest.update(text.encode())
        return {"names": names_module.parse(text, f"{where}: {file}"), "names_from": str(file)}
    return {"names": names_module.checked(value, where), "names_from": "scenario"}
