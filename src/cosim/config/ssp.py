"""SSP 1.0 archives read back as scenarios (the writer: :mod:`cosim.interop.ssp_writer`).

``load_ssp`` turns an archive back into a :class:`Scenario` for our master, reading
parameter bindings inline or from ``.ssv`` files in the archive, on components and on the
system (names ``component.parameter``); entries that would land outside the extraction
folder are refused first.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from xml.etree import ElementTree as ET

from cosim.base import files, scratch
from cosim.base.archives import safe_extract
from cosim.base.errors import InputError
from cosim.config import events, integration
from cosim.config.catalog import Catalog
from cosim.config.fields import component_name, finite, plain_name, positive
from cosim.config.integration import CO_SIMULATION, MODEL_EXCHANGE
from cosim.config.names import checked, inverse
from cosim.config.parameters import ParameterValue, parameters_of, split_name, ssv_root
from cosim.config.scenario import ALGORITHMS, Component, Connection, Scenario, metric_table

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "cosim": "https://auv-cosim/SSP/annotations",
}


def load_ssp(path: Path, catalog: Catalog, workdir: Path | None = None) -> Scenario:
    """A :class:`Scenario` from an SSP archive (extracted into ``workdir`` or a temp folder);
    ``catalog`` says which metric options its annotations may set."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"SSP archive {path} not found")
    owned = workdir is None
    target = Path(workdir) if workdir is not None else scratch.hold("cosim-ssp-")
    try:
        safe_extract(path, target)
        sc = _parse(path, target, catalog)
    except BaseException:
        if owned:
            scratch.release(target)
        raise
    return replace(sc, extracted=target if owned else None)


def _bound(element, path: Path, target: Path, where: str) -> dict[str, ParameterValue]:
    """The values an element's ``ssd:ParameterBindings`` bind, in order (a later one wins):
    inline ``ssd:ParameterValues`` or an ``.ssv`` file of the archive (``source``). A
    ``prefix``, another binding type or a parameter mapping is refused: not applied here."""
    values: dict[str, ParameterValue] = {}
    for binding in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        kind = binding.get("type", SSV_TYPE)
        if kind != SSV_TYPE:
            raise InputError(
                f"{where}: parameter binding of type {kind!r} is not supported (only {SSV_TYPE})"
            )
        if binding.find("ssd:ParameterMapping", NS) is not None:
            raise InputError(f"{where}: parameter mappings are not supported")
        source = binding.get("source")
        if source:
            file = (target / source).resolve()
            if target.resolve() not in file.parents or not file.is_file():
                raise InputError(
                    f"{where}: parameter binding source {source!r} is not a file in the archive"
                )
            sets = [ssv_root(file, f"{where}: {source}")]
        else:
            sets = binding.findall("ssd:ParameterValues/ssv:ParameterSet", NS)
        if not sets:
            raise InputError(f"{where}: a parameter binding has no ssv:ParameterSet")
        if binding.get("prefix"):
            raise InputError(
                f"{where}: parameter binding prefix {binding.get('prefix')!r} is "
                "not supported (give the names in full)"
            )
        for pset in sets:
            values.update(parameters_of(pset, where))
    return values


SSV_TYPE = "application/x-ssp-parameter-set"
FMU_TYPE = "application/x-fmu-sharedlibrary"


def _refuse_unsupported(system: ET.Element, path: Path) -> None:
    """One line for what this master cannot run as written, instead of dropping it: nested
    systems, elements other than FMU components, model exchange, signal dictionaries."""
    for element in system.findall("ssd:Elements/*", NS):
        tag = element.tag.rpartition("}")[2]
        name = element.get("name", "?")
        if tag == "System":
            raise InputError(f"{path}: nested system {name!r} is not supported (flatten it)")
        if tag != "Component":
            raise InputError(
                f"{path}: element {tag} {name!r} is not supported (only FMU components)"
            )
        kind = element.get("type", FMU_TYPE)
        if kind != FMU_TYPE:
            raise InputError(
                f"{path}: component {name!r} of type {kind!r} is not supported (only FMUs)"
            )
        if element.get("implementation", "any") not in ("CoSimulation", "ModelExchange", "any"):
            raise InputError(
                f"{path}: component {name!r}: implementation "
                f"{element.get('implementation')!r} is not supported"
            )
    if system.find("ssd:SignalDictionaries", NS) is not None:
        raise InputError(f"{path}: signal dictionaries are not supported")


def _parse(path: Path, target: Path, catalog: Catalog) -> Scenario:
    try:
        return _parse_ssd(path, target, catalog)
    except (TypeError, ValueError, AttributeError) as exc:
        raise InputError(f"{path}: SystemStructure.ssd is malformed: {exc}") from None


def _parse_ssd(path: Path, target: Path, catalog: Catalog) -> Scenario:
    root = _root(path, target)
    system = root.find("ssd:System", NS)
    if system is None:
        raise InputError(f"{path}: SystemStructure.ssd has no System")
    _refuse_unsupported(system, path)
    components = _components(system, path, target)
    names = {c.name for c in components}
    connections = _connections(system, names, path)
    start, stop, step = _experiment(root, path)
    master = root.find(".//cosim:Master", NS)
    record = _record(root, names, path)
    components = _with_roles(root, components, names, path)
    components = _carried_files(root, components, target, path)
    components = _how_run(root, system, components, path)
    by_name = {c.name: c for c in components}
    connections = [  # the SSD names the FMUs' variables; the run, the scenario's
        Connection(
            c.source,
            _ours(by_name[c.source], c.source_var),
            c.target,
            _ours(by_name[c.target], c.target_var),
        )
        for c in connections
    ]
    metric_options = metric_table(
        {
            m.get("name"): _number(m.get("value"), f"{path}: metric option {m.get('name')}")
            for m in root.findall(".//cosim:MetricOption", NS)
        },
        f"{path}: metrics",
        catalog,
    )
    scheduled = tuple(
        _event(e, f"{path}: event {i + 1}")
        for i, e in enumerate(root.findall(".//cosim:Event", NS))
    )
    settings: dict[str, str] = dict(master.attrib) if master is not None else {}
    algorithm = settings.get("algorithm", "gauss-seidel")
    if algorithm not in ALGORITHMS:
        raise InputError(f"{path}: algorithm {algorithm!r} must be one of {', '.join(ALGORITHMS)}")
    controller = settings.get("controller")
    sc = Scenario(
        name=plain_name(system.get("name") or path.stem, f"{path}: system name"),
        path=path,
        sha256=files.digest(path),
        description=system.get("description", ""),
        start_time=finite(start, f"{path}: startTime"),
        stop_time=finite(stop, f"{path}: stopTime"),
        step_size=positive(step, f"{path}: baseStepSize"),
        algorithm=algorithm,
        components=tuple(components),
        connections=tuple(connections),
        record=record,
        controllers={},
        default_controller=None,
        controller=plain_name(controller, f"{path}: controller") if controller else None,
        metric_options=metric_options,
    ).with_events(scheduled)
    return sc.with_options()  # checks the time grid


def _root(path: Path, target: Path) -> ET.Element:
    """The root of the extracted archive's ``SystemStructure.ssd`` (read with a bound)."""
    ssd = target / "SystemStructure.ssd"
    if not ssd.is_file():
        raise InputError(f"{path} has no SystemStructure.ssd")
    data = files.read_bounded(ssd, "text", f"{path}: SystemStructure.ssd")
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        raise InputError(f"{path}: SystemStructure.ssd is not valid XML: {exc}") from None


def _components(system: ET.Element, path: Path, target: Path) -> list[Component]:
    """The system's components (FMUs inside the archive, names unique) with the values
    their own and the system's parameter bindings give them."""
    components: list[Component] = []
    for element in system.findall("ssd:Elements/ssd:Component", NS):
        if not element.get("name"):
            raise InputError(f"{path}: a component has no name")
        name = component_name(element.get("name"), f"{path}: component name")
        fmu = (target / element.get("source", "")).resolve()
        if target.resolve() not in fmu.parents:
            raise InputError(f"{path}: component {name!r} source is outside the archive")
        if any(c.name == name for c in components):
            raise InputError(f"{path}: two components are called {name!r}")
        params = _bound(element, path, target, f"{path}: component {name!r}")
        components.append(Component(name, fmu, params, origin=dict.fromkeys(params, "scenario")))
    names = {c.name for c in components}
    for key, value in _bound(system, path, target, f"{path}: system").items():
        comp, param = split_name(key, f"{path}: system parameter binding")
        if comp not in names:
            raise InputError(f"{path}: system parameter {key!r} names no component")
        components = [
            c.updated({param: value}, "scenario") if c.name == comp else c for c in components
        ]
    return components


def _connections(system: ET.Element, names: set[str], path: Path) -> list[Connection]:
    """The system's connections, as the SSD names the variables (no transformations)."""
    connections = []
    for c in system.findall("ssd:Connections/ssd:Connection", NS):
        if any(child.tag.endswith("Transformation") for child in c):
            raise InputError(
                f"{path}: connection {c.get('startElement')}."
                f"{c.get('startConnector')}: transformations are not supported"
            )
        conn = Connection(
            c.get("startElement") or "",
            c.get("startConnector") or "",
            c.get("endElement") or "",
            c.get("endConnector") or "",
        )
        if conn.source not in names or conn.target not in names:
            raise InputError(f"{path}: connection {conn} names an unknown component")
        connections.append(conn)
    return connections


def _experiment(root: ET.Element, path: Path) -> tuple[float, float, float]:
    """Start, stop and step of the ``DefaultExperiment`` and the OSP algorithm."""
    experiment = root.find("ssd:DefaultExperiment", NS)
    start = float(experiment.get("startTime", 0.0)) if experiment is not None else 0.0
    stop_text = experiment.get("stopTime") if experiment is not None else None
    step = root.find(".//osp:FixedStepAlgorithm", NS)
    if not stop_text or step is None:
        raise InputError(
            f"{path}: needs a DefaultExperiment stopTime and an OSP FixedStepAlgorithm baseStepSize"
        )
    return start, float(stop_text), float(step.get("baseStepSize", "nan"))


def _record(root: ET.Element, names: set[str], path: Path) -> tuple[str, ...]:
    """The recorded columns the annotation lists, each of a component of the system."""
    record = tuple(r.get("variable") or "" for r in root.findall(".//cosim:Record", NS))
    for item in record:
        comp, _, var = item.partition(".")
        if comp not in names or not var:
            raise InputError(
                f"{path}: record entry {item!r} must be 'component.variable' "
                "of a component of the system"
            )
    return record


def _with_roles(
    root: ET.Element, components: list[Component], names: set[str], path: Path
) -> list[Component]:
    """The components with the roles the annotation gives them."""
    roles = {r.get("component"): r.get("role") or None for r in root.findall(".//cosim:Role", NS)}
    unknown = sorted(str(c) for c in roles if c not in names)
    if unknown:
        raise InputError(f"{path}: a role is given to {unknown[0]!r}, no component of the system")
    return [replace(c, role=roles.get(c.name)) for c in components]


def _ours(comp: Component, fmu_name: str) -> str:
    return inverse(comp.names).get(fmu_name, fmu_name)


def _how_run(
    root: ET.Element, system: ET.Element, components: list[Component], path: Path
) -> list[Component]:
    """The components with the interface, solver and names map the archive gives them
    (``implementation``, ``cosim:Solver``, ``cosim:Name``); parameters bound under the
    FMU's names are renamed to the scenario's."""
    by_name = {c.name: c for c in components}
    maps: dict[str, dict[str, str]] = {}
    for item in root.findall(".//cosim:Name", NS):
        owner = item.get("component") or ""
        if owner not in by_name:
            raise InputError(f"{path}: a names map is given to {owner!r}, no component")
        maps.setdefault(owner, {})[item.get("name") or ""] = item.get("variable") or ""
    solvers = {}
    for item in root.findall(".//cosim:Solver", NS):
        owner = item.get("component") or ""
        if owner not in by_name:
            raise InputError(f"{path}: a solver is given to {owner!r}, no component")
        table: dict[str, object] = {"method": item.get("method") or ""}
        for key in ("relative_tolerance", "step"):
            if item.get(key) is not None:
                table[key] = _number(item.get(key), f"{path}: solver of {owner}: {key}")
        solvers[owner] = integration.solver(table, f"{path}: solver of {owner}")
    implementations = {
        e.get("name"): e.get("implementation") for e in system.findall("ssd:Elements/*", NS)
    }
    out = []
    for comp in components:
        mapping = checked(maps.get(comp.name, {}), f"{path}: names of {comp.name}")
        back = inverse(mapping)
        parameters = {back.get(k, k): v for k, v in comp.parameters.items()}
        interface = {"ModelExchange": MODEL_EXCHANGE, "CoSimulation": CO_SIMULATION}.get(
            implementations.get(comp.name) or ""
        )
        out.append(
            replace(
                comp,
                names=mapping,
                names_from=f"{path.name}" if mapping else "",
                parameters=parameters,
                origin=dict.fromkeys(parameters, "scenario"),
                interface=interface,
                solver=solvers.get(comp.name, comp.solver),
            )
        )
    return out


def _carried_files(
    root: ET.Element, components: list[Component], target: Path, path: Path
) -> list[Component]:
    """The components with each ``cosim:File`` parameter's value (a path relative to the
    archive) as the path of that file where the archive is extracted."""
    by_name = {c.name: c for c in components}
    for item in root.findall(".//cosim:File", NS):
        comp, param = item.get("component") or "", item.get("parameter") or ""
        value = by_name[comp].parameters.get(param) if comp in by_name else None
        if not isinstance(value, str):
            raise InputError(
                f"{path}: file parameter {comp}.{param} names no string parameter of a component"
            )
        file = (target / value).resolve()
        if target.resolve() not in file.parents or not file.is_file():
            raise InputError(f"{path}: file parameter {comp}.{param} is not a file in the archive")
        by_name[comp] = replace(
            by_name[comp], parameters={**by_name[comp].parameters, param: str(file)}
        )
    return [by_name[c.name] for c in components]


def _event(element: ET.Element, where: str) -> events.Event:
    """A ``cosim:Event`` as an event (checked as an ``[[events]]`` table is)."""
    action = element.get("action") or ""
    table: dict[str, object] = {
        "name": element.get("name"),
        "target": element.get("target"),
        "at": _number(element.get("at"), f"{where}: at"),
    }
    if element.get("until") is not None:
        table["until"] = _number(element.get("until"), f"{where}: until")
    if action == "hold":
        table["hold"] = True
    elif action == "noise":
        noise: dict[str, object] = {"sd": _number(element.get("value"), f"{where}: value")}
        if element.get("seed") is not None:
            noise["seed"] = _number(element.get("seed"), f"{where}: seed")
        table["noise"] = noise
    elif action:
        table[action] = _number(element.get("value"), f"{where}: value")
    return events.event(table, where)


def _number(text: str | None, where: str) -> float:
    try:
        return float(text or "")
    except ValueError:
        raise InputError(f"{where}: {text!r} is not a number") from None
